use quaygrasp::eval::{has_reachable_load, protocol};
use quaygrasp::sim::{self, Scenario};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let scen = if a[1] == "hold" {
        Scenario::Hold
    } else {
        Scenario::Bench
    };
    let seed: u64 = a[2].parse().unwrap();
    let k: usize = a[3].parse().unwrap();
    let out = std::path::Path::new(&a[4]);
    let cells = protocol(scen, true);
    let cell = &cells[k % cells.len()];
    for r in 0..50u64 {
        let index = k as u64 + r * 1_000_000;
        let scene = sim::generate_scene(scen, seed, index, 320, 240, &cell.spec);
        if has_reachable_load(&scene) {
            let images = sim::render::render(&scene);
            sim::write_frame(&sim::Frame { scene, images }, out).unwrap();
            println!("index {index}");
            return;
        }
    }
}

//! Sensor-depth fusion (`depth::fusion::fuse`): the robust scale/shift fit, the
//! per-tile local correction and the fill of sensor holes, at 320×240 and 640×480;
//! and the fill of speckled sensor holes from their own returns.
//! The "prediction" is the true depth with a 7% scale error, a 0.3 m shift and a
//! deterministic ripple, so the fit has real work to do.
//!
//! The refinement of RGB-only predictions (`depth::refine::refine_on_plane`) on
//! a bench frame: the colour model, the object components and the side-face
//! test. Its "prediction" is the true depth with the same ripple.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use quaygrasp::depth::{fusion, refine};
use quaygrasp::sim::{self, Scenario, SceneSpec};

fn bench_fusion(c: &mut Criterion) {
    let spec = SceneSpec {
        sensor: true,
        ..Default::default()
    };
    let mut g = c.benchmark_group("fusion");
    g.sample_size(40);
    for (w, h) in [(320u32, 240u32), (640, 480)] {
        let f = sim::simulate(Scenario::Hold, 2024, 12, w, h, &spec);
        let sensor = f.images.sensor_depth.clone().expect("sensor");
        let predicted: Vec<f32> = f
            .images
            .depth
            .iter()
            .enumerate()
            .map(|(i, &z)| 1.07 * z + 0.3 + 0.05 * ((i % 97) as f32 / 97.0 - 0.5))
            .collect();
        g.bench_function(format!("fuse_{w}x{h}"), |b| {
            b.iter(|| fusion::fuse(black_box(&sensor), &predicted, w, h))
        });
        // The sensor's own fill of speckled holes, which runs first (the copy
        // of the frame it works on is part of each iteration).
        g.bench_function(format!("fill_speckled_holes_{w}x{h}"), |b| {
            b.iter(|| {
                let mut d = black_box(&sensor).clone();
                fusion::fill_speckled_holes(&mut d, w as usize, h as usize)
            })
        });
    }
    g.finish();
}

fn bench_refine(c: &mut Criterion) {
    let mut g = c.benchmark_group("refine");
    g.sample_size(40);
    for (w, h) in [(320u32, 240u32), (640, 480)] {
        let f = sim::simulate(Scenario::Bench, 2024, 3, w, h, &SceneSpec::default());
        let rgb = image::RgbImage::from_raw(w, h, f.images.rgb.clone()).expect("rgb");
        let predicted: Vec<f32> = f
            .images
            .depth
            .iter()
            .enumerate()
            .map(|(i, &z)| z * (1.0 + 0.002 * ((i % 97) as f32 / 97.0 - 0.5)))
            .collect();
        let table_z = f.scene.table_z.expect("a bench scene");
        // The frame takes the whole path: plane-dominated, with objects by colour.
        let r = refine::refine_on_plane(
            &rgb,
            &mut predicted.clone(),
            &f.scene.camera,
            table_z,
            false,
        );
        assert!(r.is_some_and(|r| r.colour_objects > 0), "{r:?}");
        g.bench_function(format!("refine_on_plane_{w}x{h}"), |b| {
            b.iter(|| {
                let mut depth = predicted.clone();
                refine::refine_on_plane(
                    black_box(&rgb),
                    &mut depth,
                    &f.scene.camera,
                    table_z,
                    false,
                )
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench_fusion, bench_refine);
criterion_main!(benches);

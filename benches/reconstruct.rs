//! Back-projection and transform: the model's `depth_norm` to metric depth at the
//! frame's resolution (`depth::postprocess`, a bilinear upsample for 640×480 frames),
//! and depth pixels to world points (`grasp::cloud::back_project`, p_w = R·Z·K⁻¹[u,v,1] + t,
//! flying-pixel removal), at 320×240 and 640×480.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use ndarray::Array4;
use quaygrasp::depth::{self, Frame};
use quaygrasp::grasp::{cloud, DepthImage};
use quaygrasp::sim::{self, Scenario, SceneSpec};

fn bench_reconstruct(c: &mut Criterion) {
    let spec = SceneSpec {
        sensor: true,
        ..Default::default()
    };
    let mut g = c.benchmark_group("reconstruct");
    g.sample_size(40);
    for (w, h) in [(320u32, 240u32), (640, 480)] {
        let f = sim::simulate(Scenario::Hold, 2024, 12, w, h, &spec);
        let camera = f.scene.camera;
        let floor = f.scene.structure.as_ref().map_or(0.0, |s| s.floor_z);
        let depth = DepthImage::new(w, h, f.images.sensor_depth.clone().expect("sensor"));
        g.bench_function(format!("back_project_{w}x{h}"), |b| {
            b.iter(|| cloud::back_project(black_box(&depth), &camera, None, |_, _, _| true))
        });
        // The model always answers at 320×240; postprocess scales by h and resamples.
        let rgb = image::RgbImage::from_raw(w, h, f.images.rgb.clone()).expect("sized");
        let batch = depth::preprocess(
            &[Frame::new(&rgb, &camera, floor).expect("frame")],
            (320, 240),
        )
        .expect("preprocess");
        let norm = Array4::<f32>::from_elem((1, 1, 240, 320), 0.8);
        g.bench_function(format!("postprocess_320x240_to_{w}x{h}"), |b| {
            b.iter(|| depth::postprocess(black_box(&batch), norm.view()).expect("postprocess"))
        });
    }
    g.finish();
}

criterion_group!(benches, bench_reconstruct);
criterion_main!(benches);

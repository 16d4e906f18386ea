//! Planner latency: `grasp::plan` (back-projection, height map, segmentation,
//! candidates, collision checks, digs) on 320×240 simulated frames with
//! sensor depth. The target is ≤ 5 ms per frame on one core; the planner is
//! single-threaded, so criterion's figure is that. Also: the true depth with no
//! sensor mask (what a predicted-depth request plans on), 640×480 frames, and a
//! frame sent with its colour image (whose edges set low loads' faces).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use quaygrasp::grasp::{plan, DepthImage, GripperSpec, PlanRequest, Workspace};
use quaygrasp::sim::{self, Scenario, SceneSpec};

/// A frame's planner inputs, prepared once outside the timed loop.
struct Input {
    /// Sensor depth of the frame.
    depth: DepthImage,
    /// The scene's camera.
    camera: quaygrasp::camera::CameraModel,
    /// The scene's gripper.
    gripper: GripperSpec,
    /// Hold and hatch (hold frames).
    workspace: Option<Workspace>,
    /// Tank top or table height.
    floor_z: f64,
    /// The frame's colour image, sent with the request in the cases that say so.
    rgb: image::RgbImage,
}

fn input(scenario: Scenario, seed: u64, index: u64, bulk: Option<bool>) -> Input {
    input_sized(scenario, seed, index, bulk, (320, 240), true)
}

/// A frame at `size`, planned on its sensor depth or (`sensor` false) its true depth.
fn input_sized(
    scenario: Scenario,
    seed: u64,
    index: u64,
    bulk: Option<bool>,
    size: (u32, u32),
    sensor: bool,
) -> Input {
    let spec = SceneSpec {
        sensor: true,
        bulk,
        ..Default::default()
    };
    let f = sim::simulate(scenario, seed, index, size.0, size.1, &spec);
    from_frame(&f, sensor)
}

/// A simulated frame's planner inputs, on its sensor or its true depth.
fn from_frame(f: &sim::Frame, sensor: bool) -> Input {
    let s = &f.scene;
    let (w, h) = (f.images.width, f.images.height);
    let data = if sensor {
        f.images.sensor_depth.clone().unwrap()
    } else {
        f.images.depth.clone()
    };
    Input {
        depth: DepthImage::new(w, h, data),
        camera: s.camera,
        gripper: GripperSpec::from(&s.gripper),
        workspace: s.structure.as_ref().map(Workspace::from),
        floor_z: s
            .structure
            .as_ref()
            .map(|h| h.floor_z)
            .or(s.table_z)
            .unwrap_or(0.0),
        rgb: image::RgbImage::from_raw(w, h, f.images.rgb.clone()).unwrap(),
    }
}

fn bench_plan(c: &mut Criterion) {
    let low_sack = quaygrasp::eval::attempt(Scenario::Hold, 14, 181, true);
    let cases = [
        (
            "hold_unit",
            input(Scenario::Hold, 2024, 12, Some(false)),
            false,
        ),
        (
            "hold_bulk",
            input(Scenario::Hold, 2024, 7, Some(true)),
            false,
        ),
        ("bench", input(Scenario::Bench, 77, 3, None), false),
        (
            "hold_unit_true_depth",
            input_sized(Scenario::Hold, 2024, 12, Some(false), (320, 240), false),
            false,
        ),
        (
            "hold_unit_640x480",
            input_sized(Scenario::Hold, 2024, 12, Some(false), (640, 480), true),
            false,
        ),
        (
            "hold_unit_with_rgb",
            input(Scenario::Hold, 2024, 12, Some(false)),
            true,
        ),
        // A lone sack under σ of 7 cm (an eval attempt): a low load whose
        // faces the image's edges set.
        ("hold_low_sack", from_frame(&low_sack, true), false),
        ("hold_low_sack_with_rgb", from_frame(&low_sack, true), true),
    ];
    let unit_loads = quaygrasp::grasp::units::default_unit_loads();
    let mut g = c.benchmark_group("plan_320x240");
    g.sample_size(30);
    for (name, inp, send_rgb) in &cases {
        g.bench_function(*name, |b| {
            b.iter(|| {
                plan(&PlanRequest {
                    depth: black_box(&inp.depth),
                    camera: &inp.camera,
                    gripper: &inp.gripper,
                    workspace: inp.workspace.as_ref(),
                    floor_z: inp.floor_z,
                    max_grasps: 5,
                    sensor_valid: None,
                    prediction_only: false,
                    unit_height: None,
                    rgb: send_rgb.then_some(&inp.rgb),
                    unit_loads: &unit_loads,
                })
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench_plan);
criterion_main!(benches);

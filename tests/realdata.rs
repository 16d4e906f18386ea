//! Real sensor frames through the service's pipeline: two RealSense captures
//! of an ARC bin-picking tote with objects in it, and the same tote empty
//! (tests/fixtures/realdata/arc). The simulator's noise is not a real
//! sensor's: these frames have 25–38 % holes, wall shadows and a transparent
//! glass.
//!
//! No ground truth comes with them, so the empty tote stands in for it: it is
//! surveyed once for the workspace (as a hold is), it must give no grasps,
//! and a grasp lies on an object where the frame stands clear of the empty
//! tote's surface.

mod common;

use quaygrasp::frame::EncodedImage;
use quaygrasp::grasp::{Grasp, GripperSpec, Workspace};
use quaygrasp::service::{DepthSource, Engine, PlanResponse, RawCamera, RawPlanRequest};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

const CAMERAS: [usize; 2] = [0, 1];
/// The fixture's depth unit: 0.1 mm.
const DEPTH_UNIT_M: f64 = 1e-4;
/// A pixel shows an object where it is this much nearer than the empty tote
/// (the SR300's noise at 0.5–0.8 m is a few millimetres).
const FOREGROUND_M: f64 = 0.01;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/realdata/arc")
        .join(name)
}

fn numbers(name: &str) -> Vec<f64> {
    std::fs::read_to_string(fixture(name))
        .unwrap()
        .split_whitespace()
        .map(|t| t.parse().unwrap())
        .collect()
}

/// One camera's calibration: K and the camera-to-world pose.
struct Camera {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    /// Row-major 3×3.
    rotation: [f64; 9],
    translation: [f64; 3],
}

impl Camera {
    fn load(i: usize) -> Self {
        let k = numbers(&format!("camera-{i}.intrinsics.txt"));
        let p = numbers(&format!("camera-{i}.pose.txt"));
        Self {
            fx: k[0],
            fy: k[4],
            cx: k[2],
            cy: k[5],
            rotation: [p[0], p[1], p[2], p[4], p[5], p[6], p[8], p[9], p[10]],
            translation: [p[3], p[7], p[11]],
        }
    }

    fn to_world(&self, u: f64, v: f64, z: f64) -> [f64; 3] {
        let c = [(u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z];
        let r = &self.rotation;
        std::array::from_fn(|i| {
            r[3 * i] * c[0] + r[3 * i + 1] * c[1] + r[3 * i + 2] * c[2] + self.translation[i]
        })
    }

    /// Pixel (u, v) and Z of a world point.
    fn to_pixel(&self, p: [f64; 3]) -> (f64, f64, f64) {
        let d: [f64; 3] = std::array::from_fn(|i| p[i] - self.translation[i]);
        let r = &self.rotation;
        // Camera coordinates: Rᵀ d.
        let c: [f64; 3] = std::array::from_fn(|j| r[j] * d[0] + r[3 + j] * d[1] + r[6 + j] * d[2]);
        (
            self.fx * c[0] / c[2] + self.cx,
            self.fy * c[1] / c[2] + self.cy,
            c[2],
        )
    }

    fn raw(&self) -> RawCamera {
        RawCamera {
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
            rotation: self.rotation.to_vec(),
            translation: self.translation.to_vec(),
        }
    }
}

/// A depth frame.
struct Depth {
    /// Metres along the optical axis, row-major; 0 = no reading.
    z: Vec<f32>,
    width: usize,
    height: usize,
}

impl Depth {
    fn load(name: &str) -> Self {
        let img = image::open(fixture(name)).unwrap().into_luma16();
        let (width, height) = (img.width() as usize, img.height() as usize);
        let z = img
            .pixels()
            .map(|p| (p.0[0] as f64 * DEPTH_UNIT_M) as f32)
            .collect();
        Self { z, width, height }
    }

    fn at(&self, u: usize, v: usize) -> f32 {
        self.z[v * self.width + u]
    }

    fn encoded(&self) -> EncodedImage {
        EncodedImage {
            encoding: "f32_m".into(),
            data: self.z.iter().flat_map(|z| z.to_le_bytes()).collect(),
            width: self.width as u32,
            height: self.height as u32,
            stride: 0,
        }
    }
}

/// The empty tote's workspace, surveyed from its depth frame: the tote's
/// floor is the commonest height; the floor region around the tote's
/// centre (`bin-position.txt`) bounds the hold in x and y (the camera also
/// sees the next tote's floor, beyond a wall); the rim is the top of what
/// stands in a 5 cm band around that.
fn survey(camera: &Camera, empty: &Depth) -> Workspace {
    let mut points = Vec::new();
    for v in 0..empty.height {
        for u in 0..empty.width {
            let z = empty.at(u, v);
            if z > 0.0 {
                points.push(camera.to_world(u as f64, v as f64, z as f64));
            }
        }
    }
    // Floor: the fullest 2 mm height bin.
    let bin = 0.002;
    let mut counts = std::collections::HashMap::<i64, usize>::new();
    for p in &points {
        *counts.entry((p[2] / bin).floor() as i64).or_default() += 1;
    }
    let mode = counts
        .iter()
        .max_by_key(|(_, &n)| n)
        .map(|(&k, _)| k)
        .unwrap();
    let floor_z = (mode as f64 + 0.5) * bin;
    // Floor cells of a 1 cm grid, and the connected region around the centre.
    let cell = 0.01;
    let key = |p: &[f64; 3]| ((p[0] / cell).floor() as i64, (p[1] / cell).floor() as i64);
    let floor: std::collections::HashSet<(i64, i64)> = points
        .iter()
        .filter(|p| (p[2] - floor_z).abs() < 0.01)
        .map(key)
        .collect();
    let centre = numbers("bin-position.txt");
    let start = *floor
        .iter()
        .min_by(|a, b| {
            let d = |c: &&(i64, i64)| {
                ((c.0 as f64 + 0.5) * cell - centre[0]).powi(2)
                    + ((c.1 as f64 + 0.5) * cell - centre[1]).powi(2)
            };
            d(a).total_cmp(&d(b))
        })
        .unwrap();
    let mut region = vec![start];
    let mut seen = std::collections::HashSet::from([start]);
    let mut next = 0;
    while next < region.len() {
        let (i, j) = region[next];
        next += 1;
        for c in [(i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)] {
            if floor.contains(&c) && seen.insert(c) {
                region.push(c);
            }
        }
    }
    let percentiles = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
        (at(0.01), at(0.99))
    };
    let (x0, x1) = percentiles(region.iter().map(|c| (c.0 as f64 + 0.5) * cell).collect());
    let (y0, y1) = percentiles(region.iter().map(|c| (c.1 as f64 + 0.5) * cell).collect());
    let band = 0.05;
    let rim: Vec<f64> = points
        .iter()
        .filter(|p| {
            let near = p[0] > x0 - band && p[0] < x1 + band && p[1] > y0 - band && p[1] < y1 + band;
            let inside = p[0] > x0 && p[0] < x1 && p[1] > y0 && p[1] < y1;
            near && !inside
        })
        .map(|p| p[2])
        .collect();
    let (_, rim_z) = percentiles(rim);
    Workspace {
        hold_min: [x0, y0, floor_z],
        hold_max: [x1, y1, rim_z],
        hatch_min: [x0, y0],
        hatch_max: [x1, y1],
        hatch_z: rim_z,
    }
}

/// The tote's gripper: a Robotiq 2F-85 (../shared/CARGO.md: stroke 85 mm,
/// pads 22 mm wide, 37.5 mm long, 8 mm thick).
fn gripper() -> GripperSpec {
    GripperSpec {
        jaw_thickness: 0.008,
        ..GripperSpec::new(0.085, 0.022, 0.0375)
    }
}

/// One camera's frames and its surveyed workspace.
struct Scene {
    camera: Camera,
    /// Surveyed from `empty`; every request carries it.
    workspace: Workspace,
    /// The frame with objects in the tote.
    input: Depth,
    /// The empty tote: the survey's source and the foreground's reference.
    empty: Depth,
}

impl Scene {
    fn load(i: usize) -> Self {
        let camera = Camera::load(i);
        let empty = Depth::load(&format!("background-{i}.depth.png"));
        let workspace = survey(&camera, &empty);
        Self {
            camera,
            workspace,
            input: Depth::load(&format!("input-{i}.depth.png")),
            empty,
        }
    }

    fn request(&self, i: usize, which: &str, rgb: bool, depth: bool) -> RawPlanRequest {
        let png = std::fs::read(fixture(&format!("{which}-{i}.color.png"))).unwrap();
        let frame = if which == "input" {
            &self.input
        } else {
            &self.empty
        };
        RawPlanRequest {
            frame_id: format!("arc-{which}-{i}"),
            rgb: rgb.then(|| EncodedImage {
                encoding: "png".into(),
                data: png,
                ..Default::default()
            }),
            depth: depth.then(|| frame.encoded()),
            camera: Some(self.camera.raw()),
            gripper: Some(gripper()),
            workspace: Some(self.workspace),
            floor_z: Some(self.workspace.hold_min[2]),
            max_grasps: Some(5),
            unit_height_m: None,
        }
    }

    /// Share of the 9×9 pixels around the grasp centre's image (about 1 cm
    /// across at this range) where the frame stands clear of the empty tote,
    /// and how many of them both frames measured.
    fn foreground_share(&self, g: &Grasp) -> (f64, usize) {
        let (u, v, _) = self.camera.to_pixel(g.position);
        let (u, v) = (u.round() as i64, v.round() as i64);
        let (mut both, mut nearer) = (0, 0);
        for dv in -4..=4 {
            for du in -4..=4 {
                let (a, b) = (u + du, v + dv);
                if a < 0 || b < 0 || a >= self.input.width as i64 || b >= self.input.height as i64 {
                    continue;
                }
                let (zi, ze) = (
                    self.input.at(a as usize, b as usize),
                    self.empty.at(a as usize, b as usize),
                );
                if zi > 0.0 && ze > 0.0 {
                    both += 1;
                    if (ze - zi) as f64 > FOREGROUND_M {
                        nearer += 1;
                    }
                }
            }
        }
        (nearer as f64 / both.max(1) as f64, both)
    }

    /// Over the tote's floor (within 1 cm) and not below it.
    fn inside_tote(&self, g: &Grasp) -> bool {
        let (lo, hi) = (self.workspace.hold_min, self.workspace.hold_max);
        let p = g.position;
        (0..2).all(|k| p[k] >= lo[k] - 0.01 && p[k] <= hi[k] + 0.01) && p[2] >= lo[2] - 0.01
    }
}

async fn plan(engine: &Arc<Engine>, req: RawPlanRequest) -> PlanResponse {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(60);
    engine.plan(req, deadline).await.expect("a plan")
}

#[test]
fn the_survey_finds_the_tote_around_its_centre() {
    let centre = numbers("bin-position.txt");
    for i in CAMERAS {
        let s = Scene::load(i);
        let ws = &s.workspace;
        eprintln!("camera {i}: {ws:?}");
        assert!((0..2).all(|k| ws.hold_min[k] < centre[k] && centre[k] < ws.hold_max[k]));
        let (dx, dy) = (
            ws.hold_max[0] - ws.hold_min[0],
            ws.hold_max[1] - ws.hold_min[1],
        );
        // A tote is some tens of centimetres across and deep.
        assert!(
            (0.2..0.8).contains(&dx) && (0.2..0.8).contains(&dy),
            "{dx} × {dy}"
        );
        let depth = ws.hold_max[2] - ws.hold_min[2];
        assert!((0.1..0.4).contains(&depth), "{depth}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_empty_tote_gives_no_grasps_from_the_sensor_or_fused() {
    let engine = common::model_engine();
    for i in CAMERAS {
        let s = Scene::load(i);
        let sensor = plan(&engine, s.request(i, "background", false, true)).await;
        assert_eq!(sensor.depth_source, DepthSource::Sensor);
        assert!(sensor.grasps.is_empty(), "camera {i}: {:?}", sensor.grasps);
        // The network knows simulated holds and benches, not this tote: its
        // aligned shape misses the sensor's by 5.8 and 7.5 %, and filled
        // into camera 1's wall shadows it made two loads of them (see
        // fusion::MAX_FILL_RESIDUAL). The holes stay unknown.
        let fused = plan(&engine, s.request(i, "background", true, true)).await;
        let a = fused.alignment.expect("an alignment report");
        eprintln!("camera {i}: {a:?}");
        assert!(!a.filled_holes && a.residual > 0.03, "camera {i}: {a:?}");
        assert_eq!(fused.depth_source, DepthSource::Sensor);
        assert!(fused.grasps.is_empty(), "camera {i}: {:?}", fused.grasps);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_top_grasp_lies_on_an_object_in_the_tote() {
    let engine = common::model_engine();
    for i in CAMERAS {
        let s = Scene::load(i);
        for (rgb, label) in [(false, "sensor"), (true, "rgb + sensor")] {
            let p = plan(&engine, s.request(i, "input", rgb, true)).await;
            let top = p
                .grasps
                .first()
                .unwrap_or_else(|| panic!("camera {i}, {label}: no grasp"));
            let (share, measured) = s.foreground_share(top);
            eprintln!(
                "camera {i}, {label}: top grasp at {:?}, width {:.3}, confidence {:.3}; \
                 {measured} pixels measured around it, {:.0} % nearer than the empty tote; \
                 alignment {:?}",
                top.position,
                top.width,
                top.confidence,
                100.0 * share,
                p.alignment
            );
            // A quarter: camera 1's top grasp closes on one of the whisk's
            // wires, with the tote's floor seen between them.
            let nearer = (share * measured as f64).round() as usize;
            assert!(nearer >= 5 && share >= 0.25, "camera {i}, {label}");
            for g in &p.grasps {
                assert!(s.inside_tote(g), "camera {i}, {label}: {:?}", g.position);
                assert!(g.width <= gripper().max_opening, "{}", g.width);
            }
        }
    }
}

/// The prediction alone: the network, trained on simulated scenes, puts this
/// tote's floor 1.6–1.8 times too far (the fused frames' alignment scale is
/// 0.57–0.64), so nothing is asserted about where it grasps, only that a
/// 640×480 real frame is planned and every grasp stays in the tote.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rgb_alone_is_planned_and_stays_in_the_tote() {
    let engine = common::model_engine();
    for i in CAMERAS {
        let s = Scene::load(i);
        let p = plan(&engine, s.request(i, "input", true, false)).await;
        assert_eq!(p.depth_source, DepthSource::Predicted);
        for g in &p.grasps {
            assert!(s.inside_tote(g), "camera {i}: {:?}", g.position);
        }
    }
}

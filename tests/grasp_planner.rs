//! The grasp planner's promises: its geometric pieces are right, it plans
//! on real-looking frames (simulated holds and the bench) with grasps that
//! lie on real objects, and odd input gives an empty plan, never a panic.
//!
//! "Lies on a real object" (the acceptance criterion), over the frames where
//! something can be reached at all (a load with nothing on it whose
//! footprint is inside the hatch opening, or bulk; frames with only
//! under-deck or covered loads are counted apart, and the planner should
//! decline them):
//! - pick: the grasp position is inside some object's oriented box (pose and
//!   size from scene.json) grown by 10 cm in the hold, 1 cm on the bench;
//! - dig: the position lies over bulk material (the rendered ground-truth
//!   heap surface is at least 10 cm above the tank top there), the jaw tips
//!   are at most 0.3 m above that surface and not below the tank top, and
//!   the jaws reach into the material where they land (tips within finger
//!   depth + 0.3 m of the higher jaw's surface).

mod common;

use common::judge::{on_real_object, picked_object, true_width};
use nalgebra::{Point3, Vector3};
use quaygrasp::camera::{CameraModel, RigidTransform};
use quaygrasp::eval::has_reachable_load;
use quaygrasp::grasp::collision::{sweep, CellPoints, JawBox};
use quaygrasp::grasp::fit::{fit_plane, pca_xy, rotate, tool_quaternion, Moments};
use quaygrasp::grasp::heightmap::{HeightMap, Rect};
use quaygrasp::grasp::units::{default_unit_loads, UnitLoad};
use quaygrasp::grasp::{
    plan, DepthImage, GraspKind, GripperKind, GripperSpec, PlanOutput, PlanRequest, Workspace,
};

use quaygrasp::sim::{self, Scenario, SceneSpec};

// ---------------------------------------------------------------- helpers

/// A camera straight down from (x, y, z) with 320×240 pixels.
fn nadir_camera(x: f64, y: f64, z: f64, f: f64) -> CameraModel {
    CameraModel {
        width: 320,
        height: 240,
        fx: f,
        fy: f,
        cx: 159.5,
        cy: 119.5,
        camera_to_world: RigidTransform {
            rotation: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
            translation: [x, y, z],
        },
    }
}

/// A box on the floor: centre xy, half extents, yaw, height.
#[derive(Clone, Copy)]
struct SynthBox {
    c: [f64; 2],
    half: [f64; 2],
    yaw: f64,
    height: f64,
}

impl SynthBox {
    fn contains(&self, x: f64, y: f64) -> bool {
        let (s, c) = self.yaw.sin_cos();
        let (dx, dy) = (x - self.c[0], y - self.c[1]);
        let (lx, ly) = (c * dx + s * dy, -s * dx + c * dy);
        lx.abs() <= self.half[0] && ly.abs() <= self.half[1]
    }
}

/// Exact depth of boxes on the floor z = 0 under a nadir camera: each pixel's
/// ray meets a box top at depth cam_z − height if that point is inside it.
fn render_boxes(cam: &CameraModel, boxes: &[SynthBox]) -> DepthImage {
    let cz = cam.camera_to_world.translation[2];
    let mut data = vec![0f32; (cam.width * cam.height) as usize];
    for v in 0..cam.height {
        for u in 0..cam.width {
            let mut z = cz;
            for b in boxes {
                let zb = cz - b.height;
                let p = cam.pixel_to_world(u as f64, v as f64, zb);
                if zb < z && b.contains(p.x, p.y) {
                    z = zb;
                }
            }
            data[(v * cam.width + u) as usize] = z as f32;
        }
    }
    DepthImage::new(cam.width, cam.height, data)
}

fn hold_gripper() -> GripperSpec {
    GripperSpec {
        max_opening: 2.5,
        jaw_width: 0.3,
        finger_depth: 0.5,
        jaw_thickness: 0.15,
        kind: GripperKind::Unspecified,
        capacity_m3: None,
    }
}

/// Gaussian noise of σ `sigma` on every depth, as a sensor adds it.
fn add_noise(depth: &mut [f32], sigma: f64, seed: u64) {
    let mut rng = quaygrasp::rng::Rng::new(seed);
    for z in depth {
        *z += (sigma * rng.normal()) as f32;
    }
}

/// The bench's Franka-like gripper with fingers `finger_depth` long.
fn bench_gripper(finger_depth: f64) -> GripperSpec {
    GripperSpec {
        max_opening: 0.085,
        jaw_width: 0.022,
        finger_depth,
        jaw_thickness: 0.008,
        kind: GripperKind::Unspecified,
        capacity_m3: None,
    }
}

/// The plan's best grasp; the diagnostics say why when there is none.
fn top_grasp(out: &PlanOutput) -> &quaygrasp::grasp::Grasp {
    out.grasps
        .first()
        .unwrap_or_else(|| panic!("{:?}", out.diagnostics))
}

/// The planner with per-pixel sensor validity and no workspace (floor z = 0).
fn plan_measured(
    depth: &DepthImage,
    cam: &CameraModel,
    g: &GripperSpec,
    valid: Option<&[bool]>,
    max_grasps: usize,
) -> PlanOutput {
    plan(&PlanRequest {
        depth,
        camera: cam,
        gripper: g,
        workspace: None,
        floor_z: 0.0,
        max_grasps,
        sensor_valid: valid,
        prediction_only: false,
        unit_height: None,
        rgb: None,
        unit_loads: &default_unit_loads(),
    })
}

fn plan_simple(
    depth: &DepthImage,
    cam: &CameraModel,
    g: &GripperSpec,
    ws: Option<&Workspace>,
    floor_z: f64,
) -> PlanOutput {
    plan_depth(depth, cam, g, ws, floor_z, false)
}

/// The planner on `depth`, measured or (`prediction_only`) predicted, five grasps.
fn plan_depth(
    depth: &DepthImage,
    cam: &CameraModel,
    g: &GripperSpec,
    ws: Option<&Workspace>,
    floor_z: f64,
    prediction_only: bool,
) -> PlanOutput {
    plan(&PlanRequest {
        depth,
        camera: cam,
        gripper: g,
        workspace: ws,
        floor_z,
        max_grasps: 5,
        sensor_valid: None,
        prediction_only,
        unit_height: None,
        rgb: None,
        unit_loads: &default_unit_loads(),
    })
}

// ---------------------------------------------------------------- pieces

#[test]
fn plane_fit_recovers_a_known_plane() {
    let mut pts = Vec::new();
    for i in 0..20 {
        for j in 0..15 {
            let (x, y) = (100.0 + i as f64 * 0.1, -50.0 + j as f64 * 0.1);
            // Deterministic ±1 mm ripple as noise.
            let noise = 0.001 * ((i * 7 + j * 13) % 5) as f64 / 2.0 - 0.001;
            pts.push([x, y, 0.05 * x - 0.02 * y + 3.0 + noise]);
        }
    }
    let f = fit_plane(&pts).unwrap();
    assert!((f.a - 0.05).abs() < 1e-3, "a = {}", f.a);
    assert!((f.b + 0.02).abs() < 1e-3, "b = {}", f.b);
    assert!((f.z_at(100.5, -49.5) - (0.05 * 100.5 + 0.02 * 49.5 + 3.0)).abs() < 2e-3);
    assert!(f.rms < 0.0015, "rms {}", f.rms);
    assert!((f.tilt() - (0.05f64.hypot(0.02)).atan()).abs() < 1e-3);
    // Collinear points: tilt undetermined, a horizontal plane through the mean.
    let line: Vec<[f64; 3]> = (0..10).map(|i| [i as f64, 0.0, 2.0]).collect();
    let f = fit_plane(&line).unwrap();
    assert_eq!((f.a, f.b), (0.0, 0.0));
    assert!((f.c - 2.0).abs() < 1e-12);
    assert!(fit_plane(&[]).is_none());
}

#[test]
fn pca_axes_of_a_rotated_rectangle() {
    let yaw = 0.6f64;
    let (s, c) = yaw.sin_cos();
    let mut pts = Vec::new();
    for i in 0..60 {
        for j in 0..20 {
            let (lx, ly) = (i as f64 * 0.05 - 1.5, j as f64 * 0.05 - 0.5);
            pts.push([5.0 + c * lx - s * ly, -3.0 + s * lx + c * ly]);
        }
    }
    let a = pca_xy(&pts).unwrap();
    // Major along the long side (yaw), minor across it.
    let dot = (a.major[0] * c + a.major[1] * s).abs();
    assert!(dot > 0.9999, "major {:?}", a.major);
    assert!((a.major[0] * a.minor[0] + a.major[1] * a.minor[1]).abs() < 1e-12);
    // Uniform extents: var = L²/12.
    assert!(((12.0 * a.var_major).sqrt() - 3.0).abs() < 0.06);
    assert!(((12.0 * a.var_minor).sqrt() - 1.0).abs() < 0.06);
    // Moments about a far origin give the same axes.
    let mut m = Moments::with_origin([1000.0, 1000.0, 0.0]);
    pts.iter().for_each(|p| m.add(p[0], p[1], 0.0));
    let b = m.axes().unwrap();
    assert!((b.angle - a.angle).abs() < 1e-6);
}

#[test]
fn tool_quaternion_matches_approach_and_closing_axis() {
    for &(closing, approach) in &[
        ([1.0, 0.0, 0.0], [0.0, 0.0, -1.0]),
        ([0.6, 0.8, 0.0], [0.0, 0.0, -1.0]),
        ([0.0, 1.0, 0.0], [0.0, 0.0, -1.0]),
        ([1.0, 0.0, 0.0], [0.0, 0.6, -0.8]),
    ] {
        let q = tool_quaternion(approach, closing).unwrap();
        let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((n - 1.0).abs() < 1e-12);
        assert!(q[3] >= 0.0);
        let x = rotate(q, [1.0, 0.0, 0.0]);
        let z = rotate(q, [0.0, 0.0, 1.0]);
        let y = rotate(q, [0.0, 1.0, 0.0]);
        let a = Vector3::from(approach).normalize();
        let c = Vector3::from(closing);
        let c = (c - a * a.dot(&c)).normalize();
        assert!((Vector3::from(x) - c).norm() < 1e-9, "x {x:?} vs {c:?}");
        assert!((Vector3::from(z) - a).norm() < 1e-9);
        assert!((Vector3::from(y) - a.cross(&c)).norm() < 1e-9, "y = z × x");
    }
    // Top-down, closing along +x: a half turn about x.
    let q = tool_quaternion([0.0, 0.0, -1.0], [1.0, 0.0, 0.0]).unwrap();
    assert!((q[0] - 1.0).abs() < 1e-12 && q[1].abs() < 1e-12 && q[3].abs() < 1e-12);
    assert!(tool_quaternion([0.0, 0.0, -1.0], [0.0, 0.0, 1.0]).is_none());
}

fn test_workspace() -> Workspace {
    Workspace {
        hold_min: [-10.0, -6.0, 0.0],
        hold_max: [10.0, 6.0, 14.0],
        hatch_min: [-7.0, -4.0],
        hatch_max: [7.0, 4.0],
        hatch_z: 15.0,
    }
}

#[test]
fn jaw_box_through_the_coaming_is_rejected() {
    let ws = test_workspace();
    // Well inside the hatch: clear by the distance to the nearest edge.
    let inside = JawBox::pair([0.0, 0.0], [1.0, 0.0], 1.0, 0.15, 0.3, 1.0, 2.0);
    for j in &inside {
        assert!((j.workspace_clearance(&ws) - (4.0 - 0.15)).abs() < 1e-9);
    }
    // Jaw reaching past x = 7 (the coaming): negative clearance.
    let outside = JawBox::pair([6.2, 0.0], [1.0, 0.0], 0.8, 0.15, 0.3, 1.0, 2.0);
    assert!(outside[0].workspace_clearance(&ws) < 0.0);
    assert!(outside[1].workspace_clearance(&ws) > 0.0);
}

/// A neighbour's edge in a coarse cell centred in the jaw's path: the cell's
/// maximum blocks the jaw, its points (all beyond the jaw's outer face) do
/// not; a point inside the jaw's footprint does, whichever cell holds it.
#[test]
fn an_exact_sweep_counts_the_points_inside_the_jaw_not_whole_cells() {
    // 0.2 m cells; the object's face at x = 1.02 (centre 0.52, half width
    // 0.5), the jaw 0.1 m thick from x = 1.12 (opening 1.2) to its outer face
    // at 1.22; the blind margin is 0.1 m.
    let mut hm = HeightMap::new(0.0, 0.0, 0.2, 20, 10).unwrap();
    let neighbour_at = |x: f32| {
        let mut cloud = quaygrasp::grasp::cloud::Cloud::default();
        for k in 0..20 {
            cloud.x.push(x + 0.005 * k as f32);
            cloud.y.push(1.0 + 0.01 * k as f32);
            cloud.z.push(0.8);
            cloud.pixel.push(k);
            cloud.measured.push(true);
        }
        cloud
    };
    // The neighbour's face at x = 1.25, in the cell spanning 1.2–1.4 whose
    // centre (1.3) lies in the sweep's cell region (it reaches up to half a
    // cell past the jaw's outer face, to 1.32 here).
    let beyond = neighbour_at(1.25);
    let point_cell: Vec<u32> = (0..beyond.len())
        .map(|i| hm.cell_of(beyond.x[i] as f64, beyond.y[i] as f64).unwrap() as u32)
        .collect();
    for (i, &k) in point_cell.iter().enumerate() {
        hm.insert(k as usize, beyond.z[i], true);
    }
    let run = |cloud: &quaygrasp::grasp::cloud::Cloud, cells: &[u32], exact: bool| {
        let pts = CellPoints::new(hm.len(), cells, cloud, |_, _| true);
        sweep(
            &hm,
            [0.52, 1.1],
            [1.0, 0.0],
            0.5,
            0.6,
            0.1,
            0.3,
            0.1,
            0.0,
            None,
            exact.then_some((&pts, 0.0)),
        )
        .max_top
    };
    assert_eq!(
        run(&beyond, &point_cell, false),
        0.8,
        "the cell's maximum blocks"
    );
    assert!(
        run(&beyond, &point_cell, true) < 0.0,
        "its points lie beyond the jaw"
    );
    // The same neighbour 0.1 m closer, inside the jaw's footprint.
    let inside = neighbour_at(1.15);
    let cells: Vec<u32> = (0..inside.len())
        .map(|i| hm.cell_of(inside.x[i] as f64, inside.y[i] as f64).unwrap() as u32)
        .collect();
    assert_eq!(run(&inside, &cells, true), 0.8);
}

#[test]
fn jaw_box_meeting_a_wall_in_the_height_map_collides() {
    // A 4 m × 4 m map at 5 cm with a 3 m "wall" along x ≥ 3.
    let mut hm = HeightMap::new(0.0, 0.0, 0.05, 80, 80).unwrap();
    for k in 0..hm.len() {
        let (x, _) = hm.centre(k);
        hm.insert(k, if x >= 3.0 { 3.0 } else { 0.0 }, true);
    }
    let free = JawBox::pair([1.5, 2.0], [1.0, 0.0], 0.5, 0.1, 0.3, 0.2, 1.0);
    assert!(free.iter().all(|j| !j.collides(&hm, 0.01)));
    let hits = JawBox::pair([2.5, 2.0], [1.0, 0.0], 0.5, 0.1, 0.3, 0.2, 1.0);
    assert!(
        hits[0].collides(&hm, 0.01),
        "jaw at x 3.0–3.1 is in the wall"
    );
    assert!(!hits[1].collides(&hm, 0.01));
    // The sweep sees the wall's height as the obstacle.
    let s = sweep(
        &hm,
        [2.5, 2.0],
        [1.0, 0.0],
        0.2,
        0.5,
        0.1,
        0.3,
        0.0,
        0.0,
        None,
        None,
    );
    assert_eq!(s.max_top, 3.0);
    assert_eq!(s.unknown, 0);
    let s = sweep(
        &hm,
        [1.5, 2.0],
        [1.0, 0.0],
        0.2,
        0.5,
        0.1,
        0.3,
        0.0,
        0.0,
        None,
        None,
    );
    assert_eq!(s.max_top, 0.0);
}

#[test]
fn rect_cells_and_stats() {
    let mut hm = HeightMap::new(-1.0, -1.0, 0.1, 20, 20).unwrap();
    let r = Rect {
        centre: [0.0, 0.0],
        axis: [1.0, 0.0],
        s_range: (-0.5, 0.5),
        t_range: (-0.3, 0.2),
    };
    let st = hm.rect_stats(&r);
    assert_eq!(st.cells, 50, "10 × 5 cell centres inside");
    assert_eq!(st.unknown, 50);
    hm.insert(hm.cell_of(0.05, 0.05).unwrap(), 1.5, false);
    let st = hm.rect_stats(&r);
    assert_eq!((st.unknown, st.measured, st.max_top), (49, 0, 1.5));
    // Outside the grid: nothing, no panic.
    let far = Rect {
        centre: [100.0, 100.0],
        ..r
    };
    assert_eq!(hm.rect_stats(&far).cells, 0);
}

// ---------------------------------------------------------------- synthetic scenes

#[test]
fn single_box_grasped_across_its_minor_axis() {
    let cam = nadir_camera(0.3, -0.2, 12.0, 300.0);
    let b = SynthBox {
        c: [0.5, 0.2],
        half: [1.0, 0.6],
        yaw: 0.4,
        height: 1.0,
    };
    let depth = render_boxes(&cam, &[b]);
    let out = plan_simple(&depth, &cam, &hold_gripper(), None, 0.0);
    assert_eq!(out.segments, 1, "{:?}", out.diagnostics);
    let g = &out.grasps[0];
    assert_eq!(g.kind, GraspKind::Pick);
    assert!((g.position[0] - 0.5).abs() < 0.06 && (g.position[1] - 0.2).abs() < 0.06);
    // Top at 1.0, full finger depth gripped: centre 0.25 below the top.
    assert!((g.position[2] - 0.75).abs() < 0.03, "z {}", g.position[2]);
    // Closing across the 1.2 m side: perpendicular to the yaw direction.
    let (s, c) = b.yaw.sin_cos();
    let along = (g.closing_axis[0] * c + g.closing_axis[1] * s).abs();
    assert!(along < 0.05, "closing axis {:?}", g.closing_axis);
    assert!((g.width - 1.2).abs() < 0.08, "width {}", g.width);
    assert_eq!(g.approach, [0.0, 0.0, -1.0]);
    assert!(
        g.confidence > 0.5 && g.confidence <= 1.0,
        "{}",
        g.confidence
    );
    // The pixel is where the centre projects.
    let (u, v, _) = cam.world_to_pixel(&Point3::from(g.position)).unwrap();
    assert!((u - g.pixel[0] as f64).abs() <= 0.5 && (v - g.pixel[1] as f64).abs() <= 0.5);
    // JSON carries exactly the contract's names.
    let json = serde_json::to_value(g).unwrap();
    for key in [
        "rank",
        "kind",
        "position",
        "orientation",
        "approach",
        "closing_axis",
        "width",
        "confidence",
        "object_id",
        "pixel",
    ] {
        assert!(json.get(key).is_some(), "missing {key}");
    }
    assert_eq!(json["kind"], "pick");
    assert!(json.get("bite_volume_m3").is_none());
}

/// A sack (0.97 × 0.62 × 0.23 m) seen from 20 m through a hold sensor's noise
/// (σ 6 cm; cells of 10–20 cm): lower than the height layers' step, its layer
/// reaches down to the floor, whose noisy cells around it then widen every
/// extent alike and hide its faces. Only points above mid-height outline it,
/// and the jaws close within the judge's 15° of a face at every yaw.
#[test]
fn a_low_load_under_heavy_noise_is_gripped_across_its_faces() {
    let cam = nadir_camera(0.0, 0.0, 20.0, 250.0);
    let mut worst: f64 = 0.0;
    for (k, yaw) in [0.2f64, 0.4, 0.7, 1.1, 1.4, 2.0, 2.6]
        .into_iter()
        .enumerate()
    {
        for seed in 0..3u64 {
            let sack = SynthBox {
                c: [1.0, -0.5],
                half: [0.485, 0.31],
                yaw,
                height: 0.23,
            };
            let mut depth = render_boxes(&cam, &[sack]);
            add_noise(&mut depth.data, 0.06, 100 * k as u64 + seed);
            let out = plan_simple(&depth, &cam, &hold_gripper(), None, 0.0);
            let g = top_grasp(&out);
            let closing = g.closing_axis[1].atan2(g.closing_axis[0]);
            // Off the nearest face normal (faces every 90°).
            let off = (closing - yaw).to_degrees().rem_euclid(90.0);
            let off = off.min(90.0 - off);
            eprintln!("yaw {yaw} seed {seed}: {off:.1}° off a face");
            worst = worst.max(off);
        }
    }
    assert!(worst <= 15.0, "worst {worst:.1}° off a face");
}

/// Flying pixels as the simulator's sensor makes them: at a depth edge, four
/// returns in ten mix the two surfaces' depths.
fn mix_edges(depth: &mut DepthImage, seed: u64) {
    let mut rng = quaygrasp::rng::Rng::new(seed);
    let (w, h) = (depth.width as usize, depth.height as usize);
    let src = depth.data.clone();
    for v in 1..h - 1 {
        for u in 1..w - 1 {
            let z = src[v * w + u];
            let far = [
                (v * w + u - 1),
                (v * w + u + 1),
                ((v - 1) * w + u),
                ((v + 1) * w + u),
            ]
            .iter()
            .map(|&k| src[k])
            .find(|zn| (zn - z).abs() > 0.04 * z);
            if let Some(zn) = far {
                if rng.chance(0.4) {
                    let m = rng.f64() as f32;
                    depth.data[v * w + u] = z * (1.0 - m) + zn * m;
                }
            }
        }
    }
}

/// A drum-sized load seen from 20 m by a sensor with hold noise (σ 5 cm):
/// the top's estimate is uncertain by centimetres, and the fingertips must
/// still reach their full depth below the true top (the grasp test's depth
/// rule, with its 1 cm slack) over a range of noise draws. Where the floor
/// stops the jaws first (a low load), the tool keeps its clearance above the
/// floor: the sink below the estimated top never eats it (this half fails
/// with an unbounded sink). A nadir view's estimate is hardly biased, so the
/// depth half holds without the sink too; the hold evaluation shows its gain.
#[test]
fn fingertips_reach_their_depth_below_a_noisy_top_and_stay_off_the_floor() {
    let cam = nadir_camera(0.0, 0.0, 20.0, 400.0);
    let g = hold_gripper();
    let tall = SynthBox {
        c: [0.3, -0.2],
        half: [0.6, 0.45],
        yaw: 0.2,
        height: 0.9,
    };
    let low = SynthBox {
        height: 0.3,
        ..tall
    };
    let (mut short, mut into_floor) = (Vec::new(), Vec::new());
    for seed in 0..8 {
        for b in [tall, low] {
            let mut depth = render_boxes(&cam, &[b]);
            mix_edges(&mut depth, 40 + seed);
            add_noise(&mut depth.data, 0.05, 40 + seed);
            let out = plan_simple(&depth, &cam, &g, None, 0.0);
            let grasp = top_grasp(&out);
            let tip = grasp.position[2] - grasp.features.grip_depth / 2.0;
            if b.height > g.finger_depth / 0.6 && b.height - tip < g.finger_depth - 0.01 {
                short.push((seed, b.height - tip));
            }
            // The floor stops the jaws a clearance (5 % of the finger depth)
            // above it; sinking the tool must not eat that clearance.
            if tip < 0.4 * 0.05 * g.finger_depth {
                into_floor.push((seed, tip));
            }
        }
    }
    assert!(
        short.is_empty(),
        "fingertips short of 0.5 m below the top: {short:?}"
    );
    assert!(
        into_floor.is_empty(),
        "fingertips at the floor: {into_floor:?}"
    );
}

/// A nut-sized load on a bench seen by a noisy sensor: only 6σ tall. The jaws
/// must be allowed down to the table: the highest noisy table cell under
/// their footprint is noise, not an obstacle (it sits ~3σ up and would leave
/// the fingers too shallow a grip to count).
#[test]
fn small_load_on_a_noisy_table_is_gripped_down_to_the_table() {
    let cam = nadir_camera(0.0, 0.0, 1.0, 300.0);
    let sigma = 0.002;
    let b = SynthBox {
        c: [0.02, -0.01],
        half: [0.013, 0.012],
        yaw: 0.3,
        height: 0.012,
    };
    let mut depth = render_boxes(&cam, &[b]);
    add_noise(&mut depth.data, sigma, 5);
    let bench = bench_gripper(0.03);
    let out = plan_simple(&depth, &cam, &bench, None, 0.0);
    let g = top_grasp(&out);
    assert!(b.contains(g.position[0], g.position[1]), "{:?}", g.position);
    // Most of the 12 mm height gripped: fingertips within noise of the table.
    let grip = g.features.grip_depth;
    assert!(
        grip > 0.008 && grip <= b.height + 3.0 * sigma,
        "grip {grip}"
    );
}

/// A drill bit on a bench: a rod 8 mm tall and wide, only about 3σ of the
/// sensor's noise. The plane under the jaws is fitted to cell maxima, which
/// noise lifts ~0.8σ above the table; the fingertips must go down to the table
/// itself (else the grip on so low a load is too shallow to be proposed), and
/// the jaws must centre on the rod, not on the noisy cells beside it.
#[test]
fn a_rod_a_few_sigma_tall_is_gripped_to_the_table_and_centred() {
    let cam = nadir_camera(0.0, 0.0, 1.0, 300.0);
    let sigma = 0.0025;
    let rod = SynthBox {
        c: [0.03, 0.02],
        half: [0.06, 0.004],
        yaw: 0.4,
        height: 0.008,
    };
    let bench = bench_gripper(0.025);
    let (mut low_tips, mut centred) = (0, 0);
    let draws = 20;
    for seed in 0..draws {
        let mut depth = render_boxes(&cam, &[rod]);
        add_noise(&mut depth.data, sigma, 100 + seed);
        let out = plan_simple(&depth, &cam, &bench, None, 0.0);
        let Some(g) = out.grasps.first() else {
            continue;
        };
        let tip = g.position[2] - g.features.grip_depth / 2.0;
        if tip < 0.05 * bench.finger_depth + 0.4 * sigma {
            low_tips += 1;
        }
        // Offset across the rod, within the judge's stable share of its width.
        let (s, c) = rod.yaw.sin_cos();
        let across = -s * (g.position[0] - rod.c[0]) + c * (g.position[1] - rod.c[1]);
        if across.abs() <= 0.2 * 2.0 * rod.half[1] {
            centred += 1;
        }
    }
    assert!(
        low_tips >= 16,
        "fingertips down to the table in {low_tips}/{draws}"
    );
    assert!(centred >= 18, "centred on the rod in {centred}/{draws}");
}

/// A steel coil lying on the tank top, seen from above, 3.2 m long (only
/// graspable across) and round across its axis (x): the chord its top layer
/// spans at the fingers' 0.3 m depth (1.2 m) is short of its 1.5 m diameter.
/// The jaws must open past the diameter, which the coil's flanks show.
#[test]
fn a_lying_coil_gets_an_opening_past_its_diameter() {
    let cam = nadir_camera(0.0, 0.0, 12.0, 300.0);
    let (r, half_len) = (0.75, 1.6);
    let mut data = vec![0f32; (cam.width * cam.height) as usize];
    for v in 0..cam.height {
        for u in 0..cam.width {
            // Nadir view: a ray meets the coil at about its own xy.
            let p = cam.pixel_to_world(u as f64, v as f64, 12.0);
            let z = if p.x.abs() < r && p.y.abs() < half_len {
                r + (r * r - p.x * p.x).sqrt()
            } else {
                0.0
            };
            let q = cam.pixel_to_world(u as f64, v as f64, 12.0 - z);
            let z = if q.x.abs() < r && q.y.abs() < half_len {
                r + (r * r - q.x * q.x).sqrt()
            } else {
                0.0
            };
            data[(v * cam.width + u) as usize] = (12.0 - z) as f32;
        }
    }
    // A hold sensor's noise at 12 m.
    add_noise(&mut data, 0.03, 5);
    let depth = DepthImage::new(cam.width, cam.height, data);
    let g = GripperSpec {
        max_opening: 2.5,
        jaw_width: 0.3,
        finger_depth: 0.3,
        jaw_thickness: 0.15,
        kind: GripperKind::Unspecified,
        capacity_m3: None,
    };
    let out = plan_simple(&depth, &cam, &g, None, 0.0);
    let best = top_grasp(&out);
    assert!(
        best.closing_axis[0].abs() > 0.95,
        "closes across the coil: {:?}",
        best.closing_axis
    );
    let opening = best.width + 2.0 * best.features.opening_margin;
    assert!(
        opening >= 2.0 * r && opening <= g.max_opening,
        "opening {opening:.3} m for a {:.2} m coil",
        2.0 * r
    );
}

/// A 48 × 48 × 70 mm block on a bench, seen obliquely: the camera sees its
/// top and the side facing it, and that side's points fall inside the top
/// layer (the fingers reach 35 mm down). The jaws must centre on the top
/// face, within the eval's pose-detection tolerance (a tenth of 48 mm) of the
/// block's centre, not on the centroid of top and side together (7 mm off).
#[test]
fn an_oblique_view_of_a_tall_load_centres_the_jaws_on_its_top() {
    let (c, half, height) = ([0.1, 0.08], 0.024, 0.07);
    // Camera 0.6 m up and 0.5 m back along -x and -y, looking at the block.
    let eye = Vector3::new(c[0] - 0.5, c[1] - 0.5, 0.6);
    let fwd = (Vector3::new(c[0], c[1], 0.0) - eye).normalize();
    let right = fwd.cross(&Vector3::z()).normalize();
    let down = fwd.cross(&right);
    let rot = [
        [right.x, down.x, fwd.x],
        [right.y, down.y, fwd.y],
        [right.z, down.z, fwd.z],
    ];
    let cam = CameraModel {
        width: 320,
        height: 240,
        fx: 300.0,
        fy: 300.0,
        cx: 159.5,
        cy: 119.5,
        camera_to_world: RigidTransform {
            rotation: rot,
            translation: [eye.x, eye.y, eye.z],
        },
    };
    let lo = [c[0] - half, c[1] - half, 0.0];
    let hi = [c[0] + half, c[1] + half, height];
    let mut data = vec![0f32; 320 * 240];
    for v in 0..240 {
        for u in 0..320 {
            // Ray with unit camera-z component: its parameter is the depth Z.
            let (a, b) = ((u as f64 - cam.cx) / cam.fx, (v as f64 - cam.cy) / cam.fy);
            let d = right * a + down * b + fwd;
            let mut z = -eye.z / d.z; // the table, z = 0
            let (mut t0, mut t1) = (0.0f64, f64::MAX);
            for k in 0..3 {
                let (ta, tb) = ((lo[k] - eye[k]) / d[k], (hi[k] - eye[k]) / d[k]);
                t0 = t0.max(ta.min(tb));
                t1 = t1.min(ta.max(tb));
            }
            if t0 <= t1 {
                z = z.min(t0);
            }
            data[v * 320 + u] = z as f32;
        }
    }
    add_noise(&mut data, 0.0015, 3);
    let depth = DepthImage::new(320, 240, data);
    let bench = bench_gripper(0.035);
    let out = plan_simple(&depth, &cam, &bench, None, 0.0);
    let g = top_grasp(&out);
    let (dx, dy) = (g.position[0] - c[0], g.position[1] - c[1]);
    assert!(
        dx.abs() <= 0.1 * 2.0 * half && dy.abs() <= 0.1 * 2.0 * half,
        "grasp centre {:.1} mm, {:.1} mm off the block's centre",
        1e3 * dx,
        1e3 * dy
    );
}

/// A fused frame: the sensor lost a 0.3 m band round a load's sides (the
/// holes a depth sensor leaves at depth edges) and the model's prediction,
/// smooth across the edge, filled it with a ramp from the load's top down to
/// the floor. The jaws must meet only what the sensor measured there, as on the
/// sensor alone: as obstacles the ramp's points would hold the fingers short
/// of the finger depth.
#[test]
fn filled_in_ramps_beside_a_load_do_not_block_the_jaws() {
    let cam = nadir_camera(0.0, 0.0, 12.0, 300.0);
    let b = SynthBox {
        c: [0.3, -0.2],
        half: [0.6, 0.9],
        yaw: 0.0,
        height: 1.0,
    };
    let mut depth = render_boxes(&cam, &[b]);
    let band = 0.3;
    let mut measured = vec![true; depth.data.len()];
    for v in 0..cam.height {
        for u in 0..cam.width {
            let k = (v * cam.width + u) as usize;
            // Distance outside the box's outline, on the floor.
            let p = cam.pixel_to_world(u as f64, v as f64, 12.0);
            let (dx, dy) = (
                (p.x - b.c[0]).abs() - b.half[0],
                (p.y - b.c[1]).abs() - b.half[1],
            );
            let out = dx.max(dy);
            if out > 0.0 && out < band {
                measured[k] = false;
                depth.data[k] = (12.0 - b.height * (1.0 - out / band)) as f32;
            }
        }
    }
    let g = hold_gripper();
    let plan_with = |valid: Option<&[bool]>| plan_measured(&depth, &cam, &g, valid, 5);
    let fused = plan_with(Some(&measured));
    let top = fused
        .grasps
        .first()
        .unwrap_or_else(|| panic!("{:?}", fused.diagnostics));
    assert!(
        b.contains(top.position[0], top.position[1]),
        "{:?}",
        top.position
    );
    assert!(
        (top.features.grip_depth - g.finger_depth).abs() < 0.02,
        "grip {} of {}",
        top.features.grip_depth,
        g.finger_depth
    );
    // The same depth taken as all measured: the ramps are real, and they block.
    let trusted = plan_with(None);
    assert!(trusted
        .grasps
        .first()
        .is_none_or(|t| t.features.grip_depth < top.features.grip_depth - 0.05));
}

/// A square load whose four faces each have a tall neighbour right against
/// their middle: jaws meeting the faces square-on collide, while jaws turned
/// 30° would fit between the neighbours but close on the load's corners and
/// twist it. No such corner pick may be offered.
#[test]
fn jaws_never_close_on_a_loads_corners() {
    let cam = nadir_camera(0.0, 0.0, 12.0, 300.0);
    let load = SynthBox {
        c: [0.0, 0.0],
        half: [0.5, 0.5],
        yaw: 0.0,
        height: 1.0,
    };
    let mut boxes = vec![load];
    for (x, y) in [(0.72, 0.0), (-0.72, 0.0), (0.0, 0.72), (0.0, -0.72)] {
        boxes.push(SynthBox {
            c: [x, y],
            half: [0.17, 0.17],
            yaw: 0.0,
            height: 1.5,
        });
    }
    let depth = render_boxes(&cam, &boxes);
    let out = plan_simple(&depth, &cam, &hold_gripper(), None, 0.0);
    assert!(out.diagnostics.rejected.corner > 0, "{:?}", out.diagnostics);
    for g in &out.grasps {
        if load.contains(g.position[0], g.position[1]) {
            let yaw = g.closing_axis[1].atan2(g.closing_axis[0]).to_degrees();
            let off_face = yaw.rem_euclid(90.0).min(90.0 - yaw.rem_euclid(90.0));
            assert!(off_face < 15.0, "closing at {yaw:.1} deg: {:?}", g.position);
        }
    }
}

/// Flying pixels at a depth edge that spans two pixels: two mixed returns side
/// by side, or one mixed return beside a lost one. Neither may survive
/// back-projection: they float in the air beside the load, and as obstacles
/// they held the jaws far above the floor (hold `depth` failures).
#[test]
fn flying_pixels_across_a_two_pixel_edge_are_dropped() {
    let cam = nadir_camera(0.0, 0.0, 10.0, 300.0);
    let mut data = vec![10.0f32; 320 * 240];
    for v in 0..240 {
        for u in 100..200 {
            data[v * 320 + u] = 9.0; // a load 1 m tall
        }
        // Right edge: two mixed returns. Left edge: one mixed beside a hole.
        data[v * 320 + 200] = 9.35;
        data[v * 320 + 201] = 9.7;
        data[v * 320 + 99] = 9.5;
        data[v * 320 + 98] = 0.0;
    }
    let depth = DepthImage::new(320, 240, data);
    let cloud = quaygrasp::grasp::cloud::back_project(&depth, &cam, None, |_, _, _| true);
    let floating = cloud.z.iter().filter(|&&z| z > 0.05 && z < 0.95).count();
    assert_eq!(floating, 0, "{floating} points in mid-air");
    // The load's top and the floor stay.
    assert!(cloud.z.iter().filter(|&&z| z > 0.95).count() > 90 * 240);
    assert!(cloud.z.iter().filter(|&&z| z < 0.05).count() > 200 * 240);
}

/// Depth seen by the nadir camera `cam` (`height` above z = 0, 320 × 240)
/// of the surface z = `surface(x, y)`.
fn render_surface(cam: &CameraModel, height: f64, surface: impl Fn(f64, f64) -> f64) -> DepthImage {
    let mut data = vec![0f32; 320 * 240];
    for v in 0..240 {
        for u in 0..320 {
            let (a, b) = ((u as f64 - cam.cx) / cam.fx, (v as f64 - cam.cy) / cam.fy);
            // Depth Z along the (downward) optical axis where the ray meets the
            // surface: height − Z = surface(Z·a, −Z·b), by bisection.
            let (mut lo, mut hi) = (0.0, height);
            for _ in 0..50 {
                let z = 0.5 * (lo + hi);
                if height - z > surface(z * a, -z * b) {
                    lo = z;
                } else {
                    hi = z;
                }
            }
            data[v * 320 + u] = hi as f32;
        }
    }
    DepthImage::new(320, 240, data)
}

/// A hold wider than any view in these tests, its hatch as wide.
fn wide_hold() -> Workspace {
    Workspace {
        hold_min: [-18.0, -14.0, 0.0],
        hold_max: [18.0, 14.0, 14.0],
        hatch_min: [-16.0, -12.0],
        hatch_max: [16.0, 12.0],
        hatch_z: 15.0,
    }
}

/// A 5 m clamshell grab, or a tool of its size said to be `kind`.
fn clamshell_grab(kind: GripperKind) -> GripperSpec {
    GripperSpec {
        max_opening: 5.0,
        jaw_width: 2.5,
        finger_depth: 1.0,
        jaw_thickness: 0.3,
        kind,
        capacity_m3: None,
    }
}

/// The tool named in the request decides what is planned: a clamshell grab
/// only digs, tongs only pick, even on material filling the view (unsaid,
/// the scene decides, and that view is bulk).
#[test]
fn the_tool_named_in_the_request_decides_between_digging_and_picking() {
    let (height, f) = (20.0, 200.0);
    let cam = nadir_camera(0.0, 0.0, height, f);
    let mound = |x: f64, y: f64| (2.0 - 0.35 * x.hypot(y)).max(0.0);
    let depth = render_surface(&cam, height, mound);
    // What a tool of the grab's size, said to be `kind`, is planned to do.
    let kinds = |depth: &DepthImage, kind: GripperKind| -> Vec<GraspKind> {
        let out = plan_simple(depth, &cam, &clamshell_grab(kind), Some(&wide_hold()), 0.0);
        out.grasps.iter().map(|g| g.kind).collect()
    };
    let grab = kinds(&depth, GripperKind::ClamshellGrab);
    assert!(
        !grab.is_empty() && grab.iter().all(|&k| k == GraspKind::Dig),
        "{grab:?}"
    );
    let tongs = kinds(&depth, GripperKind::Tongs);
    assert!(tongs.iter().all(|&k| k == GraspKind::Pick), "{tongs:?}");
    // Material over the whole view.
    let level = |x: f64, y: f64| 3.0 + 0.2 * (x * 0.7).sin() * (y * 0.5).cos();
    let depth = render_surface(&cam, height, level);
    let tongs = kinds(&depth, GripperKind::Tongs);
    assert!(tongs.iter().all(|&k| k == GraspKind::Pick), "{tongs:?}");
    let unsaid = kinds(&depth, GripperKind::Unspecified);
    assert!(unsaid.contains(&GraspKind::Dig), "{unsaid:?}");
}

/// A cone of bulk at its 30° angle of repose whose apex lies beyond the
/// camera's view (+x): the slope rises on out of the picture. A bite whose
/// uphill jaw lies outside the view must not be sunk from the downhill jaw's
/// height (that claims the slope's whole rise as material): its estimate has
/// to match the bite the grab really lands and takes, landing where a jaw first
/// meets the material.
#[test]
fn bite_on_a_slope_running_out_of_view_is_not_overestimated() {
    let (height, f, slope) = (20.0, 200.0, 30f64.to_radians().tan());
    let cam = nadir_camera(0.0, 0.0, height, f);
    let surface = |x: f64, y: f64| (slope * (13.0 - (x - 17.0).hypot(y))).max(0.0);
    let depth = render_surface(&cam, height, surface);
    let grab = clamshell_grab(GripperKind::Unspecified);
    let out = plan_simple(&depth, &cam, &grab, Some(&wide_hold()), 0.0);
    let digs: Vec<_> = out
        .grasps
        .iter()
        .filter(|g| g.kind == GraspKind::Dig)
        .collect();
    assert!(!digs.is_empty(), "{:?}", out.diagnostics);
    for g in digs {
        let (c, a) = (g.position, g.closing_axis);
        let at = |s: f64, t: f64| surface(c[0] + a[0] * s - a[1] * t, c[1] + a[1] * s + a[0] * t);
        // The grab lands where a jaw first meets the material (the highest
        // point under either jaw, as the eval's judge has it), sinks its
        // finger depth and takes what is above the tips.
        let n = 40;
        let highest = |s0: f64, s1: f64| {
            let mut top = f64::MIN;
            for i in 0..n {
                for j in 0..n {
                    let s = s0 + (s1 - s0) * (i as f64 + 0.5) / n as f64;
                    let t = grab.jaw_width * ((j as f64 + 0.5) / n as f64 - 0.5);
                    top = top.max(at(s, t));
                }
            }
            top
        };
        let h = grab.max_opening / 2.0;
        let land = highest(h, h + grab.jaw_thickness).max(highest(-h - grab.jaw_thickness, -h));
        let tip = land - grab.finger_depth;
        let mut bite = 0.0;
        for i in 0..n {
            for j in 0..n {
                let s = grab.max_opening * ((i as f64 + 0.5) / n as f64 - 0.5);
                let t = grab.jaw_width * ((j as f64 + 0.5) / n as f64 - 0.5);
                bite += (at(s, t) - tip).max(0.0);
            }
        }
        bite *= grab.max_opening * grab.jaw_width / (n * n) as f64;
        let est = g.bite_volume_m3.unwrap();
        assert!(
            (est - bite).abs() <= 0.3 * bite + 1.5,
            "at {:?} axis {:?}: estimated {est:.2} m³, lands and takes {bite:.2} m³",
            g.position,
            g.closing_axis
        );
    }
}

#[test]
fn too_wide_for_the_gripper_is_rejected() {
    let cam = nadir_camera(0.0, 0.0, 14.0, 260.0);
    // 3 m × 3.2 m slab: wider than the 2.5 m opening in every direction.
    let b = SynthBox {
        c: [0.0, 0.0],
        half: [1.5, 1.6],
        yaw: 0.0,
        height: 0.8,
    };
    let out = plan_simple(&render_boxes(&cam, &[b]), &cam, &hold_gripper(), None, 0.0);
    assert!(out.grasps.is_empty(), "{:?}", out.grasps);
    assert!(out.diagnostics.rejected.too_wide > 0);
    // The same slab with a gripper that opens 4 m is fine.
    let wide = GripperSpec {
        max_opening: 4.0,
        ..hold_gripper()
    };
    let out = plan_simple(&render_boxes(&cam, &[b]), &cam, &wide, None, 0.0);
    assert_eq!(out.grasps.len(), 1);
    assert!(out.grasps[0].width < 4.0);
}

#[test]
fn close_neighbour_forces_the_other_axis() {
    // A 2.0 × 1.0 box with a tall neighbour 0.15 m off its long side:
    // closing across the minor axis would put a jaw into the neighbour.
    let cam = nadir_camera(0.0, 0.0, 12.0, 300.0);
    let target = SynthBox {
        c: [0.0, 0.0],
        half: [1.0, 0.5],
        yaw: 0.0,
        height: 1.0,
    };
    let wall = SynthBox {
        c: [0.0, 0.5 + 0.15 + 0.5],
        half: [1.6, 0.5],
        yaw: 0.0,
        height: 1.6,
    };
    let out = plan_simple(
        &render_boxes(&cam, &[target, wall]),
        &cam,
        &hold_gripper(),
        None,
        0.0,
    );
    let g = out
        .grasps
        .iter()
        .find(|g| g.position[1].abs() < 0.3 && g.position[2] < 1.0)
        .expect("a grasp on the low box");
    assert!(
        g.closing_axis[0].abs() > 0.8,
        "jaws must close along x, away from the neighbour: {:?}",
        g.closing_axis
    );
    assert!((g.width - 2.0).abs() < 0.12, "width {}", g.width);
}

/// Two long bundles side by side, 0.22 m apart: a jaw (0.15 m thick) fits
/// down the gap only with less than the full lateral clearance (0.125 m a
/// side for a 2.5 m grab), and along their length they are too long to grip.
/// The jaws open narrower and go down as deep as the load calls for.
#[test]
fn a_jaw_goes_down_a_gap_narrower_than_the_full_clearance() {
    let cam = nadir_camera(0.0, 0.0, 12.0, 300.0);
    let bundle = |y: f64| SynthBox {
        c: [0.0, y],
        half: [3.0, 0.4],
        yaw: 0.0,
        height: 0.7,
    };
    let gap = 0.22;
    let boxes = [bundle(-(0.4 + gap / 2.0)), bundle(0.4 + gap / 2.0)];
    let g = hold_gripper();
    let out = plan_simple(&render_boxes(&cam, &boxes), &cam, &g, None, 0.0);
    let top = top_grasp(&out);
    assert!(
        top.closing_axis[1].abs() > 0.95,
        "jaws close across the bundles: {:?}",
        top.closing_axis
    );
    // The jaws grip most of the way down the 0.7 m load ...
    assert!(
        top.features.grip_depth >= 0.4,
        "grip {:.3}",
        top.features.grip_depth
    );
    // ... with the inner jaw inside the gap, clear of the neighbour.
    let opening = top.width + 2.0 * top.features.opening_margin;
    let own_centre_y = if top.position[1] < 0.0 {
        -(0.4 + gap / 2.0)
    } else {
        0.4 + gap / 2.0
    };
    let inner_jaw_outer_face =
        (top.position[1] - own_centre_y).abs() + opening / 2.0 + g.jaw_thickness;
    assert!(
        opening >= 0.8 && inner_jaw_outer_face <= 0.4 + gap + 0.01,
        "opening {opening:.3}, inner jaw reaches {inner_jaw_outer_face:.3} from the load's centre"
    );
    assert!(
        top.features.opening_margin < 0.125,
        "margin {:.3}",
        top.features.opening_margin
    );
}

/// Plans the hold eval's attempt `k` of `seed` from its sensor depth through
/// the service's pipeline (speckle fill included) and asserts that the top
/// grasp passes the eval's judge; `expect` checks the scene is the one meant.
/// Returns the top grasp.
fn assert_eval_attempt_passes(
    seed: u64,
    k: usize,
    expect: impl Fn(&quaygrasp::sim::scene::SceneObject),
) -> quaygrasp::grasp::Grasp {
    use quaygrasp::eval::{attempt, judge};
    let frame = attempt(Scenario::Hold, seed, k, true);
    expect(&frame.scene.objects[0]);
    let top = eval_top_grasp(&frame, None, true)
        .unwrap_or_else(|| panic!("seed {seed}, attempt {k}: no grasp"));
    let verdict = judge::judge(&frame.scene, &top);
    assert!(
        verdict.success(),
        "seed {seed}, attempt {k}: {:?} (width {:.2}, bite {:?})",
        verdict.failed,
        top.width,
        verdict.bite_m3
    );
    top
}

/// The top grasp the service plans for an eval frame from its sensor depth
/// (speckle fill included), the request carrying `unit_height_m` if given,
/// with the default unit-load catalogue or (`catalogue` false) none.
fn eval_top_grasp(
    frame: &sim::Frame,
    unit_height_m: Option<f64>,
    catalogue: bool,
) -> Option<quaygrasp::grasp::Grasp> {
    use quaygrasp::eval::{request, Mode};
    use quaygrasp::service::{reconstruct_and_plan, request::validate, Decoded};
    let mut raw = request(frame, Mode::Depth);
    raw.unit_height_m = unit_height_m;
    let decoded = validate(raw, &Default::default(), 5).unwrap();
    let decoded = match catalogue {
        true => decoded,
        false => Decoded {
            unit_loads: std::sync::Arc::from(Vec::new()),
            ..decoded
        },
    };
    let planned = reconstruct_and_plan(decoded, None).unwrap();
    planned.grasps.into_iter().next()
}

/// Loads side by side that the planner's first pass leaves without a grasp
/// (hold seed 11, attempt 22: bales under σ 9 cm, their faces 9° off the
/// nearest yaw sample; seed 14, attempt 213: drums side by side): every yaw
/// that fits reads as a corner. The last-resort pass keeps those yaws, the
/// plan says so, and the eval's judge passes the pick.
#[test]
fn a_frame_the_first_pass_leaves_empty_gets_a_last_resort_pick() {
    use quaygrasp::eval::{attempt, judge, request, Mode};
    use quaygrasp::service::{reconstruct_and_plan, request::validate};
    for (seed, k) in [(11, 22), (14, 213)] {
        let frame = attempt(Scenario::Hold, seed, k, true);
        let decoded = validate(request(&frame, Mode::Depth), &Default::default(), 5).unwrap();
        let planned = reconstruct_and_plan(decoded, None).unwrap();
        assert!(
            planned.diagnostics.last_resort,
            "seed {seed}, attempt {k}: the first pass found a grasp"
        );
        let top = planned.grasps.first().expect("a last-resort grasp");
        let verdict = judge::judge(&frame.scene, top);
        assert!(
            verdict.success(),
            "seed {seed}, attempt {k}: {:?}",
            verdict.failed
        );
    }
}

/// Stacks of sacks from the eval (hold seeds 11–15, sensor depth): the tiers
/// stand flush and the depth shows one tall load, so with neither the
/// stowage plan's unit height nor a unit-load catalogue the jaws grip 60 %
/// of the whole stack and their tips reach into the sack below, which
/// stands a centimetre or two out of line (`collision`). With
/// `unit_height_m`, or with the default catalogue (the sacks' footprint and
/// the tier counts their height allows), the tips stay inside the top sack
/// and the top grasp passes the eval's judge.
#[test]
fn a_stack_of_sacks_is_gripped_within_its_top_sack_given_its_unit_height_or_footprint() {
    use quaygrasp::eval::{attempt, judge, stowage_unit_height};
    for (seed, k) in [(11, 358), (12, 58), (13, 333), (15, 208)] {
        let frame = attempt(Scenario::Hold, seed, k, true);
        let top_sack = frame
            .scene
            .objects
            .iter()
            .max_by(|a, b| a.stack_level.cmp(&b.stack_level))
            .unwrap();
        assert_eq!(top_sack.class, "sack");
        assert!(
            top_sack.stack_level >= 1,
            "seed {seed}, attempt {k}: not a stack"
        );
        let unit = stowage_unit_height(&frame.scene).unwrap();
        let top_z = top_sack.pose.translation[2] + unit / 2.0;
        let plan = |hint: Option<f64>, catalogue: bool| {
            eval_top_grasp(&frame, hint, catalogue).expect("a grasp")
        };
        // The fingertips: the grasp centre is midway down the grip.
        let tip = |g: &quaygrasp::grasp::Grasp| g.position[2] - g.features.grip_depth / 2.0;
        let without = plan(None, false);
        assert!(
            tip(&without) < top_z - unit,
            "seed {seed}, attempt {k}: with neither the hint nor the catalogue the tips stop at {:.3}, above the sack below ({:.3})",
            tip(&without),
            top_z - unit
        );
        for (what, g) in [
            ("the hint", plan(Some(unit), false)),
            ("the catalogue", plan(None, true)),
        ] {
            assert!(
                tip(&g) > top_z - unit,
                "seed {seed}, attempt {k}, with {what}: tips at {:.3}, below the top sack's bottom {:.3}",
                tip(&g),
                top_z - unit
            );
            let verdict = judge::judge(&frame.scene, &g);
            assert!(
                verdict.success(),
                "seed {seed}, attempt {k}, with {what}: {:?}",
                verdict.failed
            );
        }
    }
}

/// The expectation that an eval scene's first load is a steel coil stowed
/// `variant` ("lying" or "standing").
fn steel_coil(variant: &'static str) -> impl Fn(&quaygrasp::sim::scene::SceneObject) {
    move |o| {
        assert_eq!(
            (o.class.as_str(), o.variant.as_deref()),
            ("steel_coil", Some(variant))
        )
    }
}

/// Loads side by side from the eval (hold seeds 14 and 16, sensor depth):
/// under 0.13–0.16 m cells, the cell centred in a jaw's path held the
/// neighbour's top though the neighbour's points lay beyond the jaw's outer
/// face, and the jaws found no room (timber packs, `no_grasp`) or met it
/// (a pipe bundle, `collision`). The sweep now tests the points inside the
/// jaw's exact footprint; the top grasp passes the eval's judge in all three.
#[test]
fn loads_side_by_side_from_the_eval_are_swept_by_their_points_not_whole_cells() {
    for (seed, k, class) in [
        (16, 194, "timber_pack"),
        (16, 219, "timber_pack"),
        (14, 216, "pipe_bundle"),
    ] {
        assert_eval_attempt_passes(seed, k, |o| assert_eq!(o.class, class));
    }
}

/// Loads stowed near the hatch's edge from the eval (hold seed 14, a sack
/// alone and a stack of cotton bales, sensor depth): with the full lateral
/// clearance a jaw left the hatch opening and the load got no grasp. The jaws
/// now open with less clearance there; the top grasp passes the eval's judge.
#[test]
fn loads_near_the_hatch_edge_from_the_eval_are_gripped_with_less_clearance() {
    for (seed, k, class) in [(14, 106, "sack"), (14, 348, "bale")] {
        assert_eval_attempt_passes(seed, k, |o| assert_eq!(o.class, class));
    }
}

/// A camera low over a heap near the hatch's edge, from the eval (hold seed
/// 16, attempt 124, sensor depth): no material in view keeps the open grab
/// clear of the coaming at every yaw, and the plan was empty. A grab closing
/// along that edge keeps only half its jaw width towards it; such a bite is
/// planned, its footprint keeps the clearance inside the hatch, and it passes
/// the eval's judge.
#[test]
fn a_heap_seen_only_near_the_hatch_edge_is_bitten_closing_along_it() {
    use quaygrasp::eval::{attempt, judge};
    let frame = attempt(Scenario::Hold, 16, 124, true);
    assert!(frame.scene.objects[0].heap.is_some());
    let top = eval_top_grasp(&frame, None, true).expect("a bite");
    assert_eq!(top.kind, GraspKind::Dig);
    let hatch = &frame.scene.structure.as_ref().unwrap().hatch;
    // The closing axis runs along the nearer hatch edge's direction.
    let c = top.position;
    let to_x_edge = (c[0] - hatch.min[0]).min(hatch.max[0] - c[0]);
    let to_y_edge = (c[1] - hatch.min[1]).min(hatch.max[1] - c[1]);
    let along = if to_x_edge < to_y_edge {
        top.closing_axis[1]
    } else {
        top.closing_axis[0]
    };
    assert!(
        along.abs() > 0.99,
        "closing axis {:?} at {c:?}",
        top.closing_axis
    );
    let verdict = judge::judge(&frame.scene, &top);
    assert!(
        verdict.success(),
        "{:?}, bite {:?}",
        verdict.failed,
        verdict.bite_m3
    );
}

/// Plans the bench eval's attempt `k` of `seed` from its sensor depth, checks
/// the targeted part is a `class`, runs `check` on it and the top grasp, and
/// asserts that the grasp passes the eval's judge.
fn assert_bench_attempt_passes(
    seed: u64,
    k: usize,
    class: &str,
    check: impl Fn(&quaygrasp::sim::scene::SceneObject, &quaygrasp::grasp::Grasp),
) {
    use quaygrasp::eval::{attempt, judge};
    let frame = attempt(Scenario::Bench, seed, k, true);
    let part = &frame.scene.objects[0];
    assert_eq!(part.class, class);
    let top = eval_top_grasp(&frame, None, true).expect("a grasp");
    check(part, &top);
    let verdict = judge::judge(&frame.scene, &top);
    assert!(
        verdict.success(),
        "seed {seed}, attempt {k}: {:?}",
        verdict.failed
    );
}

/// Calibration weights from the bench eval (seeds 14 and 15, sensor depth):
/// the knob is a top layer 20 mm above the body, which the depth edge's
/// dropped pixels cut off into separate lower layers. Gripped alone, the knob
/// held the fingers above the body (`width`, `depth`). The knob stands on the
/// body all round, so the jaws open for the body and reach their depth; the
/// top grasp passes the eval's judge.
#[test]
fn a_knob_on_its_body_is_gripped_by_the_body() {
    for (seed, k) in [(14, 17), (15, 53)] {
        assert_bench_attempt_passes(seed, k, "weight", |weight, top| {
            assert!(
                top.width > weight.size[0],
                "seed {seed}, attempt {k}: opened {:.3} for a {:.3} body",
                top.width,
                weight.size[0]
            );
        });
    }
}

/// Screwdrivers from the bench eval (seed 11, sensor depth): the shaft, 6–9
/// mm tall under σ of 2–3 mm, segments apart from the handle across the step
/// down, and the load's centre estimated from the handle alone lay 0.29 of the
/// screwdriver's length off its centre (every screwdriver's pose failed). The
/// jaws stay on the handle, the grasp passes, and the load's centre, taken
/// over the shaft too, is within the pose rule's 10 % of its length.
#[test]
fn a_screwdrivers_centre_is_estimated_over_its_shaft() {
    use quaygrasp::eval::judge;
    for k in [2, 11, 56] {
        assert_bench_attempt_passes(11, k, "screwdriver", |screwdriver, top| {
            let size = screwdriver.size[0];
            let c = screwdriver.pose.translation_vector();
            let [x, y, _] = top.object_centre.expect("a load centre");
            let off = (x - c.x).hypot(y - c.y);
            assert!(
                off <= judge::POSE_POSITION_SHARE * size,
                "attempt {k}: centre {off:.3} m off a {size:.3} m screwdriver"
            );
            let handle_off = (top.position[0] - c.x).hypot(top.position[1] - c.y);
            assert!(
                handle_off > 0.2 * size,
                "attempt {k}: the jaws hold the handle, {handle_off:.3} m off the centre"
            );
        });
    }
}

/// Calibration weights from the bench eval (seed 11, sensor depth) whose top
/// grasp holds the body, a lower part the knob claimed as its shoulder: the
/// body's own top layer is a ring whose far side the knob hides, and its
/// middle lay 8–10 mm towards the camera, twice the pose rule's 10 % of the
/// weight's 48 mm. The load's centre is the knob's, over the whole body.
#[test]
fn a_weight_gripped_by_its_body_is_centred_by_its_knob() {
    use quaygrasp::eval::judge;
    for k in [17, 26, 89] {
        assert_bench_attempt_passes(11, k, "weight", |weight, top| {
            let c = weight.pose.translation_vector();
            let [x, y, _] = top.object_centre.expect("a load centre");
            let off = (x - c.x).hypot(y - c.y);
            assert!(
                off <= judge::POSE_POSITION_SHARE * weight.size[0],
                "attempt {k}: centre {off:.4} m off a {:.3} m weight",
                weight.size[0]
            );
        });
    }
}

/// Gears from the bench eval (seeds 11 and 13, sensor depth), 11 mm tall
/// under σ of 2–4 mm: the outline's rim cells fall under the foreground
/// threshold and the top measured 13–18 mm narrow, so the jaws closed on the
/// teeth (`width`). A load that low gets a cell more each side; the opening
/// clears the gear and the top grasp passes the eval's judge.
#[test]
fn a_load_a_few_sigma_tall_on_a_bench_is_opened_for_its_lost_rim() {
    for (seed, k) in [(11, 60), (13, 15)] {
        assert_bench_attempt_passes(seed, k, "gear", |gear, top| {
            let opening = top.width + 2.0 * top.features.opening_margin;
            let extent =
                quaygrasp::eval::judge::extent_along(gear, &Vector3::from(top.closing_axis));
            assert!(
                opening > extent,
                "seed {seed}, attempt {k}: opened {opening:.3} for {extent:.3}"
            );
        });
    }
}

/// Loads of nearly one height stowed 7–18 cm apart, from the eval (hold seeds
/// 15 and 16, sensor depth): cells straddling the gap took the loads' tops,
/// so the two tops were one layer and the jaws closed on its middle, in the
/// gap (`stable`). The layer's points thin out to nothing along the gap; it
/// is split there, and the top grasp passes the eval's judge.
#[test]
fn loads_side_by_side_from_the_eval_are_split_where_their_points_show_the_gap() {
    for (seed, k, class) in [(15, 26, "crate"), (16, 122, "bale"), (15, 154, "big_bag")] {
        assert_eval_attempt_passes(seed, k, |o| assert_eq!(o.class, class));
    }
}

/// Loads stowed 0.1–0.3 m apart from the eval (hold seeds 12–14, sensor
/// depth), seen at 0.08–0.1 m a pixel: steel drums 0.88 m tall hide the gap's
/// floor, the cells straddling it hold both tops, and the gap is a band one
/// to three pixels wide with no points, too wide for the seam's windows. The
/// loads were one layer whose centre lay in the gap (`no_object`); the empty
/// band now splits them, and the top grasp passes the eval's judge.
#[test]
fn loads_side_by_side_from_the_eval_are_split_at_an_empty_band_between_them() {
    for (seed, k, class) in [(13, 338, "drum"), (14, 188, "drum"), (12, 182, "sack")] {
        assert_eval_attempt_passes(seed, k, |o| assert_eq!(o.class, class));
    }
}

/// Loads of different heights stowed touching or a few centimetres apart,
/// from the eval (hold seeds 11, 13 and 15, sensor depth): the cells' steps
/// between them stayed under the segmentation's threshold and the layer
/// reached a finger depth down, so the pair or three were one load, closed
/// across both (`stable`) or too wide for the jaws (`no_grasp`). The layer is
/// now cut where its cell tops step; the top grasp passes the eval's judge.
#[test]
fn loads_of_different_heights_side_by_side_from_the_eval_are_split_at_their_step() {
    for (seed, k, class) in [
        (11, 266, "pipe_bundle"),
        (13, 101, "crate"),
        (15, 69, "timber_pack"),
    ] {
        assert_eval_attempt_passes(seed, k, |o| assert_eq!(o.class, class));
    }
}

/// Sacks side by side from the eval (hold seeds 12, 15 and 16, sensor
/// depth): under σ of 3–8 cm a 0.2 m sack's top-layer widths differ by a few
/// per cent at random across yaws, and the near tie between yaws went to a
/// closing 23° off the sack's faces, narrower by noise (`axis`). In such a
/// tie the convex hull's face directions now win; the top grasp passes the
/// eval's judge in all three.
#[test]
fn sacks_side_by_side_from_the_eval_are_closed_on_a_face_in_a_near_tie() {
    for (seed, k) in [(12, 107), (15, 332), (16, 332)] {
        assert_eval_attempt_passes(seed, k, |o| assert_eq!(o.class, "sack"));
    }
}

/// Eval scenes whose pipe bundles stand side by side (hold seeds 11 and 15,
/// sensor depth; `quaygrasp eval --scenario hold --seed S --mode depth`):
/// under σ of 4–9 cm on 0.12–0.2 m cells, the cells of the gap beside a
/// bundle were walked into as its flank and opened for, and the inner jaw met
/// the neighbour or found no room (`no_object`, `stable`, `depth`). A load
/// whose top layer is already as wide as it stands tall has no rounder flank
/// to open for; the top grasp now passes the eval's judge in both.
#[test]
fn side_by_side_bundles_from_the_eval_are_not_opened_for_their_noisy_flanks() {
    for (seed, k) in [(11, 141), (15, 366)] {
        assert_eval_attempt_passes(seed, k, |o| assert_eq!(o.class, "pipe_bundle"));
    }
}

/// Lying steel coils from the eval (hold seeds 14 and 15, alone and side by
/// side; sensor depth): a near-square footprint has no narrowest direction to
/// speak of, and the jaws closed 15° off the coil's faces, across the
/// footprint's diagonal (`width`, `axis`). The crown, round across the coil
/// and straight along it, now sets the first yaw; the top grasp passes the
/// eval's judge in all four.
#[test]
fn lying_coils_from_the_eval_are_closed_square_to_their_crown() {
    for (seed, k) in [(14, 9), (15, 284)] {
        assert_eval_attempt_passes(seed, k, steel_coil("lying"));
    }
    // Side by side: the first load is the pair's other coil.
    for (seed, k) in [(14, 335), (15, 260)] {
        assert_eval_attempt_passes(seed, k, |o| assert_eq!(o.class, "steel_coil"));
    }
}

/// Standing steel coils from the eval whose rings the sensor saw as arcs
/// (hold seeds 14 and 15 alone, seed 13 a stack of two; sensor depth): each
/// arc was gripped as a narrow load beside the coil's centre, on its wall
/// (`width`, `stable`). An arc on a circle around an empty bore is now
/// completed to its ring, and the jaws close across the whole coil.
#[test]
fn standing_coils_seen_as_arcs_from_the_eval_are_gripped_across_the_whole_ring() {
    for (seed, k) in [(14, 234), (15, 184), (13, 361)] {
        assert_eval_attempt_passes(seed, k, steel_coil("standing"));
    }
}

/// Standing steel coils from the eval (hold seeds 11 and 13, sensor depth):
/// the sensor loses four in five returns off a polished top seen nearly
/// head-on, and the ring came to the planner as arcs, each gripped off the
/// coil's centre (`width`, `stable`). Filled from the returns that got
/// through, the ring is whole and the jaws close across the coil.
#[test]
fn standing_coils_from_the_eval_whose_tops_the_sensor_speckles_are_gripped_whole() {
    for (seed, k) in [(11, 209), (13, 234)] {
        assert_eval_attempt_passes(seed, k, steel_coil("standing"));
    }
}

/// Eval scenes with a gap the jaw fits between two loads (hold seed 14, timber
/// packs 0.34 m apart under 0.18 m cells; seed 13, pipe bundles; sensor
/// depth): the jaws' sweep, always a full cell past its blind margin, reached
/// beyond the jaw's outer face into the neighbour, and no grasp was left.
/// Reaching at most half a cell past the jaw's face, the jaw goes down the gap.
#[test]
fn loads_side_by_side_from_the_eval_are_gripped_down_a_gap_the_jaw_fits() {
    for (seed, k, class) in [(14, 119, "timber_pack"), (13, 366, "pipe_bundle")] {
        assert_eval_attempt_passes(seed, k, |o| assert_eq!(o.class, class));
    }
}

/// Sacks of one lot in a hold: two standing touching merge into one top
/// layer twice the others' size, and jaws centred on it would close on the
/// seam. The lone sacks rank first; the merged layer keeps a grasp, ranked
/// below them. Without a workspace (a bench) the rule does not apply.
#[test]
fn a_layer_twice_its_peers_size_ranks_below_them_in_a_hold() {
    let ws = test_workspace();
    let cam = nadir_camera(0.0, 0.0, 16.0, 300.0);
    let sack = |x: f64, y: f64, height: f64| SynthBox {
        c: [x, y],
        half: [0.5, 0.3],
        yaw: 0.0,
        height,
    };
    // The touching pair, a little taller: a cleaner, higher top, which
    // without the peers' evidence ranks it first.
    let boxes = [
        sack(0.0, -0.3, 0.24),
        sack(0.0, 0.3, 0.24),
        sack(-3.5, 1.5, 0.2),
        sack(3.5, -1.5, 0.2),
    ];
    let depth = render_boxes(&cam, &boxes);
    let on_pair = |g: &quaygrasp::grasp::Grasp| g.position[0].abs() < 1.0;
    let out = plan_simple(&depth, &cam, &hold_gripper(), Some(&ws), 0.0);
    let top = top_grasp(&out);
    assert!(!on_pair(top), "top grasp on the merged pair: {top:?}");
    assert!((top.position[0].abs() - 3.5).abs() < 0.1, "{top:?}");
    let pair = out
        .grasps
        .iter()
        .find(|g| on_pair(g))
        .expect("the pair's grasp");
    let ratio = pair.features.peer_area_ratio;
    assert!((1.8..2.3).contains(&ratio), "peer area ratio {ratio}");
    // A lone sack's peers are the other lone sack and the pair: median 1.5.
    let lone = top.features.peer_area_ratio;
    assert!((0.6..0.75).contains(&lone), "lone sack's ratio {lone}");

    let bench = plan_simple(&depth, &cam, &hold_gripper(), None, 0.0);
    assert!(bench
        .grasps
        .iter()
        .all(|g| g.features.peer_area_ratio == 0.0));
}

/// Sacks stacked flush look like one load as tall as the stack. Jaws driven
/// the full finger depth would reach past the top sack into the one below.
/// With measured depth and no unit known (the catalogue off) they grip 60 %
/// of the height (plus the top's noise), which holds a load that is one
/// piece and stays clear of most of the next sack down. With the default
/// catalogue the stack's sack footprint and height (three tiers of 0.2 m)
/// keep the tips inside the top sack, at least 60 % of it deep. A load
/// taller than the fingers still gets their full depth, and a prediction's
/// heights (about half the truth) bound nothing.
#[test]
fn jaws_grip_a_low_stack_only_as_deep_as_its_height_calls_for() {
    let ws = test_workspace();
    let cam = nadir_camera(0.0, 0.0, 16.0, 300.0);
    let stack = |height: f64| SynthBox {
        c: [0.5, 0.5],
        half: [0.5, 0.3],
        yaw: 0.0,
        height,
    };
    let g = hold_gripper();
    let catalogue = default_unit_loads();
    let grip_of = |height: f64, prediction_only: bool, unit_loads: &[UnitLoad]| {
        let depth = render_boxes(&cam, &[stack(height)]);
        let out = plan(&PlanRequest {
            depth: &depth,
            camera: &cam,
            gripper: &g,
            workspace: Some(&ws),
            floor_z: 0.0,
            max_grasps: 5,
            sensor_valid: None,
            prediction_only,
            unit_height: None,
            rgb: None,
            unit_loads,
        });
        top_grasp(&out).features.grip_depth
    };
    // Three 0.2 m sacks: 0.6 m, fingers 0.5 m deep.
    let low = grip_of(0.6, false, &[]);
    assert!(
        (0.36..0.42).contains(&low),
        "grip {low} on a 0.6 m stack (fingers {})",
        g.finger_depth
    );
    let in_top_sack = grip_of(0.6, false, &catalogue);
    assert!(
        (0.12..0.2).contains(&in_top_sack),
        "grip {in_top_sack} on three catalogued 0.2 m sacks"
    );
    for unit_loads in [&[][..], &catalogue[..]] {
        let tall = grip_of(1.2, false, unit_loads);
        assert!((tall - g.finger_depth).abs() < 1e-9, "grip {tall}");
        let predicted = grip_of(0.6, true, unit_loads);
        assert!(
            predicted > g.finger_depth - 0.05,
            "grip {predicted} on a predicted stack"
        );
    }
}

#[test]
fn box_by_the_coaming_is_not_grasped_through_it() {
    // A box 0.2 m inside the hatch edge at x = 7: minor-axis jaws along x
    // opened the full clearance (0.125 m, 0.15 m thick) would reach past the
    // coaming. Jaws along x are planned only with less clearance beside the
    // box, and stay inside the hatch. (On this noise-free frame the narrower
    // margin costs no confidence, and the box's one pick closes along x;
    // under noise the margin's term ranks that yaw lower.)
    let ws = test_workspace();
    let cam = nadir_camera(4.0, 0.0, 16.0, 300.0);
    let b = SynthBox {
        c: [7.0 - 0.2 - 0.5, 0.0],
        half: [0.5, 1.0],
        yaw: 0.0,
        height: 1.0,
    };
    let out = plan_simple(
        &render_boxes(&cam, &[b]),
        &cam,
        &hold_gripper(),
        Some(&ws),
        0.0,
    );
    assert!(!out.grasps.is_empty(), "{:?}", out.diagnostics);
    for g in &out.grasps {
        // The outer face of the jaw on the coaming's side.
        let reach = g.width / 2.0 + g.features.opening_margin + 0.15;
        let x_out = g.position[0] + reach * g.closing_axis[0].abs();
        let y_out = g.position[1] + reach * g.closing_axis[1].abs();
        assert!(x_out < 7.0 + 1e-6 && y_out < 4.0, "{g:?}");
        if g.closing_axis[0].abs() > 0.8 {
            assert!(g.features.opening_margin < 0.125, "{g:?}");
        }
    }
}

#[test]
fn stack_top_layer_is_the_one_grasped() {
    // Three boxes stacked (slightly offset): the grasp is on the top one.
    let cam = nadir_camera(0.0, 0.0, 10.0, 300.0);
    let boxes = [
        SynthBox {
            c: [0.0, 0.0],
            half: [0.8, 0.6],
            yaw: 0.0,
            height: 0.8,
        },
        SynthBox {
            c: [0.04, 0.03],
            half: [0.8, 0.6],
            yaw: 0.02,
            height: 1.6,
        },
        SynthBox {
            c: [-0.03, 0.02],
            half: [0.8, 0.6],
            yaw: -0.03,
            height: 2.4,
        },
    ];
    let out = plan_simple(
        &render_boxes(&cam, &boxes),
        &cam,
        &hold_gripper(),
        None,
        0.0,
    );
    let g = &out.grasps[0];
    assert!(
        (g.position[2] - (2.4 - 0.25)).abs() < 0.05,
        "{:?}",
        g.position
    );
    assert!((g.width - 1.2).abs() < 0.12, "width {}", g.width);
}

#[test]
fn all_invalid_depth_gives_an_empty_plan() {
    let cam = nadir_camera(0.0, 0.0, 10.0, 260.0);
    let g = hold_gripper();
    for fill in [0.0f32, f32::NAN, f32::INFINITY, -3.0] {
        let depth = DepthImage::new(320, 240, vec![fill; 320 * 240]);
        let out = plan_simple(&depth, &cam, &g, None, 0.0);
        assert!(out.grasps.is_empty());
    }
    // Wrong buffer length, zero size, broken camera, broken gripper, NaN floor.
    let short = DepthImage::new(320, 240, vec![5.0; 100]);
    assert!(plan_simple(&short, &cam, &g, None, 0.0).grasps.is_empty());
    let empty = DepthImage::new(0, 0, vec![]);
    assert!(plan_simple(&empty, &cam, &g, None, 0.0).grasps.is_empty());
    let b = SynthBox {
        c: [0.0, 0.0],
        half: [0.6, 0.4],
        yaw: 0.0,
        height: 1.0,
    };
    let depth = render_boxes(&cam, &[b]);
    let mut bad_cam = cam;
    bad_cam.fx = f64::NAN;
    assert!(plan_simple(&depth, &bad_cam, &g, None, 0.0)
        .grasps
        .is_empty());
    let bad_g = GripperSpec {
        max_opening: -1.0,
        ..g
    };
    assert!(plan_simple(&depth, &cam, &bad_g, None, 0.0)
        .grasps
        .is_empty());
    let bad_ws = Workspace {
        hold_min: [1.0, 1.0, 1.0],
        hold_max: [0.0, 0.0, 0.0],
        ..test_workspace()
    };
    let _ = plan_simple(&depth, &cam, &g, Some(&bad_ws), f64::NAN);
    let zero = plan(&PlanRequest {
        depth: &depth,
        camera: &cam,
        gripper: &g,
        workspace: None,
        floor_z: 0.0,
        max_grasps: 0,
        sensor_valid: None,
        prediction_only: false,
        unit_height: None,
        rgb: None,
        unit_loads: &default_unit_loads(),
    });
    assert!(zero.grasps.is_empty());
}

#[test]
fn nan_depth_values_are_ignored() {
    let cam = nadir_camera(0.0, 0.0, 10.0, 300.0);
    let b = SynthBox {
        c: [0.2, 0.1],
        half: [0.9, 0.5],
        yaw: 0.3,
        height: 1.2,
    };
    let clean = render_boxes(&cam, &[b]);
    let mut holed = clean.clone();
    for (i, z) in holed.data.iter_mut().enumerate() {
        if i % 7 == 0 {
            *z = f32::NAN;
        } else if i % 11 == 0 {
            *z = f32::INFINITY;
        } else if i % 13 == 0 {
            *z = -1.0;
        }
    }
    let g = hold_gripper();
    let a = plan_simple(&clean, &cam, &g, None, 0.0);
    let b2 = plan_simple(&holed, &cam, &g, None, 0.0);
    assert_eq!(a.grasps.len(), 1);
    assert_eq!(b2.grasps.len(), 1);
    let (ga, gb) = (&a.grasps[0], &b2.grasps[0]);
    for i in 0..3 {
        assert!((ga.position[i] - gb.position[i]).abs() < 0.08);
    }
    assert!((ga.width - gb.width).abs() < 0.1);
    assert!(gb.position.iter().all(|v| v.is_finite()));
}

#[test]
fn sensor_valid_share_lowers_confidence() {
    let cam = nadir_camera(0.0, 0.0, 10.0, 300.0);
    let b = SynthBox {
        c: [0.0, 0.0],
        half: [0.9, 0.5],
        yaw: 0.0,
        height: 1.2,
    };
    let depth = render_boxes(&cam, &[b]);
    let g = hold_gripper();
    let run = |valid: Option<&[bool]>| plan_measured(&depth, &cam, &g, valid, 3);
    let measured = run(Some(&vec![true; 320 * 240]));
    let predicted = run(Some(&vec![false; 320 * 240]));
    let (m, p) = (&measured.grasps[0], &predicted.grasps[0]);
    assert!(m.features.valid_share > 0.9);
    assert!(p.features.valid_share < 0.1);
    assert!(p.confidence < m.confidence);
}

#[test]
fn gripper_json_defaults_jaw_thickness_and_kind() {
    let g: GripperSpec =
        serde_json::from_str(r#"{"max_opening": 2.5, "jaw_width": 0.3, "finger_depth": 0.5}"#)
            .unwrap();
    assert_eq!(g.jaw_thickness, 0.3 * GripperSpec::DEFAULT_THICKNESS_RATIO);
    assert_eq!(g.kind, GripperKind::Unspecified);
    let g: GripperSpec = serde_json::from_str(
        r#"{"max_opening": 2.5, "jaw_width": 0.3, "finger_depth": 0.5, "jaw_thickness": 0.1, "kind": "tongs"}"#,
    )
    .unwrap();
    assert_eq!(g.jaw_thickness, 0.1);
    assert_eq!(g.kind, GripperKind::Tongs);
    assert_eq!(g.capacity_m3, None);
    let g: GripperSpec = serde_json::from_str(
        r#"{"max_opening": 5.0, "jaw_width": 2.5, "finger_depth": 1.0, "capacity_m3": 12.5}"#,
    )
    .unwrap();
    assert_eq!(g.capacity_m3, Some(12.5));
    // Every wire name parses, to the kind it names.
    for name in GripperKind::NAMES {
        let k = GripperKind::parse(name).unwrap();
        assert_eq!(serde_json::to_value(k).unwrap(), name);
    }
    let w: Workspace =
        serde_json::from_value(serde_json::to_value(test_workspace()).unwrap()).unwrap();
    assert_eq!(w, test_workspace());
}

// ---------------------------------------------------------------- simulated frames

struct Tally {
    /// Frames with nothing reachable (not counted in `frames`), and of
    /// those the ones the planner rightly left empty or rated below 0.3.
    unreachable: usize,
    unreachable_declined: usize,
    frames: usize,
    hits: usize,
    empty: usize,
    mask_hits: usize,
    /// Picks whose object has nothing resting on it.
    picks: usize,
    free_top: usize,
    /// |width − true width| where the truth is defined.
    width_err: Vec<f64>,
}

impl Tally {
    fn rate(&self) -> f64 {
        self.hits as f64 / self.frames.max(1) as f64
    }

    fn median_width_err(&self) -> f64 {
        let mut e = self.width_err.clone();
        e.sort_by(f64::total_cmp);
        e.get(e.len() / 2).copied().unwrap_or(0.0)
    }
}

fn plan_frame(frame: &sim::Frame, sensor: bool) -> PlanOutput {
    plan_frame_as(frame, sensor, false)
}

/// [`plan_frame`], saying whether the depth is to be taken as a prediction alone.
fn plan_frame_as(frame: &sim::Frame, sensor: bool, prediction_only: bool) -> PlanOutput {
    let scene = &frame.scene;
    let im = &frame.images;
    let data = if sensor {
        im.sensor_depth.clone().expect("sensor depth")
    } else {
        im.depth.clone()
    };
    let depth = DepthImage::new(im.width, im.height, data);
    let gripper = GripperSpec::from(&scene.gripper);
    let ws = scene.structure.as_ref().map(Workspace::from);
    let floor_z = scene
        .structure
        .as_ref()
        .map(|s| s.floor_z)
        .or(scene.table_z)
        .unwrap_or(0.0);
    plan(&PlanRequest {
        depth: &depth,
        camera: &scene.camera,
        gripper: &gripper,
        workspace: ws.as_ref(),
        floor_z,
        max_grasps: 5,
        sensor_valid: None,
        prediction_only,
        unit_height: None,
        rgb: None,
        unit_loads: &default_unit_loads(),
    })
}

fn judge(frames: &[sim::Frame], sensor: bool, margin: f64, label: &str) -> Tally {
    let mut t = Tally {
        unreachable: 0,
        unreachable_declined: 0,
        frames: 0,
        hits: 0,
        empty: 0,
        mask_hits: 0,
        picks: 0,
        free_top: 0,
        width_err: Vec::new(),
    };
    for f in frames {
        let out = plan_frame(f, sensor);
        if !has_reachable_load(&f.scene) {
            t.unreachable += 1;
            if out.grasps.first().is_none_or(|g| g.confidence < 0.3) {
                t.unreachable_declined += 1;
            }
            continue;
        }
        t.frames += 1;
        let Some(g) = out.grasps.first() else {
            t.empty += 1;
            eprintln!(
                "[{label}] frame {} ({:?}): no grasp; {:?}",
                f.scene.index, f.scene.arrangement, out.diagnostics
            );
            continue;
        };
        assert!(out
            .grasps
            .windows(2)
            .all(|w| w[0].confidence >= w[1].confidence));
        assert!((0.0..=1.0).contains(&g.confidence));
        let ok = on_real_object(f, g, margin);
        let id = f.images.mask[(g.pixel[1] * f.images.width + g.pixel[0]) as usize];
        if id != 0 {
            t.mask_hits += 1;
        }
        if let Some(o) = picked_object(&f.scene, g, margin).filter(|_| g.kind == GraspKind::Pick) {
            t.picks += 1;
            if !f.scene.carries_load(o) {
                t.free_top += 1;
            }
            if let Some(w) = true_width(o, g.closing_axis) {
                t.width_err.push((g.width - w).abs());
            }
        }
        if ok {
            t.hits += 1;
        } else {
            eprintln!(
                "[{label}] frame {} ({:?}, {:?}): top grasp off the objects: {:?} {:?} w {:.2} c {:.2} mask {id}",
                f.scene.index,
                f.scene.arrangement,
                f.scene.objects.iter().map(|o| o.class.as_str()).collect::<Vec<_>>(),
                g.kind,
                g.position,
                g.width,
                g.confidence
            );
        }
    }
    eprintln!(
        "[{label}] top grasp on a real object: {}/{} = {:.1} % (mask hit {:.1} %, empty plans {}); \
         picks on a free top {}/{}; median |width error| {:.3} m over {}; \
         frames with nothing reachable {} (declined {})",
        t.hits,
        t.frames,
        100.0 * t.rate(),
        100.0 * t.mask_hits as f64 / t.frames as f64,
        t.empty,
        t.free_top,
        t.picks,
        t.median_width_err(),
        t.width_err.len(),
        t.unreachable,
        t.unreachable_declined
    );
    t
}

fn simulate(
    scenario: Scenario,
    seed: u64,
    range: std::ops::Range<u64>,
    bulk: Option<bool>,
) -> Vec<sim::Frame> {
    let spec = SceneSpec {
        sensor: true,
        bulk,
        ..Default::default()
    };
    range
        .map(|i| sim::simulate(scenario, seed, i, 320, 240, &spec))
        .collect()
}

#[test]
fn hold_acceptance_sensor_and_ground_truth_depth() {
    // 40 frames as the simulator draws them (about 30 % bulk) plus 10 forced bulk.
    let mut frames = simulate(Scenario::Hold, 2024, 0..40, None);
    frames.extend(simulate(Scenario::Hold, 4048, 0..10, Some(true)));
    let bulk = frames
        .iter()
        .filter(|f| f.scene.objects.iter().any(|o| o.heap.is_some()))
        .count();
    eprintln!("hold frames: {} ({} bulk)", frames.len(), bulk);
    let sensor = judge(&frames, true, 0.10, "hold sensor");
    let truth = judge(&frames, false, 0.10, "hold truth");
    assert!(sensor.rate() >= 0.9, "sensor depth: {:.3}", sensor.rate());
    assert!(
        truth.rate() >= 0.9,
        "ground-truth depth: {:.3}",
        truth.rate()
    );
    assert!(truth.rate() >= sensor.rate() - 0.02);
    for t in [&sensor, &truth] {
        // Top grasps go to loads with nothing resting on them, at true widths.
        assert!(t.free_top as f64 >= 0.9 * t.picks as f64);
        assert!(t.median_width_err() < 0.12, "{}", t.median_width_err());
    }
    // Every grasp stays inside the hatch opening.
    for f in &frames {
        let s = f.scene.structure.as_ref().unwrap();
        for g in plan_frame(f, true).grasps {
            let half = g.width / 2.0;
            for (i, v) in g.position.iter().take(2).enumerate() {
                assert!(*v - half * g.closing_axis[i].abs() >= s.hatch.min[i] - 1e-6);
                assert!(*v + half * g.closing_axis[i].abs() <= s.hatch.max[i] + 1e-6);
            }
        }
    }
}

#[test]
fn bench_acceptance() {
    let frames = simulate(Scenario::Bench, 77, 0..27, None);
    let sensor = judge(&frames, true, 0.01, "bench sensor");
    let truth = judge(&frames, false, 0.01, "bench truth");
    assert!(
        truth.rate() >= 0.9,
        "bench ground truth: {:.3}",
        truth.rate()
    );
    assert!(sensor.rate() >= 0.75, "bench sensor: {:.3}", sensor.rate());
    assert!(
        truth.median_width_err() < 0.01,
        "{}",
        truth.median_width_err()
    );
    // Widths never exceed the 85 mm gripper.
    for f in &frames {
        for g in plan_frame(f, false).grasps {
            assert!(g.width <= 0.085 + 1e-9);
        }
    }
}

/// The eval's `k`-th hold attempt with sensor depth (`quaygrasp eval`'s
/// protocol cell and redraws), so a test can pin a case the harness found.
fn eval_frame(seed: u64, k: usize) -> sim::Frame {
    let cells = quaygrasp::eval::protocol(Scenario::Hold, true);
    let cell = &cells[k % cells.len()];
    let scene = (0..50u64)
        .map(|r| {
            sim::generate_scene(
                Scenario::Hold,
                seed,
                k as u64 + r * 1_000_000,
                320,
                240,
                &cell.spec,
            )
        })
        .find(has_reachable_load)
        .expect("a reachable scene");
    let images = sim::render::render(&scene);
    sim::Frame { scene, images }
}

/// A heap seen only in part (one flank rising out of the view, bare tank
/// top beside it) segments like one uneven unit load, and no pick on it
/// would hold. It is dug, and the bite takes at least half the grab's
/// capacity by the eval's judge. Cases from the eval's bulk cell that were
/// picked (and missed) before. On a prediction alone the same shape is not
/// evidence enough to dig: it is never dug.
#[test]
fn a_heap_seen_in_part_is_dug_not_picked() {
    for (seed, k) in [(11, 99), (12, 49), (12, 324)] {
        let mut f = eval_frame(seed, k);
        // The request does not name the tool: the scene must decide.
        let named = std::mem::replace(&mut f.scene.gripper.kind, "unspecified".into());
        assert_top_dig_succeeds(&f, &format!("seed {seed} attempt {k}"));
        let predicted = plan_frame_as(&f, true, true);
        assert!(
            predicted.grasps.iter().all(|g| g.kind == GraspKind::Pick),
            "seed {seed} attempt {k}: {:?}",
            predicted.grasps
        );
        // Named, the clamshell grab digs on the prediction too.
        f.scene.gripper.kind = named;
        let predicted = plan_frame_as(&f, true, true);
        assert!(
            !predicted.grasps.is_empty()
                && predicted.grasps.iter().all(|g| g.kind == GraspKind::Dig),
            "seed {seed} attempt {k}: {:?}",
            predicted.grasps
        );
    }
}

/// The top grasp planned on `f`'s sensor depth is a dig the eval's judge passes.
fn assert_top_dig_succeeds(f: &sim::Frame, label: &str) {
    let out = plan_frame(f, true);
    let g = out.grasps.first().expect("a grasp");
    assert_eq!(g.kind, GraspKind::Dig, "{label}: {g:?}");
    let v = quaygrasp::eval::judge::judge(&f.scene, g);
    assert!(
        v.success(),
        "{label}: {:?} bite {:?} est {:?}",
        v.failed,
        v.bite_m3,
        g.bite_volume_m3
    );
}

/// A camera a few metres over a high heap sees less than one grab's
/// footprint: no bite centre lies a whole open grab in from the view's edge.
/// It still gets a bite, judged a success (seed 11's attempt 124 had none).
#[test]
fn a_view_smaller_than_the_grab_still_gets_a_bite() {
    assert_top_dig_succeeds(&eval_frame(11, 124), "seed 11 attempt 124");
}

/// A prediction's top is a guess: a 2 m load 4 m off the nadir of a camera
/// 16 m up, predicted at 1.2 m. In a hold the jaws go down beside it to the
/// tank top's clearance (5 % of the fingers), since fingertips held above
/// the true top lose the load; without a workspace (a bench), and on measured
/// heights, they grip the finger depth below the top they see.
#[test]
fn a_predictions_jaws_in_a_hold_go_down_to_the_free_space_under_them() {
    let cam = nadir_camera(0.0, 0.0, 16.0, 300.0);
    let load = SynthBox {
        c: [4.0, 0.0],
        half: [0.5, 0.3],
        yaw: 0.0,
        height: 1.2,
    };
    let depth = render_boxes(&cam, &[load]);
    let ws = test_workspace();
    let gripper = hold_gripper();
    let tips = |workspace: Option<&Workspace>, prediction: bool| {
        let out = plan_depth(&depth, &cam, &gripper, workspace, 0.0, prediction);
        let g = top_grasp(&out);
        assert!((g.position[0] - 4.0).abs() < 0.3, "{:?}", g.position);
        g.position[2] - g.features.grip_depth / 2.0
    };
    let down = tips(Some(&ws), true);
    assert!(
        (down - 0.05 * gripper.finger_depth).abs() < 0.03,
        "tips at {down}"
    );
    for (workspace, prediction) in [(None, true), (Some(&ws), false)] {
        let tip = tips(workspace, prediction);
        assert!(
            tip > 0.5,
            "workspace {}, prediction {prediction}: tips at {tip}",
            workspace.is_some()
        );
    }
}

/// A predicted "load" 6 m tall under a camera 16 m up stands higher than a
/// quarter of the camera's height: most likely the hold's structure. Beside
/// a 1 m load it is not planned; alone it is, as the last resort; on measured
/// heights it is planned as any load.
#[test]
fn a_predicted_top_as_high_as_structure_is_planned_only_when_nothing_else_is() {
    let cam = nadir_camera(0.0, 0.0, 16.0, 300.0);
    let block_at = |x: f64, height: f64| SynthBox {
        c: [x, 0.0],
        half: [0.5, 0.3],
        yaw: 0.0,
        height,
    };
    let (tall, load) = (block_at(-3.0, 6.0), block_at(3.0, 1.0));
    let ws = test_workspace();
    let g = hold_gripper();
    let on_tall = |out: &PlanOutput| out.grasps.iter().any(|p| p.position[0] < 0.0);
    let both = render_boxes(&cam, &[tall, load]);
    let predicted = plan_depth(&both, &cam, &g, Some(&ws), 0.0, true);
    assert!(!predicted.grasps.is_empty() && !on_tall(&predicted));
    assert_eq!(predicted.diagnostics.rejected.structure, 1);
    assert!(on_tall(&plan_depth(&both, &cam, &g, Some(&ws), 0.0, false)));
    let alone = plan_depth(&render_boxes(&cam, &[tall]), &cam, &g, Some(&ws), 0.0, true);
    assert!(on_tall(&alone) && alone.diagnostics.last_resort);
}

/// A screwdriver as the colour refinement of a prediction gives it
/// (src/depth/refine.rs): one flat top 2 cm high over its whole outline, a
/// handle 3 cm wide and a shaft 8 mm wide along the same axis. The jaws centre
/// on the top's points, most of them the handle's; on predicted heights the
/// plan's estimate of the load's centre is the middle of the outline, and on
/// measured heights it is the jaws' centre.
#[test]
fn the_load_centre_of_a_handle_and_shaft_is_their_middle_on_predicted_heights() {
    let cam = nadir_camera(0.0, 0.0, 0.8, 300.0);
    let handle = SynthBox {
        c: [-0.05, 0.0],
        half: [0.045, 0.015],
        yaw: 0.0,
        height: 0.02,
    };
    let shaft = SynthBox {
        c: [0.055, 0.0],
        half: [0.06, 0.004],
        yaw: 0.0,
        height: 0.02,
    };
    // The outline runs from x = −0.095 to 0.115: its middle is x = 0.01.
    let depth = render_boxes(&cam, &[handle, shaft]);
    let bench = bench_gripper(0.025);
    let predicted = plan_depth(&depth, &cam, &bench, None, 0.0, true);
    let g = top_grasp(&predicted);
    assert!(
        g.position[0] < -0.01,
        "jaws towards the handle: {:?}",
        g.position
    );
    let c = g.object_centre.expect("a pick carries its load's centre");
    assert!((c[0] - 0.01).abs() < 0.005 && c[1].abs() < 0.003, "{c:?}");
    let measured = plan_simple(&depth, &cam, &bench, None, 0.0);
    let g = top_grasp(&measured);
    assert_eq!(g.object_centre, Some(g.position));
}

/// A prediction blurs a load's heights, and its top layer is one part of the
/// load: here a block whose top the prediction slopes by 1 cm from end to
/// end. On predicted heights the jaws go to the footprint's centroid,
/// the middle of the block, within the judge's stable region (a fifth of its
/// length); centred on the top layer they landed on the left half. With
/// measured heights the top layer is the load's top face, and the jaws keep
/// to it.
#[test]
fn on_predicted_heights_the_jaws_centre_on_the_whole_footprint_not_its_top_layer() {
    let cam = nadir_camera(0.0, 0.0, 0.8, 300.0);
    // 0.1 × 0.04 m, its top falling from 3 cm at the left end to 2 cm at the right.
    let depth = render_surface(&cam, 0.8, |x, y| {
        if x.abs() <= 0.05 && y.abs() <= 0.02 {
            0.025 - 0.1 * x
        } else {
            0.0
        }
    });
    let bench = bench_gripper(0.025);
    let predicted = plan_depth(&depth, &cam, &bench, None, 0.0, true);
    let g = top_grasp(&predicted);
    assert!(
        g.position[0].abs() < 0.2 * 0.1 && g.position[1].abs() < 0.2 * 0.04,
        "jaws at the block's middle: {:?}",
        g.position
    );
    let measured = plan_simple(&depth, &cam, &bench, None, 0.0);
    let g = top_grasp(&measured);
    assert!(
        g.position[0] < -0.01,
        "jaws on the top face: {:?}",
        g.position
    );
}

/// A block a little wider than the gripper opens (88 mm against 85 mm): on
/// measured heights it is too wide, and the plan has no grasp; on
/// predicted heights, whose outlines run wide, the last resort tries it at the
/// full opening, with the lower confidence a grasp at the full opening gets.
#[test]
fn a_predicted_load_a_little_wider_than_the_opening_is_tried_at_the_full_opening() {
    let cam = nadir_camera(0.0, 0.0, 0.8, 300.0);
    let block = SynthBox {
        c: [0.0, 0.0],
        half: [0.09, 0.044],
        yaw: 0.0,
        height: 0.03,
    };
    let depth = render_boxes(&cam, &[block]);
    let bench = bench_gripper(0.025);
    let measured = plan_simple(&depth, &cam, &bench, None, 0.0);
    assert!(measured.grasps.is_empty(), "{:?}", measured.grasps);
    assert!(measured.diagnostics.rejected.too_wide > 0);
    let predicted = plan_depth(&depth, &cam, &bench, None, 0.0, true);
    assert!(predicted.diagnostics.last_resort);
    let g = top_grasp(&predicted);
    assert!((g.width - bench.max_opening).abs() < 1e-9, "{}", g.width);
    assert!(g.confidence < 0.75, "{}", g.confidence);
}

/// Heaps whose crest offers a bite estimated barely over half the grab's
/// capacity (hold seeds 11, 26, 31 and 40, sensor depth): the estimate runs
/// high, the crest's bite took under half, and a bite lower down estimated
/// well over half takes it. The top bite is sure of its margin and passes
/// the eval's judge.
#[test]
fn a_sure_bite_lower_down_beats_a_marginal_one_on_the_crest() {
    for (seed, k) in [(11, 199), (26, 324), (31, 324), (40, 224)] {
        let top = assert_eval_attempt_passes(seed, k, |o| assert!(o.heap.is_some()));
        assert_eq!(top.kind, GraspKind::Dig, "seed {seed}, attempt {k}");
        assert!(
            top.features.capacity_fill > 1.5,
            "seed {seed}, attempt {k}: estimate {:.2} of half the capacity",
            top.features.capacity_fill
        );
    }
}

/// A bite's estimate (`bite_volume_m3`, what the crane is told it will lift)
/// against the eval judge's bite of the simulator's heap, over the digs of
/// hold seeds 11–13 whose jaws are both in view (sensor depth): unbiased at
/// the median, and within 10 % for most. Measured from the cells' raw tops
/// (each the highest point binned, lifted by the noise) the median was 0.93.
#[test]
fn a_bite_seen_whole_is_estimated_within_ten_percent() {
    use quaygrasp::eval::{attempt, judge};
    let mut ratios = Vec::new();
    for seed in 11..=13 {
        for k in (24..375).step_by(25) {
            let frame = attempt(Scenario::Hold, seed, k, true);
            let Some(top) = eval_top_grasp(&frame, None, true) else {
                continue;
            };
            if top.kind != GraspKind::Dig || top.features.edge_rim > 0.0 {
                continue;
            }
            let estimate = top.bite_volume_m3.expect("a dig's estimate");
            let judged = judge::judge(&frame.scene, &top).bite_m3.unwrap();
            ratios.push(judged / estimate);
        }
    }
    assert!(ratios.len() >= 20, "{} digs in view", ratios.len());
    ratios.sort_by(f64::total_cmp);
    let median = ratios[ratios.len() / 2];
    let within = ratios.iter().filter(|r| (*r - 1.0).abs() <= 0.1).count();
    assert!(
        (0.95..=1.05).contains(&median),
        "median {median:.3} of {ratios:.2?}"
    );
    assert!(
        within * 10 >= ratios.len() * 8,
        "{within} of {} within 10 %: {ratios:.2?}",
        ratios.len()
    );
}

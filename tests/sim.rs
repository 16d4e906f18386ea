//! The simulator's promises: determinism, the contract's geometry, masks that
//! agree with scene.json, physically resting stacks, and clear CLI errors.

use nalgebra::{Point3, Vector3};
use quaygrasp::rng::Rng;
use quaygrasp::sim::geometry::Ray;
use quaygrasp::sim::scene::{Arrangement, Scenario, Scene, SceneObject, Shape};
use quaygrasp::sim::world::{object_sdf, World};
use quaygrasp::sim::{self, SceneSpec};
use std::path::Path;
use std::process::Command;

fn run_to(dir: &Path, scenario: Scenario, seed: u64, count: u64) {
    let config = sim::RunConfig {
        scenario,
        count,
        seed,
        width: 160,
        height: 120,
        spec: SceneSpec {
            sensor: true,
            ..Default::default()
        },
    };
    sim::run(&config, dir, &indicatif::ProgressBar::hidden()).unwrap();
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    for frame in std::fs::read_dir(dir).unwrap() {
        let frame = frame.unwrap().path();
        if !frame.is_dir() {
            continue;
        }
        for f in std::fs::read_dir(&frame).unwrap() {
            let f = f.unwrap().path();
            let name = f.strip_prefix(dir).unwrap().display().to_string();
            out.push((name, std::fs::read(&f).unwrap()));
        }
    }
    out.sort();
    out
}

#[test]
fn same_seed_same_bytes_other_seed_other_scenes() {
    for scenario in [Scenario::Hold, Scenario::Bench] {
        let (a, b, c) = (
            tempfile::tempdir().unwrap(),
            tempfile::tempdir().unwrap(),
            tempfile::tempdir().unwrap(),
        );
        run_to(a.path(), scenario, 7, 6);
        run_to(b.path(), scenario, 7, 6);
        run_to(c.path(), scenario, 8, 6);
        let (fa, fb, fc) = (files(a.path()), files(b.path()), files(c.path()));
        assert_eq!(
            fa.len(),
            6 * 5,
            "rgb, depth, sensor_depth, mask and scene.json per frame"
        );
        assert!(
            fa == fb,
            "{scenario:?}: a rerun with the same seed must be byte-identical"
        );
        let differing = fa.iter().zip(&fc).filter(|(x, y)| x.1 != y.1).count();
        assert!(
            differing >= 6 * 4,
            "{scenario:?}: another seed must give other scenes ({differing} files differ)"
        );
    }
}

fn read_u16_png(path: &Path) -> Vec<u16> {
    image::open(path).unwrap().into_luma16().into_raw()
}

#[test]
fn a_rendered_table_back_projects_to_its_height() {
    for index in 0..4 {
        let spec = SceneSpec {
            groups: Some(0),
            ..Default::default()
        };
        let frame = sim::simulate(Scenario::Bench, 21, index, 320, 240, &spec);
        let scene = &frame.scene;
        assert!(scene.objects.is_empty());
        let table_z = scene.table_z.unwrap();
        let dir = tempfile::tempdir().unwrap();
        sim::write_frame(&frame, dir.path()).unwrap();
        let depth_mm = read_u16_png(&dir.path().join("depth.png"));
        let cam = &scene.camera;
        let (mut worst_exact, mut worst_file) = (0f64, 0f64);
        for v in 0..cam.height {
            for u in 0..cam.width {
                let i = (v * cam.width + u) as usize;
                let z = frame.images.depth[i] as f64;
                assert!(z > 0.0, "the table fills the view");
                let p = cam.pixel_to_world(u as f64, v as f64, z);
                worst_exact = worst_exact.max((p.z - table_z).abs());
                let p = cam.pixel_to_world(u as f64, v as f64, depth_mm[i] as f64 / 1000.0);
                worst_file = worst_file.max((p.z - table_z).abs());
            }
        }
        assert!(
            worst_exact < 1e-5,
            "in-memory depth: {worst_exact} m off the plane"
        );
        assert!(worst_file < 1e-3, "depth.png: {worst_file} m off the plane");
    }
}

fn sample_scenes() -> Vec<sim::Frame> {
    let mut frames = Vec::new();
    for i in 0..16 {
        frames.push(sim::simulate(
            Scenario::Hold,
            5,
            i,
            160,
            120,
            &SceneSpec::default(),
        ));
        frames.push(sim::simulate(
            Scenario::Bench,
            5,
            i,
            160,
            120,
            &SceneSpec::default(),
        ));
    }
    for arrangement in [Arrangement::Stacked, Arrangement::SideBySide] {
        for class in quaygrasp::sim::cargo::HOLD_CLASSES {
            let spec = SceneSpec {
                class: Some(class.into()),
                arrangement: Some(arrangement),
                groups: Some(1),
                ..Default::default()
            };
            frames.push(sim::simulate(Scenario::Hold, 9, 0, 160, 120, &spec));
        }
    }
    frames
}

#[test]
fn mask_ids_are_scene_objects() {
    for frame in sample_scenes() {
        let ids: std::collections::HashSet<u16> =
            frame.scene.objects.iter().map(|o| o.id).collect();
        for &m in &frame.images.mask {
            assert!(
                m == 0 || ids.contains(&m),
                "mask id {m} is not in scene.json"
            );
        }
        let mut sorted: Vec<u16> = frame.scene.objects.iter().map(|o| o.id).collect();
        sorted.sort();
        assert_eq!(
            sorted,
            (1..=sorted.len() as u16).collect::<Vec<_>>(),
            "ids run 1..n"
        );
    }
}

/// Points on an object that a camera might see: its centre and points towards its extents.
fn probe_points(o: &SceneObject) -> Vec<Point3<f64>> {
    let r = o.pose.rotation_matrix();
    let t = o.pose.translation_vector();
    let half = Vector3::from(o.size) * 0.5;
    let mut pts = vec![Point3::from(t)];
    for sx in [-0.3, 0.3] {
        for sy in [-0.3, 0.3] {
            for sz in [-0.45, 0.45] {
                pts.push(Point3::from(
                    t + r * Vector3::new(sx * half.x, sy * half.y, sz * half.z),
                ));
            }
        }
    }
    pts
}

#[test]
fn every_visible_object_appears_in_the_mask() {
    let mut checked = 0;
    for frame in sample_scenes() {
        let scene = &frame.scene;
        let world = World::from_scene(scene);
        let cam = &scene.camera;
        let origin = cam.centre();
        for obj in scene.objects.iter().filter(|o| o.shape != Shape::Heap) {
            // Visible: the ray from the camera through some probe point first meets this object,
            // at a pixel inside the image.
            let visible = probe_points(obj).into_iter().any(|p| {
                let Some((u, v, _)) = cam.world_to_pixel(&p) else {
                    return false;
                };
                if u < 0.0 || v < 0.0 || u > cam.width as f64 - 1.0 || v > cam.height as f64 - 1.0 {
                    return false;
                }
                let ray = Ray {
                    origin,
                    dir: p - origin,
                };
                world.trace(&ray, 1e4, None).is_some_and(|h| h.id == obj.id)
            });
            if visible {
                checked += 1;
                assert!(
                    frame.images.mask.contains(&obj.id),
                    "object {} ({}) is visible but not in the mask",
                    obj.id,
                    obj.class
                );
            }
        }
    }
    assert!(checked > 60, "only {checked} visible objects were checked");
}

/// Random points inside an object (negative signed distance).
fn interior_points(o: &SceneObject, rng: &mut Rng, n: usize) -> Vec<Point3<f64>> {
    let r = o.pose.rotation_matrix();
    let t = o.pose.translation_vector();
    let half = Vector3::from(o.size) * 0.5;
    let mut pts = Vec::new();
    for _ in 0..n * 20 {
        let l = Vector3::new(
            rng.range(-1.0, 1.0) * half.x,
            rng.range(-1.0, 1.0) * half.y,
            rng.range(-1.0, 1.0) * half.z,
        );
        let p = Point3::from(t + r * l);
        if object_sdf(o, &p) < 0.0 {
            pts.push(p);
            if pts.len() == n {
                break;
            }
        }
    }
    pts
}

fn floor_of(scene: &Scene) -> f64 {
    scene
        .structure
        .as_ref()
        .map(|s| s.floor_z)
        .or(scene.table_z)
        .unwrap()
}

#[test]
fn objects_rest_without_interpenetration() {
    let mut rng = Rng::new(3);
    let mut stacked = 0;
    let mut valley_coils = 0;
    for frame in sample_scenes() {
        let scene = &frame.scene;
        let objects: Vec<&SceneObject> = scene
            .objects
            .iter()
            .filter(|o| o.shape != Shape::Heap)
            .collect();
        let floor = floor_of(scene);
        for a in &objects {
            let pts = interior_points(a, &mut rng, 3000);
            assert!(pts.len() > 500, "{} has interior samples", a.class);
            let lowest = pts.iter().map(|p| p.z).fold(f64::MAX, f64::min);
            assert!(
                lowest > floor - 0.01,
                "{} sinks {} m into the floor",
                a.class,
                floor - lowest
            );
            for b in &objects {
                if a.id == b.id {
                    continue;
                }
                let overlap = pts
                    .iter()
                    .filter(|p| object_sdf(a, p) < -0.005 && object_sdf(b, p) < -0.005)
                    .count();
                assert_eq!(
                    overlap, 0,
                    "{} {} and {} {} interpenetrate by more than 1 cm",
                    a.class, a.id, b.class, b.id
                );
            }
            match a.supported_by {
                None => {
                    if a.stack_level == 0 {
                        assert!(
                            lowest < floor + 0.01 + 0.02 * a.size[2],
                            "{} floats {} m above the floor",
                            a.class,
                            lowest - floor
                        );
                    }
                }
                Some(s) => {
                    stacked += 1;
                    for &s in std::iter::once(&s).chain(&a.also_supported_by) {
                        let support = objects
                            .iter()
                            .find(|o| o.id == s)
                            .expect("the support is in the scene");
                        // In contact: lowered by 1 cm, some of the object reaches into its support.
                        let touching = pts.iter().any(|p| {
                            object_sdf(support, &(p - Vector3::new(0.0, 0.0, 0.01))) < 0.0
                        });
                        assert!(
                            touching,
                            "{} {} does not rest on {} {}",
                            a.class, a.id, support.class, support.id
                        );
                        assert!(
                            a.pose.translation[2] > support.pose.translation[2],
                            "{} is above its support",
                            a.class
                        );
                    }
                    if a.class == "steel_coil" && a.variant.as_deref() == Some("lying") {
                        valley_coils += 1;
                        assert_eq!(
                            a.also_supported_by.len(),
                            1,
                            "a stacked lying coil lies in the valley of two"
                        );
                    }
                }
            }
            if a.supported_by.is_none() {
                assert!(
                    a.also_supported_by.is_empty(),
                    "{} {} has a second support but no first",
                    a.class,
                    a.id
                );
            }
        }
    }
    assert!(stacked >= 8, "only {stacked} stacked objects");
    assert!(valley_coils >= 1, "no coil in a valley among the samples");
}

#[test]
fn scene_json_round_trips() {
    for frame in sample_scenes().into_iter().take(12) {
        let dir = tempfile::tempdir().unwrap();
        sim::write_frame(&frame, dir.path()).unwrap();
        let text = std::fs::read_to_string(dir.path().join("scene.json")).unwrap();
        let parsed: Scene = serde_json::from_str(&text).unwrap();
        assert_eq!(parsed, frame.scene);
        assert_eq!(serde_json::to_string_pretty(&parsed).unwrap() + "\n", text);
        // The contract's keys are where outside tools look for them.
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        for key in ["scenario", "seed", "camera", "objects", "gripper"] {
            assert!(v.get(key).is_some(), "{key}");
        }
        assert!(v["camera"]["camera_to_world"]["rotation"].is_array());
        if let Some(o) = v["objects"].get(0) {
            for key in ["id", "class", "shape", "pose", "size", "stack_level"] {
                assert!(o.get(key).is_some(), "objects[].{key}");
            }
        }
    }
}

/// A valley coil writes its second support under its own key, and scene
/// files written before that key existed (or by other tools) still parse,
/// meaning one support at most.
#[test]
fn a_second_support_has_its_own_optional_key_in_scene_json() {
    let spec = SceneSpec {
        class: Some("steel_coil".into()),
        arrangement: Some(Arrangement::Stacked),
        groups: Some(1),
        bulk: Some(false),
        ..Default::default()
    };
    let scene = (0..40)
        .map(|i| sim::generate_scene(Scenario::Hold, 5, i, 160, 120, &spec))
        .find(|s| s.objects.iter().any(|o| !o.also_supported_by.is_empty()))
        .expect("a coil pyramid among 40 stacked coil scenes");
    let mut v = serde_json::to_value(&scene).unwrap();
    let top = v["objects"]
        .as_array()
        .unwrap()
        .iter()
        .position(|o| o.get("also_supported_by").is_some())
        .unwrap();
    let (first, second) = (
        v["objects"][top]["supported_by"].as_u64().unwrap(),
        v["objects"][top]["also_supported_by"][0].as_u64().unwrap(),
    );
    assert_ne!(first, second);
    for o in v["objects"].as_array_mut().unwrap() {
        o.as_object_mut().unwrap().remove("also_supported_by");
    }
    let old: Scene = serde_json::from_value(v).unwrap();
    assert!(old.objects.iter().all(|o| o.also_supported_by.is_empty()));
    assert_eq!(old.objects[top].supported_by, Some(first as u16));
    // The bottom coil the old form leaves out carries a load only in the new form.
    let bottom = scene
        .objects
        .iter()
        .find(|o| o.id == second as u16)
        .unwrap();
    assert!(scene.carries_load(bottom));
    assert!(!old.carries_load(bottom));
}

#[test]
fn scenes_stay_in_the_documented_ranges() {
    let mut classes = std::collections::HashSet::new();
    let mut arrangements = std::collections::HashSet::new();
    for i in 0..300 {
        let s = sim::generate_scene(Scenario::Hold, 11, i, 320, 240, &SceneSpec::default());
        let st = s.structure.as_ref().unwrap();
        let cam = &s.camera;
        let height = cam.camera_to_world.translation[2] - st.floor_z;
        assert!(
            (8.0..=30.0).contains(&height),
            "camera {height} m above the tank top"
        );
        let tilt = (-cam.camera_to_world.rotation[2][2]).acos().to_degrees();
        assert!(tilt <= 25.0 + 1e-9, "tilt {tilt}°");
        assert!(cam.camera_to_world.orthonormality_error() < 1e-9);
        // Unit loads: tongs or a two-jaw grab; bulk: a 5–6 m clamshell grab (CARGO.md).
        let bulk = s.objects.iter().any(|o| o.heap.is_some());
        let opening = if bulk { 5.0..=6.0 } else { 2.0..=3.0 };
        assert!(opening.contains(&s.gripper.max_opening), "{:?}", s.gripper);
        assert_eq!(s.gripper.kind == "clamshell_grab", bulk);
        assert!(st.hatch.min[0] > st.hold.min[0] && st.hatch.max[1] < st.hold.max[1]);
        for o in &s.objects {
            classes.insert(o.class.clone());
            if let Some(h) = &o.heap {
                let deg = h.repose_angle.to_degrees();
                assert!((28.0..=40.0).contains(&deg), "angle of repose {deg}°");
            }
        }
        arrangements.insert(format!("{:?}", s.arrangement));
        let b = sim::generate_scene(Scenario::Bench, 11, i, 320, 240, &SceneSpec::default());
        let h = b.camera.camera_to_world.translation[2] - b.table_z.unwrap();
        assert!(
            (0.5..=1.2).contains(&h),
            "bench camera {h} m above the table"
        );
        assert_eq!(b.gripper.max_opening, 0.085);
        assert_eq!(
            b.objects[0].class,
            quaygrasp::sim::cargo::BENCH_CLASSES[(i % 9) as usize]
        );
    }
    for c in quaygrasp::sim::cargo::HOLD_CLASSES
        .iter()
        .chain(["bulk"].iter())
    {
        assert!(classes.contains(*c), "class {c} never drawn");
    }
    for a in ["Alone", "SideBySide", "Stacked", "Bulk"] {
        assert!(arrangements.contains(a), "arrangement {a} never drawn");
    }
}

#[test]
fn sensor_depth_has_holes_and_range_dependent_noise() {
    for scenario in [Scenario::Hold, Scenario::Bench] {
        let (mut holes, mut valid, mut n) = (0usize, 0usize, 0usize);
        let mut rel_err = Vec::new();
        for i in 0..6 {
            let f = sim::simulate(
                scenario,
                4,
                i,
                160,
                120,
                &SceneSpec {
                    sensor: true,
                    ..Default::default()
                },
            );
            let s = f.images.sensor_depth.as_ref().unwrap();
            let model = f.scene.sensor.as_ref().unwrap();
            for (gt, m) in f.images.depth.iter().zip(s) {
                if *gt <= 0.0 {
                    continue;
                }
                n += 1;
                if *m == 0.0 {
                    holes += 1;
                } else {
                    valid += 1;
                    let sigma = model.sigma0 + model.sigma_quadratic * (*gt as f64).powi(2);
                    rel_err.push(((*m - *gt) as f64 / sigma).abs());
                }
            }
        }
        let hole_share = holes as f64 / n as f64;
        assert!(
            hole_share > 0.005 && hole_share < 0.5,
            "{scenario:?}: {hole_share} holes"
        );
        rel_err.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let median = rel_err[rel_err.len() / 2];
        // |N(0,1)| has median 0.674; flying pixels only push the tail.
        assert!(
            (0.4..1.0).contains(&median),
            "{scenario:?}: median |error|/σ = {median} over {valid} pixels"
        );
    }
}

fn quaygrasp_cmd(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_quaygrasp"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn bad_arguments_get_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let (ok, err) = quaygrasp_cmd(&["sim", "--scenario", "ship", "--count", "1", "--out", out]);
    assert!(!ok && err.contains("ship"), "{err}");
    let (ok, err) = quaygrasp_cmd(&[
        "sim",
        "--scenario",
        "hold",
        "--count",
        "1",
        "--out",
        out,
        "--width",
        "0",
    ]);
    assert!(!ok && err.contains("--width"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    let file = dir.path().join("a-file");
    std::fs::write(&file, b"x").unwrap();
    let (ok, err) = quaygrasp_cmd(&[
        "sim",
        "--scenario",
        "bench",
        "--count",
        "1",
        "--out",
        file.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("output directory"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    let (ok, err) = quaygrasp_cmd(&[
        "sim",
        "--scenario",
        "hold",
        "--count",
        "1",
        "--out",
        out,
        "--class",
        "hex_nut",
    ]);
    assert!(!ok && err.contains("hex_nut"), "{err}");
    let (ok, _) = quaygrasp_cmd(&["sim", "--scenario", "bench", "--count", "2", "--out", out]);
    assert!(ok);
    assert!(dir.path().join("000001/scene.json").exists());
}

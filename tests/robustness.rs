//! Randomised bad input through validation, reconstruction and planning: a
//! seeded stream of valid simulator requests with one to three fields made
//! wild (NaN, infinities, zero, sign flips, absurd scales, mismatched image
//! sizes and strides, corrupted PNG bytes, non-finite raw depth). Whatever
//! arrives, the pipeline answers a plan whose every number is finite or an
//! INVALID_ARGUMENT naming a request field; it never panics. The same for the
//! JSON over HTTP, with leaves removed or retyped and bodies cut short: 200 or
//! 400 naming a field, never a 500 or a hang. Complements the hand-written
//! table in tests/service.rs, which pins each message.

mod common;

use quaygrasp::depth::DepthMap;
use quaygrasp::error::ServiceError;
use quaygrasp::frame::{DecodeLimits, EncodedImage};
use quaygrasp::grasp::{GripperKind, GripperSpec, Workspace};
use quaygrasp::rng::Rng;
use quaygrasp::service::request::validate;
use quaygrasp::service::{reconstruct_and_plan, RawCamera, RawPlanRequest};
use quaygrasp::sim::Scenario;

/// A value an upstream bug or a hostile client might send instead of `v`.
fn wild(r: &mut Rng, v: f64) -> f64 {
    match r.int(0, 10) {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3 => 0.0,
        4 => -v,
        5 => v * 1e6,
        6 => v * 1e-6,
        7 => 1e300,
        8 => v + r.range(-1.0, 1.0),
        9 => v * r.range(0.0, 3.0),
        _ => f64::MIN_POSITIVE,
    }
}

/// Fields a request error may name.
const FIELDS: [&str; 8] = [
    "rgb",
    "depth",
    "camera",
    "gripper",
    "workspace",
    "floor_z",
    "max_grasps",
    "unit_height_m",
];

#[test]
fn wild_requests_get_a_finite_plan_or_an_invalid_argument_and_never_a_panic() {
    let frames: Vec<_> = [
        (Scenario::Hold, 507, 0),
        (Scenario::Hold, 508, 3),
        (Scenario::Bench, 509, 1),
    ]
    .iter()
    .map(|&(s, seed, i)| common::sim_frame(s, seed, i))
    .collect();
    let mut r = Rng::new(20261214);
    let limits = DecodeLimits::default();
    let (mut planned, mut refused) = (0, 0);
    for it in 0..400 {
        let f = &frames[it % frames.len()];
        let (s, im) = (&f.frame.scene, &f.frame.images);
        let mut cam = RawCamera::from(&s.camera);
        let mut grip = GripperSpec::from(&s.gripper);
        let mut ws = s.structure.as_ref().map(Workspace::from);
        let mut floor_z = s.structure.as_ref().map(|st| st.floor_z).or(s.table_z);
        let mut rgb = Some(EncodedImage {
            encoding: "png".into(),
            data: f.png.clone(),
            ..Default::default()
        });
        let mut depth = Some(EncodedImage {
            encoding: "png16_mm".into(),
            data: f.sensor_png.clone(),
            ..Default::default()
        });
        let mut max_grasps = Some(5u32);
        let mut edits = Vec::new();
        for _ in 0..r.int(1, 3) {
            let k = r.int(0, 22);
            edits.push(k);
            match k {
                0 => cam.fx = wild(&mut r, cam.fx),
                1 => cam.fy = wild(&mut r, cam.fy),
                2 => cam.cx = wild(&mut r, cam.cx),
                3 => cam.cy = wild(&mut r, cam.cy),
                4 => {
                    let i = r.int(0, 8) as usize;
                    cam.rotation[i] = wild(&mut r, cam.rotation[i]);
                }
                5 => {
                    let i = r.int(0, 2) as usize;
                    cam.translation[i] = wild(&mut r, cam.translation[i]);
                }
                6 => grip.max_opening = wild(&mut r, grip.max_opening),
                7 => grip.jaw_width = wild(&mut r, grip.jaw_width),
                8 => grip.finger_depth = wild(&mut r, grip.finger_depth),
                9 => grip.jaw_thickness = wild(&mut r, grip.jaw_thickness),
                10 => {
                    grip.kind = [
                        GripperKind::Unspecified,
                        GripperKind::ClamshellGrab,
                        GripperKind::TwoJawGrab,
                        GripperKind::Tongs,
                        GripperKind::ParallelJaw,
                    ][r.int(0, 4) as usize]
                }
                11..=14 => {
                    if let Some(w) = ws.as_mut() {
                        let i = r.int(0, 1) as usize;
                        match k {
                            11 => w.hold_min[i] = wild(&mut r, w.hold_min[i]),
                            12 => w.hold_max[i + 1] = wild(&mut r, w.hold_max[i + 1]),
                            13 => w.hatch_min[i] = wild(&mut r, w.hatch_min[i]),
                            _ => w.hatch_z = wild(&mut r, w.hatch_z),
                        }
                    }
                }
                15 => floor_z = Some(wild(&mut r, floor_z.unwrap_or(0.0))),
                16 => ws = None,
                17 => rgb = None,
                18 => depth = None,
                19 => max_grasps = Some(r.int(0, 200) as u32),
                20 => {
                    // Raw float depth, some of it NaN, infinite, negative or absurd.
                    let mut d = im.sensor_depth.clone().unwrap();
                    for _ in 0..r.int(1, 2000) {
                        let i = r.int(0, d.len() as i64 - 1) as usize;
                        d[i] = wild(&mut r, d[i] as f64) as f32;
                    }
                    depth = Some(EncodedImage {
                        encoding: "f32_m".into(),
                        data: d.iter().flat_map(|v| v.to_le_bytes()).collect(),
                        width: im.width,
                        height: im.height,
                        stride: 0,
                    });
                }
                21 => {
                    // Raw RGB whose stated size or stride may not match its bytes.
                    let (w, h) = (im.width, im.height);
                    let width = [w, w + 1, w - 1, 1, 0][r.int(0, 4) as usize];
                    let height = [h, h + 1, h - 1, 1, 0][r.int(0, 4) as usize];
                    let stride = [0, width * 3, width * 3 + 1, 2, u32::MAX][r.int(0, 4) as usize];
                    rgb = Some(EncodedImage {
                        encoding: "rgb8".into(),
                        data: im.rgb.clone(),
                        width,
                        height,
                        stride,
                    });
                }
                _ => {
                    // Flipped bits in the depth PNG (a damaged transfer).
                    if let Some(d) = depth.as_mut().filter(|d| d.encoding == "png16_mm") {
                        for _ in 0..r.int(1, 10) {
                            let i = r.int(0, d.data.len() as i64 - 1) as usize;
                            d.data[i] ^= 1 << r.int(0, 7);
                        }
                    }
                }
            }
        }
        let raw = RawPlanRequest {
            frame_id: it.to_string(),
            rgb,
            depth,
            camera: Some(cam),
            gripper: Some(grip),
            workspace: ws,
            floor_z,
            max_grasps,
            // The stowage plan's unit height on every third request, wild on some.
            unit_height_m: (it % 3 == 0).then(|| wild(&mut r, 0.2)),
        };
        let case = format!("request {it}, edits {edits:?}: {raw:?}");
        let case = &case[..case.len().min(600)];
        let outcome = std::panic::catch_unwind(move || {
            let decoded = validate(raw, &limits, 5)?;
            // The model's place: a flat prediction at the camera's height.
            let (w, h) = (decoded.camera.width, decoded.camera.height);
            let z = decoded.camera.camera_to_world.translation[2].abs() as f32;
            let predicted = decoded.rgb.as_ref().map(|_| DepthMap {
                width: w,
                height: h,
                data: vec![z; (w * h) as usize],
            });
            reconstruct_and_plan(decoded, predicted)
        });
        match outcome {
            Err(_) => panic!("panicked on {case}"),
            Ok(Ok(plan)) => {
                planned += 1;
                for g in &plan.grasps {
                    let numbers = g.position.iter().chain(&g.closing_axis).chain([&g.width]);
                    assert!(
                        numbers.into_iter().all(|v| v.is_finite())
                            && (0.0..=1.0).contains(&g.confidence),
                        "non-finite grasp {g:?} for {case}"
                    );
                }
            }
            Ok(Err(ServiceError::InvalidArgument { field, message })) => {
                refused += 1;
                let root = field.split('.').next().unwrap_or_default();
                assert!(
                    FIELDS.contains(&root) && !message.is_empty(),
                    "error names `{field}`: {message} for {case}"
                );
            }
            Ok(Err(e)) => panic!("{e:?} is not INVALID_ARGUMENT, for {case}"),
        }
    }
    // Both outcomes are exercised, not just one.
    assert!(
        planned > 50 && refused > 50,
        "{planned} planned, {refused} refused"
    );
}

/// Every path to a value in `v` (objects and arrays included), root first.
fn paths(v: &serde_json::Value, path: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    out.push(path.clone());
    let children: Vec<(String, &serde_json::Value)> = match v {
        serde_json::Value::Object(m) => m.iter().map(|(k, x)| (k.clone(), x)).collect(),
        serde_json::Value::Array(a) => a
            .iter()
            .enumerate()
            .map(|(i, x)| (i.to_string(), x))
            .collect(),
        _ => Vec::new(),
    };
    for (k, x) in children {
        path.push(k);
        paths(x, path, out);
        path.pop();
    }
}

fn at<'a>(v: &'a mut serde_json::Value, path: &[String]) -> &'a mut serde_json::Value {
    path.iter().fold(v, |cur, k| match cur {
        serde_json::Value::Array(a) => &mut a[k.parse::<usize>().unwrap()],
        other => &mut other[k.as_str()],
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn wild_json_over_http_gets_200_or_400_naming_a_field() {
    use std::time::Duration;
    let (server, _) = common::plane_server(common::test_config(), Duration::from_millis(1)).await;
    let frames = [
        common::sim_frame(Scenario::Hold, 507, 0),
        common::sim_frame(Scenario::Bench, 509, 1),
    ];
    let mut r = Rng::new(14122026);
    let (mut planned, mut refused) = (0, 0);
    for it in 0..300 {
        let mut v = common::json_request(&frames[it % 2], "wild", r.chance(0.5));
        let mut edits = Vec::new();
        for _ in 0..r.int(1, 3) {
            let mut all = Vec::new();
            paths(&v, &mut Vec::new(), &mut all);
            let path = all[r.int(1, all.len() as i64 - 1) as usize].clone();
            let kind = r.int(0, 9);
            edits.push(format!("{path:?} <- {kind}"));
            let (parent, key) = path.split_at(path.len() - 1);
            let target = at(&mut v, &path);
            *target = match kind {
                0 => {
                    if let serde_json::Value::Object(m) = at(&mut v, parent) {
                        m.remove(&key[0]);
                    }
                    continue;
                }
                1 => serde_json::Value::Null,
                2 => "x".into(),
                3 => serde_json::json!([]),
                4 => serde_json::json!({}),
                5 => (-1).into(),
                6 => serde_json::json!(1e300),
                7 => serde_json::json!(u64::MAX),
                8 => true.into(),
                _ => serde_json::json!(0.5),
            };
        }
        let mut body = serde_json::to_vec(&v).unwrap();
        if r.chance(0.1) {
            body.truncate(r.int(0, body.len() as i64 - 1) as usize);
            edits.push("cut short".into());
        }
        let reply = tokio::time::timeout(
            Duration::from_secs(30),
            common::post_plan(server.http_addr, &body),
        )
        .await;
        let (status, _, reply) = reply.unwrap_or_else(|_| panic!("no answer to {edits:?}"));
        let text = String::from_utf8_lossy(&reply);
        match status {
            200 => planned += 1,
            400 => {
                refused += 1;
                let e: serde_json::Value = serde_json::from_slice(&reply).unwrap();
                let field = e["error"]["field"].as_str().unwrap_or_default();
                let root = field.split(['.', '[']).next().unwrap_or_default();
                assert!(
                    (FIELDS.contains(&root) || root == "frame_id" || root == "timeout_ms")
                        && e["error"]["message"]
                            .as_str()
                            .is_some_and(|m| m.starts_with(field)),
                    "{edits:?}: {text}"
                );
            }
            _ => panic!("{status} for {edits:?}: {text}"),
        }
    }
    assert!(
        planned > 20 && refused > 100,
        "{planned} planned, {refused} refused"
    );
    assert_eq!(
        common::http(server.http_addr, "GET", "/health/ready", "", b"")
            .await
            .0,
        200
    );
    server.shutdown().await;
}

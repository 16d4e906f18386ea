//! The service end to end on 127.0.0.1:0: gRPC unary and stream, HTTP JSON and
//! multipart, batching, overload, deadlines, cancellation, drain, model reload
//! and bad input.

mod common;

use common::*;
use quaygrasp::api::pb;
use quaygrasp::grasp::Workspace;
use quaygrasp::sim::Scenario;
use std::sync::atomic::Ordering;
use std::time::Duration;
use tonic::Code;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn real_model_over_grpc_and_http() {
    let server = model_server(test_config()).await;
    // Frames whose prediction the sensor confirms (seed 501's first two misfit
    // it by 6.8 and 4.0 %: their fused replies fill nothing and say `sensor`).
    let frames: Vec<SimFrame> = (2..5).map(|i| sim_frame(Scenario::Hold, 501, i)).collect();
    let mut client = grpc_client(server.grpc_addr).await;

    // Unary, RGB + sensor depth: fused.
    let r = client
        .plan(pb_request(&frames[0], "f0", true))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(r.frame_id, "f0");
    assert_eq!(r.depth_source, "fused");
    let a = r
        .alignment
        .as_ref()
        .expect("fused replies report the alignment");
    assert!(a.filled_holes && a.residual < 0.03, "{a:?}");
    assert_eq!(r.frame, "world");
    assert_eq!(r.model.as_ref().unwrap().name, server.engine.model().name);
    let t = r.timings_ms.unwrap();
    assert!(t.infer > 0.0 && t.total >= t.infer);
    for g in &r.grasps {
        assert!((0.0..=1.0).contains(&g.confidence));
        assert_eq!(g.position.len(), 3);
        assert_eq!(g.orientation.len(), 4);
        // A pick names its load's centre; a dig its bite.
        match g.kind.as_str() {
            "pick" => assert_eq!(g.object_centre.len(), 3),
            _ => assert!(g.object_centre.is_empty() && g.bite_volume_m3.is_some()),
        }
    }
    // RGB only: predicted.
    let r = client
        .plan(pb_request(&frames[1], "f1", false))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(r.depth_source, "predicted");

    // Bidirectional stream: one reply per frame, in order.
    let reqs: Vec<pb::PlanRequest> = (0..6)
        .map(|i| pb_request(&frames[i % 3], &format!("s{i}"), i % 2 == 0))
        .collect();
    let mut stream = client
        .plan_stream(tokio_stream::iter(reqs))
        .await
        .unwrap()
        .into_inner();
    let mut ids = Vec::new();
    while let Some(r) = stream.message().await.unwrap() {
        ids.push(r.frame_id);
    }
    assert_eq!(ids, (0..6).map(|i| format!("s{i}")).collect::<Vec<_>>());

    // The stowage plan's unit height is taken on both protocols.
    let mut req = pb_request(&frames[0], "u0", true);
    req.unit_height_m = Some(0.5);
    let r = client.plan(req).await.unwrap().into_inner();
    assert_eq!(r.frame_id, "u0");
    let mut json = json_request(&frames[0], "u1", true);
    json["unit_height_m"] = 0.5.into();
    let (status, _, body) = post_plan(server.http_addr, &serde_json::to_vec(&json).unwrap()).await;
    assert_eq!(status, 200, "{}", String::from_utf8_lossy(&body));

    // HTTP JSON with base64.
    let body = serde_json::to_vec(&json_request(&frames[2], "h0", true)).unwrap();
    let (status, _, body) = post_plan(server.http_addr, &body).await;
    assert_eq!(status, 200, "{}", String::from_utf8_lossy(&body));
    let plan: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(plan["frame_id"], "h0");
    assert_eq!(plan["depth_source"], "fused");
    let picks: Vec<_> = plan["grasps"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|g| g["kind"] == "pick")
        .collect();
    assert!(!picks.is_empty(), "{plan}");
    for g in picks {
        assert_eq!(g["object_centre"].as_array().map(Vec::len), Some(3), "{g}");
    }
    for key in ["decode", "queue", "infer", "reconstruct", "plan", "total"] {
        assert!(plan["timings_ms"][key].is_number(), "timings_ms.{key}");
    }

    // HTTP multipart with image files.
    let mut req = json_request(&frames[0], "m0", false);
    req["rgb"]["data"] = serde_json::Value::Null;
    // With its hold, the network gets the hold's structure as its prior: with
    // the plane alone it misfits this frame's sensor by 8.9 % and fills nothing.
    let hold = frames[0].frame.scene.structure.as_ref().unwrap();
    req["workspace"] = serde_json::to_value(Workspace::from(hold)).unwrap();
    let boundary = "qgboundary";
    let mut mp = Vec::new();
    let part = |mp: &mut Vec<u8>, name: &str, ctype: &str, data: &[u8]| {
        mp.extend_from_slice(format!("--{boundary}\r\nContent-Disposition: form-data; name=\"{name}\"; filename=\"{name}\"\r\nContent-Type: {ctype}\r\n\r\n").as_bytes());
        mp.extend_from_slice(data);
        mp.extend_from_slice(b"\r\n");
    };
    part(
        &mut mp,
        "request",
        "application/json",
        &serde_json::to_vec(&req).unwrap(),
    );
    part(&mut mp, "rgb", "image/jpeg", &frames[0].jpeg);
    part(&mut mp, "depth", "image/png", &frames[0].sensor_png);
    mp.extend_from_slice(format!("--{boundary}--\r\n").as_bytes());
    let (status, _, body) = http(
        server.http_addr,
        "POST",
        "/v1/plan",
        &format!("multipart/form-data; boundary={boundary}"),
        &mp,
    )
    .await;
    assert_eq!(status, 200, "{}", String::from_utf8_lossy(&body));
    let plan: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(plan["frame_id"], "m0");
    assert_eq!(plan["depth_source"], "fused");

    // Depth only.
    let mut req = json_request(&frames[1], "d0", true);
    req.as_object_mut().unwrap().remove("rgb");
    let (status, _, body) = http(
        server.http_addr,
        "POST",
        "/v1/plan",
        "application/json",
        &serde_json::to_vec(&req).unwrap(),
    )
    .await;
    assert_eq!(status, 200, "{}", String::from_utf8_lossy(&body));
    assert_eq!(
        serde_json::from_slice::<serde_json::Value>(&body).unwrap()["depth_source"],
        "sensor"
    );

    // Model, metrics, OpenAPI.
    let (status, _, body) = http(server.http_addr, "GET", "/v1/model", "", b"").await;
    assert_eq!(status, 200);
    assert!(String::from_utf8_lossy(&body).contains("execution_provider"));
    let (_, _, body) = http(server.http_addr, "GET", "/metrics", "", b"").await;
    let text = String::from_utf8_lossy(&body);
    for name in [
        "quaygrasp_requests_total",
        "quaygrasp_batch_size_bucket",
        "quaygrasp_model_executions_total",
        "quaygrasp_model_inferences_total",
        "quaygrasp_stage_duration_seconds_bucket",
        "quaygrasp_queue_depth",
        "quaygrasp_fusions_total",
        "quaygrasp_plans_total{outcome=",
    ] {
        assert!(text.contains(name), "metrics lack {name}");
    }
    assert!(text.contains("protocol=\"grpc\"") && text.contains("protocol=\"http\""));
    let (_, _, body) = http(server.http_addr, "GET", "/openapi.json", "", b"").await;
    let doc: serde_json::Value = serde_json::from_slice(&body).unwrap();
    for path in [
        "/v1/plan",
        "/v1/model",
        "/health/live",
        "/health/ready",
        "/metrics",
        "/openapi.json",
    ] {
        assert!(doc["paths"][path].is_object(), "openapi lacks {path}");
    }
    // Every field of a request and of a served plan and grasp is documented.
    let documented = &doc["components"]["schemas"]["PlanRequest"]["properties"];
    let mut request = json_request(&frames[0], "doc", true);
    request["unit_height_m"] = 0.5.into();
    request["timeout_ms"] = 1000.into();
    for key in request.as_object().unwrap().keys() {
        assert!(
            documented[key].is_object(),
            "openapi's PlanRequest lacks {key}"
        );
    }
    let documented = &doc["components"]["schemas"]["Plan"]["properties"];
    for key in plan.as_object().unwrap().keys() {
        assert!(documented[key].is_object(), "openapi's Plan lacks {key}");
    }
    let documented = &doc["components"]["schemas"]["Grasp"]["properties"];
    for g in plan["grasps"].as_array().unwrap() {
        for key in g.as_object().unwrap().keys() {
            assert!(documented[key].is_object(), "openapi's Grasp lacks {key}");
        }
    }
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sixteen_concurrent_requests_batch_into_five_executions_or_fewer() {
    let config = quaygrasp::config::ServeConfig {
        max_batch_size: 4,
        max_queue_delay_ms: 30,
        ..test_config()
    };
    let (server, executions) = plane_server(config, Duration::from_millis(40)).await;
    let frame = sim_frame(Scenario::Hold, 502, 0);
    let before = executions.load(Ordering::SeqCst);
    let (e0, i0) = server.engine.batcher().counts();
    let tasks: Vec<_> = (0..16)
        .map(|i| {
            let req = pb_request(&frame, &format!("b{i}"), false);
            let addr = server.grpc_addr;
            tokio::spawn(async move { grpc_client(addr).await.plan(req).await })
        })
        .collect();
    for t in tasks {
        t.await.unwrap().unwrap();
    }
    let runs = executions.load(Ordering::SeqCst) - before;
    let (e1, i1) = server.engine.batcher().counts();
    assert!(runs <= 5, "{runs} model executions for 16 requests");
    assert_eq!(
        (e1 - e0, i1 - i0),
        (runs, 16),
        "executions vs requests inferred"
    );
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn overload_refuses_some_answers_all_and_stays_ready() {
    let config = quaygrasp::config::ServeConfig {
        max_batch_size: 2,
        max_queue_delay_ms: 2,
        max_queue_size: 4,
        ..test_config()
    };
    let (server, _) = plane_server(config, Duration::from_millis(40)).await;
    let frame = sim_frame(Scenario::Hold, 503, 0);
    let client = grpc_client(server.grpc_addr).await;
    let tasks: Vec<_> = (0..40)
        .map(|i| {
            let mut c = client.clone();
            let req = pb_request(&frame, &format!("o{i}"), false);
            tokio::spawn(async move { c.plan(req).await })
        })
        .collect();
    let (mut ok, mut exhausted) = (0, 0);
    for t in tasks {
        match t.await.unwrap() {
            Ok(_) => ok += 1,
            Err(s) if s.code() == Code::ResourceExhausted => exhausted += 1,
            Err(s) => panic!("unexpected status {s:?}"),
        }
    }
    assert_eq!(ok + exhausted, 40);
    assert!(exhausted > 0, "no request was refused");
    assert!(ok >= 4, "only {ok} plans");
    // HTTP sees 429 with Retry-After under the same load.
    let body = serde_json::to_vec(&json_request(&frame, "x", false)).unwrap();
    let tasks: Vec<_> = (0..20)
        .map(|_| {
            let (addr, body) = (server.http_addr, body.clone());
            tokio::spawn(async move { post_plan(addr, &body).await })
        })
        .collect();
    let mut saw_429 = false;
    for t in tasks {
        let (status, head, _) = t.await.unwrap();
        assert!(status == 200 || status == 429, "{status}");
        if status == 429 {
            saw_429 = true;
            assert!(head.to_ascii_lowercase().contains("retry-after"), "{head}");
        }
    }
    assert!(saw_429);
    assert_eq!(
        http(server.http_addr, "GET", "/health/ready", "", b"")
            .await
            .0,
        200
    );
    server.shutdown().await;
}

/// One request at a time through the model, so a slow model keeps later ones waiting.
fn serial_config() -> quaygrasp::config::ServeConfig {
    quaygrasp::config::ServeConfig {
        max_batch_size: 1,
        max_queue_delay_ms: 1,
        ..test_config()
    }
}

/// Starts a plan in the background, e.g. to keep the model busy.
fn spawn_plan(
    client: &pb::grasp_planner_client::GraspPlannerClient<tonic::transport::Channel>,
    req: pb::PlanRequest,
) -> tokio::task::JoinHandle<Result<tonic::Response<pb::PlanResponse>, tonic::Status>> {
    let mut c = client.clone();
    tokio::spawn(async move { c.plan(req).await })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn deadlines_are_enforced_and_expired_requests_never_run() {
    let config = serial_config();
    let (server, executions) = plane_server(config, Duration::from_millis(300)).await;
    let frame = sim_frame(Scenario::Hold, 504, 0);
    let mut client = grpc_client(server.grpc_addr).await;
    // Keep the model busy, then send a request whose deadline ends while it waits.
    let busy = spawn_plan(&client, pb_request(&frame, "busy", false));
    tokio::time::sleep(Duration::from_millis(50)).await;
    let before = executions.load(Ordering::SeqCst);
    let mut req = tonic::Request::new(pb_request(&frame, "late", false));
    req.set_timeout(Duration::from_millis(100));
    let status = client.plan(req).await.unwrap_err();
    assert_eq!(status.code(), Code::DeadlineExceeded, "{status:?}");
    // timeout_ms in the message works the same over HTTP: 504.
    let mut j = json_request(&frame, "late-http", false);
    j["timeout_ms"] = 100.into();
    let (status, _, body) = http(
        server.http_addr,
        "POST",
        "/v1/plan",
        "application/json",
        &serde_json::to_vec(&j).unwrap(),
    )
    .await;
    assert_eq!(status, 504, "{}", String::from_utf8_lossy(&body));
    busy.await.unwrap().unwrap();
    tokio::time::sleep(Duration::from_millis(400)).await;
    assert_eq!(
        executions.load(Ordering::SeqCst),
        before,
        "expired requests must not reach the model"
    );
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancelled_requests_are_dropped_before_inference() {
    let config = serial_config();
    let (server, executions) = plane_server(config, Duration::from_millis(300)).await;
    let frame = sim_frame(Scenario::Hold, 505, 0);
    let client = grpc_client(server.grpc_addr).await;
    let busy = spawn_plan(&client, pb_request(&frame, "busy", false));
    tokio::time::sleep(Duration::from_millis(50)).await;
    let before = executions.load(Ordering::SeqCst);
    // The client gives up (drops the call) while the request waits behind "busy".
    let mut c = client.clone();
    let gave_up = tokio::time::timeout(
        Duration::from_millis(80),
        c.plan(pb_request(&frame, "gone", false)),
    )
    .await;
    assert!(gave_up.is_err());
    busy.await.unwrap().unwrap();
    tokio::time::sleep(Duration::from_millis(400)).await;
    assert_eq!(
        executions.load(Ordering::SeqCst),
        before,
        "a cancelled request reached the model"
    );
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn drain_finishes_in_flight_work_and_refuses_new() {
    let config = quaygrasp::config::ServeConfig {
        max_batch_size: 1,
        max_queue_delay_ms: 1,
        drain_timeout_s: 5,
        ..test_config()
    };
    let (server, _) = plane_server(config, Duration::from_millis(400)).await;
    let frame = sim_frame(Scenario::Hold, 506, 0);
    let http_addr = server.http_addr;
    let mut client = grpc_client(server.grpc_addr).await;
    let in_flight = spawn_plan(&client, pb_request(&frame, "in-flight", false));
    tokio::time::sleep(Duration::from_millis(100)).await;
    let engine = std::sync::Arc::clone(&server.engine);
    let started = std::time::Instant::now();
    let drain = tokio::spawn(server.shutdown());
    tokio::time::sleep(Duration::from_millis(50)).await;
    assert!(!engine.ready(), "readiness flips at once");
    assert_eq!(
        http(http_addr, "GET", "/health/ready", "", b"").await.0,
        503
    );
    let refused = client
        .plan(pb_request(&frame, "new", false))
        .await
        .unwrap_err();
    assert!(matches!(refused.code(), Code::Unavailable), "{refused:?}");
    let done = in_flight
        .await
        .unwrap()
        .expect("the in-flight request finishes");
    assert_eq!(done.into_inner().frame_id, "in-flight");
    drain.await.unwrap();
    assert!(
        started.elapsed() < Duration::from_secs(5),
        "the drain is bounded"
    );
}

/// A good JSON request, then variants that each break one field.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_inputs_get_invalid_argument_naming_the_field() {
    use base64::Engine as _;
    let (server, _) = plane_server(test_config(), Duration::from_millis(1)).await;
    let frame = sim_frame(Scenario::Hold, 507, 0);
    let good = json_request(&frame, "good", true);
    let b64 =
        |b: &[u8]| serde_json::Value::String(base64::engine::general_purpose::STANDARD.encode(b));
    let mut truncated = frame.jpeg.clone();
    truncated.truncate(frame.jpeg.len() / 3);
    let small_png = {
        let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(10, 10);
        let mut b = Vec::new();
        img.write_to(&mut std::io::Cursor::new(&mut b), image::ImageFormat::Png)
            .unwrap();
        b
    };
    type Edit = Box<dyn Fn(&mut serde_json::Value)>;
    let cases: Vec<(&str, Edit)> = vec![
        (
            "rgb",
            Box::new(|v| {
                v.as_object_mut().unwrap().remove("rgb");
                v.as_object_mut().unwrap().remove("depth");
            }),
        ),
        (
            "rgb.data",
            Box::new(move |v| v["rgb"]["data"] = b64(b"definitely not a jpeg")),
        ),
        (
            "rgb.data",
            Box::new(move |v| v["rgb"]["data"] = b64(&truncated)),
        ),
        (
            "rgb.data",
            Box::new(|v| v["rgb"]["data"] = "%%%not-base64%%%".into()),
        ),
        (
            "rgb.encoding",
            Box::new(|v| v["rgb"]["encoding"] = "bmp".into()),
        ),
        (
            "rgb.data",
            Box::new(|v| {
                v["rgb"] = serde_json::json!({"encoding": "rgb8", "width": 320, "height": 240, "data": ""});
            }),
        ),
        (
            "rgb.stride",
            Box::new(move |v| {
                v["rgb"] = serde_json::json!({"encoding": "rgb8", "width": 4, "height": 2, "stride": 5, "data": b64(&[0u8; 24])});
            }),
        ),
        (
            "rgb.width",
            Box::new(|v| {
                v["rgb"]["width"] = 640.into();
            }),
        ),
        (
            "camera",
            Box::new(|v| {
                v.as_object_mut().unwrap().remove("camera");
            }),
        ),
        ("camera.fx", Box::new(|v| v["camera"]["fx"] = 0.0.into())),
        ("camera.fy", Box::new(|v| v["camera"]["fy"] = (-3.0).into())),
        ("camera.cx", Box::new(|v| v["camera"]["cx"] = 5000.0.into())),
        (
            "camera.cy",
            Box::new(|v| v["camera"]["cy"] = (-900.0).into()),
        ),
        ("camera.fx", Box::new(|v| v["camera"]["fx"] = "fast".into())),
        (
            "camera.camera_to_world.rotation",
            Box::new(|v| {
                v["camera"]["camera_to_world"]["rotation"] =
                    serde_json::json!([[1, 0, 0], [0, 1, 0], [0, 0, 2]])
            }),
        ),
        (
            "camera.camera_to_world.rotation",
            Box::new(|v| {
                v["camera"]["camera_to_world"]["rotation"] =
                    serde_json::json!([[1, 0, 0], [0, 1, 0]])
            }),
        ),
        (
            "camera.camera_to_world.translation",
            Box::new(|v| v["camera"]["camera_to_world"]["translation"] = serde_json::json!([0, 0])),
        ),
        (
            "camera.camera_to_world.translation",
            Box::new(|v| {
                v["camera"]["camera_to_world"]["translation"] = serde_json::json!([0, 0, -5])
            }),
        ),
        (
            "depth.width",
            Box::new(move |v| v["depth"]["data"] = b64(&small_png)),
        ),
        (
            "depth.encoding",
            Box::new(|v| v["depth"]["encoding"] = "u8".into()),
        ),
        (
            "depth.data",
            Box::new(|v| {
                v["depth"] = serde_json::json!({"encoding": "f32_m", "width": 320, "height": 240, "data": "AAAA"});
            }),
        ),
        (
            "gripper",
            Box::new(|v| {
                v.as_object_mut().unwrap().remove("gripper");
            }),
        ),
        (
            "gripper.max_opening",
            Box::new(|v| v["gripper"]["max_opening"] = 0.0.into()),
        ),
        (
            "gripper.kind",
            Box::new(|v| v["gripper"]["kind"] = "forklift".into()),
        ),
        (
            "gripper.capacity_m3",
            Box::new(|v| v["gripper"]["capacity_m3"] = (-2.0).into()),
        ),
        (
            "workspace",
            Box::new(|v| {
                v["gripper"]["kind"] = "clamshell_grab".into();
                v.as_object_mut().unwrap().remove("workspace");
            }),
        ),
        ("max_grasps", Box::new(|v| v["max_grasps"] = 1000.into())),
        (
            "unit_height_m",
            Box::new(|v| v["unit_height_m"] = (-0.2).into()),
        ),
        (
            "unit_height_m",
            Box::new(|v| v["unit_height_m"] = 40.0.into()),
        ),
        (
            "workspace.hold_min",
            Box::new(
                |v| v["workspace"] = serde_json::json!({"hold_min": [5, 0, 0], "hold_max": [1, 1, 1], "hatch_min": [0, 0], "hatch_max": [1, 1], "hatch_z": 1}),
            ),
        ),
    ];
    assert!(cases.len() >= 20);
    let mut client = grpc_client(server.grpc_addr).await;
    for (field, edit) in &cases {
        let mut v = good.clone();
        edit(&mut v);
        let (status, _, body) = http(
            server.http_addr,
            "POST",
            "/v1/plan",
            "application/json",
            &serde_json::to_vec(&v).unwrap(),
        )
        .await;
        let e: serde_json::Value = serde_json::from_slice(&body).unwrap_or_default();
        assert_eq!(status, 400, "{field}: {}", String::from_utf8_lossy(&body));
        assert_eq!(
            e["error"]["field"],
            *field,
            "{}",
            String::from_utf8_lossy(&body)
        );
        assert!(e["error"]["message"].as_str().unwrap().contains(field));
    }
    // Not JSON at all, and an empty body.
    let (status, _, body) = post_plan(server.http_addr, b"{\"frame_id\": ").await;
    assert_eq!(status, 400, "{}", String::from_utf8_lossy(&body));
    assert_eq!(post_plan(server.http_addr, b"").await.0, 400);
    // gRPC: the same checks, INVALID_ARGUMENT naming the field.
    type GrpcEdit = Box<dyn Fn(&mut pb::PlanRequest)>;
    let grpc_cases: Vec<(&str, GrpcEdit)> = vec![
        (
            "rgb",
            Box::new(|r| {
                r.rgb = None;
                r.depth = None;
            }),
        ),
        (
            "rgb.data",
            Box::new(|r| r.rgb.as_mut().unwrap().data = vec![1, 2, 3].into()),
        ),
        (
            "rgb.encoding",
            Box::new(|r| r.rgb.as_mut().unwrap().encoding = "webp".into()),
        ),
        (
            "rgb.data",
            Box::new(|r| {
                *r.rgb.as_mut().unwrap() = pb::Image {
                    encoding: "rgb8".into(),
                    data: vec![0; 100].into(),
                    width: 320,
                    height: 240,
                    stride: 0,
                }
            }),
        ),
        ("camera", Box::new(|r| r.camera = None)),
        (
            "camera.fx",
            Box::new(|r| r.camera.as_mut().unwrap().fx = f64::NAN),
        ),
        (
            "camera.camera_to_world.rotation",
            Box::new(|r| {
                r.camera
                    .as_mut()
                    .unwrap()
                    .camera_to_world
                    .as_mut()
                    .unwrap()
                    .rotation[0] = 3.0
            }),
        ),
        (
            "depth.width",
            Box::new(|r| {
                r.depth = Some(pb::Image {
                    encoding: "f32_m".into(),
                    data: vec![0; 16].into(),
                    width: 2,
                    height: 2,
                    stride: 0,
                })
            }),
        ),
        (
            "gripper.kind",
            Box::new(|r| r.gripper.as_mut().unwrap().kind = "forklift".into()),
        ),
        (
            "gripper.capacity_m3",
            Box::new(|r| r.gripper.as_mut().unwrap().capacity_m3 = Some(0.0)),
        ),
        (
            "workspace",
            Box::new(|r| {
                r.gripper.as_mut().unwrap().kind = "clamshell_grab".into();
                r.workspace = None;
            }),
        ),
        (
            "unit_height_m",
            Box::new(|r| r.unit_height_m = Some(f64::NAN)),
        ),
        ("unit_height_m", Box::new(|r| r.unit_height_m = Some(0.0))),
        (
            "workspace.hold_min",
            Box::new(|r| {
                r.workspace = Some(pb::Workspace {
                    hold_min: vec![0.0, 0.0],
                    ..Default::default()
                })
            }),
        ),
    ];
    for (field, edit) in &grpc_cases {
        let mut r = pb_request(&frame, "bad", true);
        edit(&mut r);
        let s = client.plan(r).await.unwrap_err();
        assert_eq!(s.code(), Code::InvalidArgument, "{field}: {s:?}");
        assert!(s.message().starts_with(field), "{field}: {}", s.message());
    }
    // Still up and ready.
    assert_eq!(
        http(server.http_addr, "GET", "/health/ready", "", b"")
            .await
            .0,
        200
    );
    assert!(client.plan(pb_request(&frame, "ok", true)).await.is_ok());
    server.shutdown().await;
}

/// The stand-in plane backend under another name and input size.
fn renamed_plane_backend(
    version: &str,
    input_size: (u32, u32),
) -> Box<dyn quaygrasp::depth::DepthBackend> {
    let mut info = plane_info();
    info.version = version.into();
    info.input_size = input_size;
    Box::new(PlaneBackend {
        info,
        work: Duration::from_millis(20),
        executions: Default::default(),
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reload_swaps_the_model_under_load_and_a_failed_one_keeps_the_running_model() {
    let (server, _) = plane_server(test_config(), Duration::from_millis(20)).await;
    let frame = sim_frame(Scenario::Hold, 510, 0);
    // RGB only, so every plan runs the model and names it.
    let body = serde_json::to_vec(&json_request(&frame, "reload", false)).unwrap();
    let plan = |addr| {
        let body = body.clone();
        tokio::spawn(async move {
            let (status, _, reply) = post_plan(addr, &body).await;
            assert_eq!(status, 200, "{}", String::from_utf8_lossy(&reply));
            let v: serde_json::Value = serde_json::from_slice(&reply).unwrap();
            v["model"]["version"].as_str().unwrap().to_string()
        })
    };
    // Requests in flight while the new model is loaded and swapped in.
    let during: Vec<_> = (0..8).map(|_| plan(server.http_addr)).collect();
    let swapped = server
        .reload_with(|| Ok(vec![renamed_plane_backend("reloaded", (320, 240))]))
        .await
        .unwrap();
    assert_eq!(swapped.version, "reloaded");
    let after: Vec<_> = (0..8).map(|_| plan(server.http_addr)).collect();
    for t in during {
        let v = t.await.unwrap();
        assert!(v == "test" || v == "reloaded", "{v}");
    }
    for t in after {
        assert_eq!(t.await.unwrap(), "reloaded");
    }
    assert_eq!(model_version(server.http_addr).await, "reloaded");

    // Failed reloads: the running model stays in force and the service ready.
    let missing = server
        .reload_with(|| anyhow::bail!("cannot load the model /models/next.onnx"))
        .await
        .unwrap_err();
    assert!(format!("{missing:#}").contains("next.onnx"), "{missing:#}");
    let resized = server
        .reload_with(|| Ok(vec![renamed_plane_backend("vga", (640, 480))]))
        .await
        .unwrap_err();
    assert!(resized.to_string().contains("640x480"), "{resized}");
    let too_many = server
        .reload_with(|| {
            Ok(vec![
                renamed_plane_backend("two", (320, 240)),
                renamed_plane_backend("two", (320, 240)),
            ])
        })
        .await
        .unwrap_err();
    assert!(
        too_many
            .to_string()
            .contains("2 backends for 1 model threads"),
        "{too_many}"
    );
    assert_eq!(model_version(server.http_addr).await, "reloaded");
    assert_eq!(plan(server.http_addr).await.unwrap(), "reloaded");
    assert_eq!(
        http(server.http_addr, "GET", "/health/ready", "", b"")
            .await
            .0,
        200
    );

    let (_, _, metrics) = http(server.http_addr, "GET", "/metrics", "", b"").await;
    let metrics = String::from_utf8(metrics).unwrap();
    for result in ["ok", "error"] {
        assert!(
            metrics.lines().any(|l| l.starts_with(&format!(
                "quaygrasp_model_reloads_total{{result=\"{result}\"}}"
            ))),
            "no reload counter for {result}"
        );
    }
    server.shutdown().await;
}

//! The load generator against a real server (the committed ONNX model through ONNX
//! Runtime, on loopback): every issued request is answered and counted, in each mode.
//! Runs are bounded by request count, so nothing here depends on timing.

use loadtest::cli::{Encoding, Load};
use loadtest::drive::{self, Bounds, Client};
use loadtest::workload;
use quaygrasp::config::ServeConfig;
use std::time::Duration;

fn bounds(requests: u64) -> Bounds {
    Bounds {
        warmup_s: 0.0,
        duration_s: 300.0,
        window_s: 300.0,
        requests,
        full: true,
        timeout: Duration::from_secs(30),
        max_outstanding: 64,
        pid: Some(std::process::id()),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_mode_counts_every_request() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let config = ServeConfig {
        http_addr: "127.0.0.1:0".parse().unwrap(),
        grpc_addr: "127.0.0.1:0".parse().unwrap(),
        model: root.join("model/quaydepth.onnx"),
        intra_op_threads: 1,
        max_batch_size: 2,
        drain_timeout_s: 5,
        ..Default::default()
    };
    let backends = quaygrasp::cli::serve::load_backends(&config)
        .expect("ONNX Runtime and model/quaydepth.onnx (run scripts/fetch-onnxruntime.sh)");
    let info = backends[0].info().clone();
    let server = quaygrasp::server::start(&config, backends, info)
        .await
        .unwrap();
    for _ in 0..1200 {
        if server.engine.ready() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(server.engine.ready(), "the server warmed up");

    let frames = workload::frames(2, (320, 240), 5, Encoding::Jpeg).unwrap();
    let reqs: Vec<_> = frames
        .iter()
        .map(|f| workload::pb_request(f, false, 20_000))
        .collect();
    for stream in [false, true] {
        let client = Client::grpc(server.grpc_addr, 2, reqs.clone(), stream)
            .await
            .unwrap();
        let info = client.server_info().await.expect("ModelInfo answers");
        assert_eq!(info["max_batch_size"], 2);
        let m = drive::run_service(&client, Load::Closed(3), bounds(9), 1).await;
        assert_eq!(
            (m.completed, m.summary.ok),
            (9, 9),
            "stream {stream}: {:?}",
            m.summary.errors
        );
        let server_ms = m.summary.server_ms.expect("replies carry timings_ms");
        assert!(server_ms["infer"] > 0.0 && server_ms["total"] >= server_ms["infer"]);
        assert!(m.summary.latency.p50 > 0.0 && m.summary.latency.p999 >= m.summary.latency.p50);
        assert!(m.summary.throughput > 0.0);
    }

    // Open loop, unary gRPC: a modest rate, every arrival answered.
    let client = Client::grpc(server.grpc_addr, 1, reqs, false)
        .await
        .unwrap();
    let m = drive::run_service(&client, Load::Open(20.0), bounds(8), 2).await;
    assert_eq!(
        (m.completed, m.summary.ok),
        (8, 8),
        "{:?}",
        m.summary.errors
    );

    // HTTP with raw RGB8 frames and sensor depth (the fused path).
    let frames = workload::frames(2, (320, 240), 5, Encoding::Rgb8).unwrap();
    let bodies = frames
        .iter()
        .map(|f| workload::json_request(f, true, 20_000))
        .collect();
    let client = Client::http(server.http_addr, bodies).unwrap();
    let info = client.server_info().await.expect("GET /v1/model answers");
    assert!(info.is_object());
    let m = drive::run_service(&client, Load::Closed(2), bounds(6), 3).await;
    assert_eq!(
        (m.completed, m.summary.ok),
        (6, 6),
        "{:?}",
        m.summary.errors
    );
    assert!(m.rss_hwm_mb.unwrap() > 0.0);

    // A request that cannot be planned is counted under its code, not lost.
    let mut bad = workload::pb_request(
        &workload::frames(1, (64, 48), 5, Encoding::Jpeg).unwrap()[0],
        false,
        0,
    );
    bad.camera.as_mut().unwrap().fx = 0.0;
    let client = Client::grpc(server.grpc_addr, 1, vec![bad], false)
        .await
        .unwrap();
    let m = drive::run_service(&client, Load::Closed(1), bounds(3), 4).await;
    assert_eq!(m.summary.ok, 0);
    assert_eq!(
        m.summary.errors.get("INVALID_ARGUMENT"),
        Some(&3),
        "{:?}",
        m.summary.errors
    );
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn raw_mode_runs_the_model_in_batches() {
    use quaygrasp::depth::{self, DepthBackend, OrtBackend, OrtConfig};
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut config = OrtConfig::new(root.join("model/quaydepth.onnx"));
    config.intra_threads = Some(1);
    let backend: Box<dyn DepthBackend> =
        Box::new(OrtBackend::new(&config).expect("ONNX Runtime and the model"));
    let frames = workload::frames(2, (320, 240), 5, Encoding::Rgb8).unwrap();
    let rgbs: Vec<image::RgbImage> = frames
        .iter()
        .map(|f| image::RgbImage::from_raw(320, 240, f.frame.images.rgb.clone()).unwrap())
        .collect();
    let inputs: Vec<depth::Frame<'_>> = frames
        .iter()
        .zip(&rgbs)
        .map(|(f, rgb)| {
            depth::Frame::new(
                rgb,
                &f.frame.scene.camera,
                f.frame.scene.structure.as_ref().unwrap().floor_z,
            )
            .unwrap()
        })
        .collect();
    let batch = std::sync::Arc::new(depth::preprocess(&inputs, (320, 240)).unwrap());
    let (backends, m) = drive::run_raw(vec![backend], batch.clone(), bounds(5)).await;
    assert_eq!(m.completed, 5, "five executions");
    assert_eq!(m.summary.ok, 5);
    // Throughput counts frames: two per execution.
    let per_exec = m.summary.throughput * m.seconds / 5.0;
    assert!((per_exec - 2.0).abs() < 1e-9, "{per_exec}");
    // Two sessions side by side share one request budget: still five executions in all.
    let another: Box<dyn DepthBackend> =
        Box::new(OrtBackend::new(&config).expect("ONNX Runtime and the model"));
    let second = backends.into_iter().chain([another]).collect();
    let (_, m) = drive::run_raw(second, batch, bounds(5)).await;
    assert_eq!(m.completed, 5, "five executions over two sessions");
    assert_eq!(m.summary.ok, 5);
}

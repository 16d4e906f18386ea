//! The `quaygrasp serve` binary under its signals: SIGHUP reloads the model
//! from its path (a broken file keeps the running model), SIGTERM drains and
//! exits cleanly. Unix only; uses the committed model through ONNX Runtime.
#![cfg(unix)]

mod common;

use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

fn signal(child: &Child, name: &str) {
    // The shell's builtin `kill`: no procps needed.
    let status = Command::new("sh")
        .arg("-c")
        .arg(format!("kill -{name} {}", child.id()))
        .status()
        .unwrap();
    assert!(status.success(), "kill -{name}");
}

async fn metrics(addr: SocketAddr) -> String {
    String::from_utf8(common::http(addr, "GET", "/metrics", "", b"").await.2).unwrap()
}

/// Waits until the reload counter for `result` reaches `n`.
async fn reloads(addr: SocketAddr, result: &str, n: u64) {
    let key = format!("quaygrasp_model_reloads_total{{result=\"{result}\"}} ");
    for _ in 0..600 {
        let count = metrics(addr).await.lines().find_map(|l| {
            l.strip_prefix(&key)
                .and_then(|v| v.trim().parse::<f64>().ok())
        });
        if count.is_some_and(|c| c as u64 >= n) {
            return;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    panic!("no {n} reload(s) with result {result}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sighup_reloads_the_model_a_broken_file_keeps_it_and_sigterm_drains() {
    let committed = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("model/quaydepth.onnx");
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("quaydepth.onnx");
    std::fs::copy(&committed, &model).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_quaygrasp"))
        .args([
            "serve",
            "--http-addr",
            "127.0.0.1:0",
            "--grpc-addr",
            "127.0.0.1:0",
        ])
        .args(["--intra-op-threads", "1", "--max-batch-size", "2"])
        .arg("--model")
        .arg(&model)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = BufReader::new(child.stdout.take().unwrap());
    let addr: SocketAddr = tokio::task::spawn_blocking(move || {
        stdout
            .lines()
            .map_while(Result::ok)
            .find_map(|l| {
                l.strip_prefix("http listening on ")
                    .map(|a| a.parse().unwrap())
            })
            .expect("the server prints its HTTP address")
    })
    .await
    .unwrap();
    common::wait_ready(addr).await;
    let version = common::model_version(addr).await;

    // A truncated file: the reload fails, the running model keeps serving.
    std::fs::write(&model, b"not an onnx model").unwrap();
    signal(&child, "HUP");
    reloads(addr, "error", 1).await;
    assert_eq!(
        common::http(addr, "GET", "/health/ready", "", b"").await.0,
        200
    );
    let frame = common::sim_frame(quaygrasp::sim::Scenario::Hold, 511, 0);
    let body =
        serde_json::to_vec(&common::json_request(&frame, "after-failed-reload", false)).unwrap();
    let (status, _, reply) = common::post_plan(addr, &body).await;
    assert_eq!(status, 200, "{}", String::from_utf8_lossy(&reply));

    // The file is whole again: the next SIGHUP swaps it in.
    std::fs::copy(&committed, &model).unwrap();
    signal(&child, "HUP");
    reloads(addr, "ok", 1).await;
    assert_eq!(common::model_version(addr).await, version);
    let (status, _, _) = common::post_plan(addr, &body).await;
    assert_eq!(status, 200);

    signal(&child, "TERM");
    let exit = tokio::task::spawn_blocking(move || {
        for _ in 0..300 {
            if let Some(s) = child.try_wait().unwrap() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        let _ = child.kill();
        None
    })
    .await
    .unwrap();
    assert!(exit.expect("exited within 30 s of SIGTERM").success());
}

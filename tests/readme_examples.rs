//! The README's curl and grpcurl examples, run as written against a real server
//! (the committed model): only the ports are replaced by the test server's, since
//! tests bind 127.0.0.1:0. grpcurl comes from `scripts/fetch-grpcurl.sh` (the test
//! command runs it; `GRPCURL` may point elsewhere).

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

/// Every shell command in the README's ```sh blocks that talks to the server,
/// with `\` continuations joined.
fn readme_commands() -> Vec<String> {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md"))
        .expect("README.md");
    let mut out = Vec::new();
    let mut in_sh = false;
    let mut pending = String::new();
    for line in text.lines() {
        if line.starts_with("```") {
            in_sh = line.trim() == "```sh";
            continue;
        }
        if !in_sh {
            continue;
        }
        let l = line.trim();
        if let Some(head) = l.strip_suffix('\\') {
            pending.push_str(head);
            pending.push(' ');
            continue;
        }
        pending.push_str(l);
        let cmd = std::mem::take(&mut pending);
        if cmd.contains("localhost:8080") || cmd.contains("localhost:50051") {
            out.push(cmd);
        }
    }
    out
}

fn grpcurl() -> PathBuf {
    let path = std::env::var_os("GRPCURL")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join(".tools/grpcurl"));
    assert!(
        path.is_file(),
        "grpcurl not found at {} (run scripts/fetch-grpcurl.sh, as scripts/test.sh does)",
        path.display()
    );
    path
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn readme_curl_and_grpcurl_examples_work_as_written() {
    let commands = readme_commands();
    let (plans, health) = (
        commands
            .iter()
            .filter(|c| c.contains("/Plan") || c.contains("/v1/plan"))
            .count(),
        commands.iter().filter(|c| c.contains("Health")).count(),
    );
    assert!(plans >= 3 && health >= 1, "README examples: {commands:#?}");
    let server = common::model_server(common::test_config()).await;
    let grpcurl = grpcurl();
    for cmd in &commands {
        let run = cmd
            .replace("localhost:8080", &server.http_addr.to_string())
            .replace("localhost:50051", &server.grpc_addr.to_string());
        let run = match run.strip_prefix("grpcurl ") {
            Some(rest) => format!("{} {rest}", grpcurl.display()),
            None => run,
        };
        let output = tokio::task::spawn_blocking(move || {
            Command::new("sh")
                .arg("-c")
                .arg(&run)
                .current_dir(env!("CARGO_MANIFEST_DIR"))
                .output()
                .expect("sh")
        })
        .await
        .unwrap();
        let stdout = String::from_utf8_lossy(&output.stdout);
        assert!(
            output.status.success(),
            "{cmd}\nexit {:?}\n{stdout}\n{}",
            output.status,
            String::from_utf8_lossy(&output.stderr)
        );
        let reply: serde_json::Value = serde_json::from_str(&stdout)
            .unwrap_or_else(|e| panic!("{cmd}: not JSON ({e}): {stdout}"));
        if cmd.contains("Health") {
            assert_eq!(reply["status"], "SERVING", "{cmd}: {reply}");
        } else {
            let grasps = reply["grasps"].as_array().map_or(0, |g| g.len());
            assert!(grasps >= 1, "{cmd}: no grasps in {reply}");
            assert!(reply["depthSource"].is_string() || reply["depth_source"].is_string());
        }
    }
}

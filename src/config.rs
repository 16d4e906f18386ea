//! `quaygrasp serve` settings: flags, then `QUAYGRASP_*` environment variables
//! (clap reads both), then an optional TOML file, then defaults.

use serde::{Deserialize, Serialize};

use crate::grasp::units::UnitLoad;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

/// Every setting, each optional so the sources can be layered.
#[derive(clap::Args, Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServeArgs {
    /// TOML file with any of these settings (snake_case keys).
    #[arg(long, env = "QUAYGRASP_CONFIG")]
    #[serde(skip)]
    pub config: Option<PathBuf>,
    /// HTTP listen address (port 0 picks a free port; the bound address is logged).
    #[arg(long, env = "QUAYGRASP_HTTP_ADDR")]
    pub http_addr: Option<SocketAddr>,
    /// gRPC listen address.
    #[arg(long, env = "QUAYGRASP_GRPC_ADDR")]
    pub grpc_addr: Option<SocketAddr>,
    /// The ONNX depth model.
    #[arg(long, env = "QUAYGRASP_MODEL")]
    pub model: Option<PathBuf>,
    /// Confidence calibration (model/calibration.json from scripts/eval_all.sh);
    /// a missing file leaves the planner's raw scores.
    #[arg(long, env = "QUAYGRASP_CALIBRATION")]
    pub calibration: Option<PathBuf>,
    /// Most frames per model execution [default: 1 on the CPU, 8 with CUDA].
    #[arg(long, env = "QUAYGRASP_MAX_BATCH_SIZE")]
    pub max_batch_size: Option<usize>,
    /// Longest a request waits for a fuller batch, ms.
    #[arg(long, env = "QUAYGRASP_MAX_QUEUE_DELAY_MS")]
    pub max_queue_delay_ms: Option<u64>,
    /// Most requests waiting for the model; beyond it RESOURCE_EXHAUSTED / 429.
    #[arg(long, env = "QUAYGRASP_MAX_QUEUE_SIZE")]
    pub max_queue_size: Option<usize>,
    /// Timeout for requests that set none, ms.
    #[arg(long, env = "QUAYGRASP_DEFAULT_TIMEOUT_MS")]
    pub default_timeout_ms: Option<u64>,
    /// Cap on any request's timeout or gRPC deadline, ms.
    #[arg(long, env = "QUAYGRASP_MAX_TIMEOUT_MS")]
    pub max_timeout_ms: Option<u64>,
    /// ONNX Runtime intra-op threads per model instance.
    #[arg(long, env = "QUAYGRASP_INTRA_OP_THREADS")]
    pub intra_op_threads: Option<usize>,
    /// Model instances, each on its own thread with its own session.
    #[arg(long, env = "QUAYGRASP_INSTANCES")]
    pub instances: Option<usize>,
    /// Execution provider: cpu or cuda.
    #[arg(long, env = "QUAYGRASP_PROVIDER")]
    pub provider: Option<String>,
    /// Longest wait for in-flight requests on SIGTERM, seconds.
    #[arg(long, env = "QUAYGRASP_DRAIN_TIMEOUT_S")]
    pub drain_timeout_s: Option<u64>,
    /// Largest HTTP body or gRPC message, MiB.
    #[arg(long, env = "QUAYGRASP_MAX_MESSAGE_MIB")]
    pub max_message_mib: Option<usize>,
    /// Largest decoded frame, megapixels.
    #[arg(long, env = "QUAYGRASP_MAX_MEGAPIXELS")]
    pub max_megapixels: Option<f64>,
    /// Log JSON lines instead of text.
    #[arg(long, env = "QUAYGRASP_LOG_JSON")]
    pub log_json: Option<bool>,
    /// Unit loads the planner knows by their footprint (TOML only:
    /// `[[unit_loads]]` tables; an empty list `unit_loads = []` turns the
    /// catalogue off). Unset: the 50 kg sack ([`crate::grasp::units`]).
    #[arg(skip)]
    pub unit_loads: Option<Vec<UnitLoad>>,
}

/// Where the service looks for its confidence calibration by default.
pub const DEFAULT_CALIBRATION_PATH: &str = "model/calibration.json";

/// `max_batch_size` when unset and the provider is CUDA: a GPU runs a batch of 8 in
/// little more time than one frame.
pub const GPU_MAX_BATCH_SIZE: usize = 8;

/// The effective configuration, logged at start-up.
#[derive(Debug, Clone, Serialize)]
pub struct ServeConfig {
    pub http_addr: SocketAddr,
    pub grpc_addr: SocketAddr,
    pub model: PathBuf,
    pub calibration: PathBuf,
    pub max_batch_size: usize,
    pub max_queue_delay_ms: u64,
    pub max_queue_size: usize,
    pub default_timeout_ms: u64,
    pub max_timeout_ms: u64,
    pub intra_op_threads: usize,
    pub instances: usize,
    pub provider: String,
    pub drain_timeout_s: u64,
    pub max_message_mib: usize,
    pub max_megapixels: f64,
    pub log_json: bool,
    pub unit_loads: Vec<UnitLoad>,
}

impl Default for ServeConfig {
    fn default() -> Self {
        Self {
            http_addr: "0.0.0.0:8080".parse().expect("static"),
            grpc_addr: "0.0.0.0:50051".parse().expect("static"),
            model: PathBuf::from(crate::depth::DEFAULT_MODEL_PATH),
            calibration: PathBuf::from(DEFAULT_CALIBRATION_PATH),
            // On the CPU a batch is no cheaper per frame than single frames (one-thread
            // sessions: batch 4 is about a fifth slower per frame), so frames run as they
            // come, and waiting for company only adds latency (loadtest/README.md: 5 ms
            // of queue delay cost 25 % of throughput). A GPU wants both: GPU_MAX_BATCH_SIZE.
            max_batch_size: 1,
            max_queue_delay_ms: 0,
            max_queue_size: 64,
            default_timeout_ms: 2000,
            max_timeout_ms: 10_000,
            // Two cores, measured (loadtest/README.md): two one-thread sessions beat one
            // two-thread session on throughput (94 vs 74 frames/s) and on tail latency,
            // because a frame's decoding and planning then overlap another's inference.
            intra_op_threads: 1,
            instances: 2,
            provider: "cpu".into(),
            drain_timeout_s: 20,
            max_message_mib: 32,
            max_megapixels: 12.6,
            log_json: false,
            unit_loads: crate::grasp::units::default_unit_loads().to_vec(),
        }
    }
}

impl ServeConfig {
    /// Layers flags/env over the TOML file over defaults.
    pub fn resolve(args: &ServeArgs) -> anyhow::Result<Self> {
        let file: ServeArgs = match &args.config {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .map_err(|e| anyhow::anyhow!("cannot read --config {}: {e}", path.display()))?;
                toml::from_str(&text).map_err(|e| {
                    anyhow::anyhow!(
                        "--config {}: {}",
                        path.display(),
                        e.to_string().replace('\n', " ")
                    )
                })?
            }
            None => ServeArgs::default(),
        };
        let d = Self::default();
        let provider = args
            .provider
            .clone()
            .or(file.provider)
            .unwrap_or(d.provider);
        let c = Self {
            http_addr: args.http_addr.or(file.http_addr).unwrap_or(d.http_addr),
            grpc_addr: args.grpc_addr.or(file.grpc_addr).unwrap_or(d.grpc_addr),
            model: args.model.clone().or(file.model).unwrap_or(d.model),
            calibration: args
                .calibration
                .clone()
                .or(file.calibration)
                .unwrap_or(d.calibration),
            max_batch_size: args.max_batch_size.or(file.max_batch_size).unwrap_or(
                if provider == "cuda" {
                    GPU_MAX_BATCH_SIZE
                } else {
                    d.max_batch_size
                },
            ),
            max_queue_delay_ms: args
                .max_queue_delay_ms
                .or(file.max_queue_delay_ms)
                .unwrap_or(d.max_queue_delay_ms),
            max_queue_size: args
                .max_queue_size
                .or(file.max_queue_size)
                .unwrap_or(d.max_queue_size),
            default_timeout_ms: args
                .default_timeout_ms
                .or(file.default_timeout_ms)
                .unwrap_or(d.default_timeout_ms),
            max_timeout_ms: args
                .max_timeout_ms
                .or(file.max_timeout_ms)
                .unwrap_or(d.max_timeout_ms),
            intra_op_threads: args
                .intra_op_threads
                .or(file.intra_op_threads)
                .unwrap_or(d.intra_op_threads),
            instances: args.instances.or(file.instances).unwrap_or(d.instances),
            provider,
            drain_timeout_s: args
                .drain_timeout_s
                .or(file.drain_timeout_s)
                .unwrap_or(d.drain_timeout_s),
            max_message_mib: args
                .max_message_mib
                .or(file.max_message_mib)
                .unwrap_or(d.max_message_mib),
            max_megapixels: args
                .max_megapixels
                .or(file.max_megapixels)
                .unwrap_or(d.max_megapixels),
            log_json: args.log_json.or(file.log_json).unwrap_or(d.log_json),
            unit_loads: file.unit_loads.unwrap_or(d.unit_loads),
        };
        for u in &c.unit_loads {
            u.check().map_err(|e| anyhow::anyhow!(e))?;
        }
        anyhow::ensure!(c.max_batch_size >= 1, "max_batch_size must be at least 1");
        anyhow::ensure!(c.max_queue_size >= 1, "max_queue_size must be at least 1");
        anyhow::ensure!(c.instances >= 1, "instances must be at least 1");
        anyhow::ensure!(
            c.default_timeout_ms >= 1 && c.max_timeout_ms >= c.default_timeout_ms,
            "need 1 <= default_timeout_ms <= max_timeout_ms"
        );
        anyhow::ensure!(c.max_message_mib >= 1, "max_message_mib must be at least 1");
        anyhow::ensure!(c.max_megapixels > 0.0, "max_megapixels must be > 0");
        Ok(c)
    }

    pub fn max_queue_delay(&self) -> Duration {
        Duration::from_millis(self.max_queue_delay_ms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_over_file_over_defaults() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("q.toml");
        std::fs::write(
            &path,
            "max_batch_size = 8\nmax_queue_size = 16\nhttp_addr = \"127.0.0.1:9000\"\n",
        )
        .unwrap();
        let args = ServeArgs {
            config: Some(path.clone()),
            max_batch_size: Some(2),
            ..Default::default()
        };
        let c = ServeConfig::resolve(&args).unwrap();
        assert_eq!(c.max_batch_size, 2, "the flag wins");
        assert_eq!(c.max_queue_size, 16, "the file fills in");
        assert_eq!(c.http_addr.port(), 9000);
        assert_eq!(c.max_queue_delay_ms, 0, "defaults last");
        std::fs::write(&path, "max_bach_size = 8\n").unwrap();
        let err = ServeConfig::resolve(&ServeArgs {
            config: Some(path),
            ..Default::default()
        })
        .unwrap_err();
        assert!(err.to_string().contains("max_bach_size"), "{err}");
    }

    /// A terminal lists its own unit loads; an empty list turns the
    /// catalogue off, and a malformed entry fails start-up naming itself.
    #[test]
    fn the_unit_load_catalogue_comes_from_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("q.toml");
        let resolve = |text: &str| {
            std::fs::write(&path, text).unwrap();
            ServeConfig::resolve(&ServeArgs {
                config: Some(path.clone()),
                ..Default::default()
            })
        };
        let c = resolve("").unwrap();
        assert_eq!(
            c.unit_loads,
            crate::grasp::units::default_unit_loads().to_vec()
        );
        let c = resolve(
            "[[unit_loads]]\nname = \"rice_sack\"\nshort_side_m = [0.45, 0.5]\n\
             long_side_m = [0.75, 0.8]\nunit_height_m = [0.12, 0.18]\n",
        )
        .unwrap();
        assert_eq!(c.unit_loads.len(), 1);
        assert_eq!(c.unit_loads[0].name, "rice_sack");
        assert_eq!(c.unit_loads[0].unit_height_m, [0.12, 0.18]);
        assert!(resolve("unit_loads = []\n").unwrap().unit_loads.is_empty());
        let err = resolve(
            "[[unit_loads]]\nname = \"bad\"\nshort_side_m = [0.5, 0.4]\n\
             long_side_m = [0.75, 0.8]\nunit_height_m = [0.12, 0.18]\n",
        )
        .unwrap_err();
        assert!(err.to_string().contains("short_side_m"), "{err}");
    }

    /// The Kubernetes ConfigMap's file resolves: a misspelt key would fail the
    /// pod at start, after the rollout began.
    #[test]
    fn the_kubernetes_config_map_resolves() {
        let manifest = include_str!("../deploy/kubernetes/quaygrasp.yaml");
        let toml: String = manifest
            .lines()
            .skip_while(|l| !l.trim_start().starts_with("quaygrasp.toml: |"))
            .skip(1)
            .take_while(|l| l.starts_with("    "))
            .map(|l| format!("{}\n", l.trim_start()))
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("quaygrasp.toml");
        std::fs::write(&path, &toml).unwrap();
        let c = ServeConfig::resolve(&ServeArgs {
            config: Some(path),
            ..Default::default()
        })
        .unwrap();
        assert_eq!(c.grpc_addr.port(), 50051);
        assert!(c.calibration.is_absolute(), "{}", c.calibration.display());
        assert!(c.model.is_absolute(), "{}", c.model.display());
        assert_eq!(
            c.unit_loads,
            crate::grasp::units::default_unit_loads().to_vec()
        );
    }
}

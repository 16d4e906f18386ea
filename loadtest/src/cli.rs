//! Flags (CONTRACT.md `loadtest`) and the checks that keep a run bounded and on loopback.

use anyhow::{bail, Context, Result};
use std::net::{SocketAddr, ToSocketAddrs};
use std::path::PathBuf;

/// What the load goes to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Target {
    /// `quaygrasp.v1.GraspPlanner/Plan` (or `PlanStream` with `--stream`).
    Grpc,
    /// `POST /v1/plan` with the contract's JSON (base64 images).
    Http,
    /// The ONNX model alone through the crate's OrtBackend: the ceiling.
    Raw,
}

impl Target {
    pub fn name(self) -> &'static str {
        match self {
            Target::Grpc => "grpc",
            Target::Http => "http",
            Target::Raw => "raw",
        }
    }
}

/// How the request frame's RGB is encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Encoding {
    /// JPEG, quality 90 (what a crane camera gateway sends).
    Jpeg,
    /// Lossless PNG.
    Png,
    /// Raw RGB8, tightly packed (no decode on the server).
    Rgb8,
}

impl Encoding {
    pub fn name(self) -> &'static str {
        match self {
            Encoding::Jpeg => "jpeg",
            Encoding::Png => "png",
            Encoding::Rgb8 => "rgb8",
        }
    }
}

/// Hard caps whatever the flags say: a run always ends by itself.
pub const MAX_DURATION_S: f64 = 3600.0;
/// See [`MAX_DURATION_S`].
pub const MAX_REQUESTS: u64 = 10_000_000;
/// See [`MAX_DURATION_S`].
pub const MAX_CONCURRENCY: usize = 1024;
/// See [`MAX_DURATION_S`].
pub const MAX_RATE: f64 = 20_000.0;

/// quaygrasp's load generator: closed-loop concurrency sweeps, open-loop Poisson
/// arrivals, and the raw ONNX Runtime ceiling. Loopback targets only.
#[derive(clap::Parser, Debug, Clone)]
#[command(name = "loadtest", version)]
pub struct Args {
    /// grpc, http or raw (the model alone through OrtBackend, no service).
    #[arg(long, value_enum)]
    pub target: Option<Target>,
    /// Server address, loopback only (default 127.0.0.1:50051 for grpc, 127.0.0.1:8080 for http).
    #[arg(long)]
    pub addr: Option<String>,
    /// The ONNX model (raw).
    #[arg(long, default_value = "model/quaydepth.onnx")]
    pub model: PathBuf,
    /// Closed loop: requests kept in flight; a comma list runs a sweep (1,2,4,8).
    #[arg(long, value_delimiter = ',')]
    pub concurrency: Vec<usize>,
    /// Open loop: Poisson arrivals at this many requests/s; a comma list runs a sweep.
    #[arg(long, value_delimiter = ',')]
    pub rate: Vec<f64>,
    /// Most requests issued per measured run (after warm-up).
    #[arg(long, default_value_t = 20_000)]
    pub requests: u64,
    /// Longest measured time per run, seconds (warm-up not included).
    #[arg(long, default_value_t = 60.0)]
    pub duration: f64,
    /// Warm-up before measuring, seconds (its requests are not counted).
    #[arg(long, default_value_t = 3.0)]
    pub warmup: f64,
    /// Measurement window for the stability check, seconds.
    #[arg(long, default_value_t = 5.0)]
    pub window: f64,
    /// Run the whole --duration/--requests even once three windows are stable.
    #[arg(long)]
    pub full: bool,
    /// Frame size WxH (320x240, 640x480, ...).
    #[arg(long, default_value = "320x240", value_parser = parse_size)]
    pub size: (u32, u32),
    /// RGB encoding of the request frames.
    #[arg(long, value_enum, default_value = "jpeg")]
    pub encoding: Encoding,
    /// gRPC: PlanStream (one bidirectional stream per closed-loop worker) instead of unary Plan.
    #[arg(long)]
    pub stream: bool,
    /// Send the simulated sensor depth too (png16_mm), so the server fuses.
    #[arg(long)]
    pub with_depth: bool,
    /// gRPC: HTTP/2 connections the requests are spread over.
    #[arg(long, default_value_t = 1)]
    pub connections: usize,
    /// Distinct simulated frames cycled through.
    #[arg(long, default_value_t = 8)]
    pub frames: usize,
    /// Simulator seed for the frames.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Client-side limit per request, ms; also sent as the request's timeout_ms.
    #[arg(long, default_value_t = 10_000)]
    pub timeout_ms: u64,
    /// Open loop: most requests in flight; an arrival beyond it counts as CLIENT_BACKLOG.
    #[arg(long, default_value_t = 512)]
    pub max_outstanding: usize,
    /// Raw: frames per model execution; a comma list runs a sweep.
    #[arg(long, value_delimiter = ',', default_value = "4")]
    pub batch: Vec<usize>,
    /// Raw: ONNX Runtime intra-op threads (match `quaygrasp serve --intra-op-threads`).
    #[arg(long, default_value_t = 1)]
    pub intra_threads: usize,
    /// Raw: ONNX Runtime sessions running side by side (match `quaygrasp serve --instances`).
    #[arg(long, default_value_t = 2)]
    pub instances: usize,
    /// Raw: execution provider, cpu or cuda.
    #[arg(long, default_value = "cpu")]
    pub provider: String,
    /// Process whose VmRSS is sampled every window (the server's pid); raw samples itself.
    #[arg(long)]
    pub pid: Option<u32>,
    /// Write the result as JSON (the best run's figures at the top, every run under "sweep").
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Append one CSV row per run (a header first when the file is new).
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Draw latency (p50, p99) against throughput as a PNG, from this run or from --from files.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// JSON results to plot instead of running (with --plot); repeat for several series.
    #[arg(long)]
    pub from: Vec<PathBuf>,
    /// Name of this run's series in CSV rows and plots.
    #[arg(long)]
    pub label: Option<String>,
}

/// Parses "WxH".
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("size '{s}' is not WxH (e.g. 320x240)"))?;
    let parse = |t: &str| {
        t.trim()
            .parse::<u32>()
            .ok()
            .filter(|&v| (16..=8192).contains(&v))
            .ok_or_else(|| format!("size '{s}': sides must be whole numbers in 16..=8192"))
    };
    Ok((parse(w)?, parse(h)?))
}

/// Resolves `addr` and refuses it unless every address it names is loopback.
pub fn loopback_addr(addr: &str) -> Result<SocketAddr> {
    let resolved: Vec<SocketAddr> = addr
        .to_socket_addrs()
        .with_context(|| format!("--addr {addr}: not HOST:PORT"))?
        .collect();
    if resolved.is_empty() {
        bail!("--addr {addr} resolves to nothing");
    }
    if let Some(bad) = resolved.iter().find(|a| !a.ip().is_loopback()) {
        bail!("--addr {addr} resolves to {bad}, which is not loopback: loadtest only targets this machine (127.0.0.0/8 or ::1)");
    }
    // Prefer IPv4: the server's default listeners are IPv4.
    Ok(*resolved
        .iter()
        .find(|a| a.is_ipv4())
        .unwrap_or(&resolved[0]))
}

/// One measured run's load shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Load {
    /// Closed loop with this many workers (raw: one worker running batches).
    Closed(usize),
    /// Open loop at this rate, requests/s.
    Open(f64),
}

/// Checks bounds and expands the sweep lists into runs.
pub fn plan_runs(args: &Args) -> Result<Vec<(Load, usize)>> {
    let target = args
        .target
        .context("--target is required (grpc, http or raw)")?;
    if !(args.duration > 0.0 && args.duration <= MAX_DURATION_S) {
        bail!("--duration must be in (0, {MAX_DURATION_S}] seconds");
    }
    if !(args.warmup >= 0.0 && args.warmup <= 600.0) {
        bail!("--warmup must be in [0, 600] seconds");
    }
    if !(args.window >= 0.5 && args.window <= args.duration) {
        bail!("--window must be at least 0.5 s and at most --duration");
    }
    if args.requests == 0 || args.requests > MAX_REQUESTS {
        bail!("--requests must be in 1..={MAX_REQUESTS}");
    }
    if args.instances == 0 || args.instances > 64 {
        bail!("--instances must be in 1..=64");
    }
    if args.frames == 0 || args.frames > 256 {
        bail!("--frames must be in 1..=256");
    }
    if args.connections == 0 || args.connections > 64 {
        bail!("--connections must be in 1..=64");
    }
    if !args.concurrency.is_empty() && !args.rate.is_empty() {
        bail!("give --concurrency (closed loop) or --rate (open loop), not both");
    }
    for &c in &args.concurrency {
        if c == 0 || c > MAX_CONCURRENCY {
            bail!("--concurrency values must be in 1..={MAX_CONCURRENCY}");
        }
    }
    for &r in &args.rate {
        if !(r > 0.0 && r <= MAX_RATE) {
            bail!("--rate values must be in (0, {MAX_RATE}]");
        }
    }
    if target == Target::Raw {
        if !args.rate.is_empty() {
            bail!("raw runs the model back to back; --rate applies to grpc and http");
        }
        if args.batch.iter().any(|&b| b == 0 || b > 256) || args.batch.is_empty() {
            bail!("--batch values must be in 1..=256");
        }
        return Ok(args.batch.iter().map(|&b| (Load::Closed(1), b)).collect());
    }
    if args.stream && !args.rate.is_empty() {
        bail!("--stream is closed loop (one stream per worker); use unary gRPC for --rate");
    }
    if args.stream && target != Target::Grpc {
        bail!("--stream applies to --target grpc");
    }
    if args.rate.is_empty() {
        let list = if args.concurrency.is_empty() {
            vec![1]
        } else {
            args.concurrency.clone()
        };
        Ok(list.into_iter().map(|c| (Load::Closed(c), 0)).collect())
    } else {
        Ok(args.rate.iter().map(|&r| (Load::Open(r), 0)).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[test]
    fn sizes_parse_and_bad_ones_say_why() {
        assert_eq!(parse_size("640x480"), Ok((640, 480)));
        assert_eq!(parse_size("320X240"), Ok((320, 240)));
        assert!(parse_size("640").unwrap_err().contains("WxH"));
        assert!(parse_size("0x480").is_err());
        assert!(parse_size("axb").is_err());
    }

    #[test]
    fn only_loopback_addresses_are_accepted() {
        assert_eq!(
            loopback_addr("127.0.0.1:50051").unwrap(),
            "127.0.0.1:50051".parse().unwrap()
        );
        assert!(loopback_addr("[::1]:8080").unwrap().ip().is_loopback());
        assert!(loopback_addr("127.3.4.5:1").is_ok());
        for bad in [
            "10.0.0.1:50051",
            "192.168.1.2:80",
            "8.8.8.8:53",
            "0.0.0.0:8080",
        ] {
            let e = loopback_addr(bad).unwrap_err().to_string();
            assert!(e.contains("not loopback"), "{bad}: {e}");
        }
        assert!(loopback_addr("no-port").is_err());
    }

    #[test]
    fn sweeps_expand_and_bounds_are_enforced() {
        let a = Args::parse_from(["loadtest", "--target", "grpc", "--concurrency", "1,4,16"]);
        let runs = plan_runs(&a).unwrap();
        assert_eq!(
            runs.iter().map(|r| r.0).collect::<Vec<_>>(),
            vec![Load::Closed(1), Load::Closed(4), Load::Closed(16)]
        );
        let a = Args::parse_from(["loadtest", "--target", "http", "--rate", "5,12.5"]);
        assert_eq!(plan_runs(&a).unwrap()[1].0, Load::Open(12.5));
        let a = Args::parse_from(["loadtest", "--target", "raw", "--batch", "1,8"]);
        assert_eq!(
            plan_runs(&a).unwrap(),
            vec![(Load::Closed(1), 1), (Load::Closed(1), 8)]
        );
        for bad in [
            vec!["loadtest"],
            vec!["loadtest", "--target", "grpc", "--duration", "99999"],
            vec!["loadtest", "--target", "grpc", "--concurrency", "0"],
            vec![
                "loadtest",
                "--target",
                "grpc",
                "--concurrency",
                "2",
                "--rate",
                "3",
            ],
            vec!["loadtest", "--target", "grpc", "--rate", "3", "--stream"],
            vec!["loadtest", "--target", "http", "--stream"],
            vec!["loadtest", "--target", "raw", "--rate", "3"],
            vec!["loadtest", "--target", "grpc", "--requests", "0"],
        ] {
            let a = Args::parse_from(bad.clone());
            assert!(plan_runs(&a).is_err(), "{bad:?} should be refused");
        }
    }
}

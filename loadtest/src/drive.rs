//! Running one measured run: closed-loop workers, an open-loop Poisson dispatcher or
//! the raw model loop, and the monitor that cuts windows, checks stability and stops.

use crate::cli::Load;
use crate::rss;
use crate::stats::{stable, Recorder, Sample, StageTimes, Summary, Window};
use bytes::Bytes;
use http_body_util::{BodyExt, Full};
use quaygrasp::api::pb;
use quaygrasp::api::pb::grasp_planner_client::GraspPlannerClient;
use quaygrasp::depth::{DepthBackend, ModelInput};
use quaygrasp::rng::Rng;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::time::Instant;
use tonic::transport::Channel;

/// The stability tolerance: perf_analyzer's default 10%.
pub const STABILITY: f64 = 0.10;
/// Largest gRPC message either way (a raw 4K frame fits).
const MAX_MESSAGE: usize = 64 << 20;

/// How long and how much one run may measure.
#[derive(Debug, Clone, Copy)]
pub struct Bounds {
    /// Unmeasured lead-in, seconds.
    pub warmup_s: f64,
    /// Most measured seconds.
    pub duration_s: f64,
    /// Window length for the stability check, seconds.
    pub window_s: f64,
    /// Most requests (raw: executions) issued while measuring.
    pub requests: u64,
    /// Keep going after three stable windows.
    pub full: bool,
    /// Per-request client limit.
    pub timeout: Duration,
    /// Open loop: most requests in flight before arrivals are counted as CLIENT_BACKLOG.
    pub max_outstanding: usize,
    /// Process to sample VmRSS from each window.
    pub pid: Option<u32>,
}

/// What a run measured.
#[derive(Debug, Clone)]
pub struct Measured {
    /// Measured seconds (warm-up excluded).
    pub seconds: f64,
    /// Everything over the measured period.
    pub summary: Summary,
    /// Requests (raw: executions) that completed in the measured period, ok or not.
    pub completed: u64,
    /// The windows, in order.
    pub windows: Vec<Window>,
    /// Whether the last three windows met the stability rule.
    pub stable: bool,
    /// VmHWM (peak RSS) of the sampled process at the end, MiB.
    pub rss_hwm_mb: Option<f64>,
    /// Who used the CPUs while measuring.
    pub cpu: Option<CpuShare>,
}

/// Average cores busy over the measured period, by whom: a run is only a measurement
/// of the service when `other` is near zero.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CpuShare {
    /// The whole machine.
    pub machine: f64,
    /// The sampled process (--pid: the server; raw: loadtest itself).
    pub server: f64,
    /// loadtest itself, when it is not the sampled process.
    pub loadtest: f64,
    /// Everything else: other work on the machine that the figures include.
    pub other: f64,
}

/// CPU counters at one instant: (machine busy, sampled pid, loadtest), CPU-seconds.
fn cpu_snapshot(pid: Option<u32>) -> Option<(f64, f64, f64)> {
    let me = std::process::id();
    let own = rss::cpu::process_s(me)?;
    let server = match pid {
        Some(p) if p != me => rss::cpu::process_s(p)?,
        _ => 0.0,
    };
    Some((rss::cpu::machine_busy_s()?, server, own))
}

fn cpu_share(a: (f64, f64, f64), b: (f64, f64, f64), seconds: f64, pid: Option<u32>) -> CpuShare {
    let r = |v: f64| (v / seconds.max(1e-9) * 100.0).round() / 100.0;
    let (machine, server, own) = (b.0 - a.0, b.1 - a.1, b.2 - a.2);
    let raw_self = pid == Some(std::process::id());
    let (server, loadtest) = if raw_self { (own, 0.0) } else { (server, own) };
    CpuShare {
        machine: r(machine),
        server: r(server),
        loadtest: r(loadtest),
        other: r((machine - server - loadtest).max(0.0)),
    }
}

/// State every worker of one run shares.
struct Shared {
    /// Finished requests.
    rec: Recorder,
    /// Set by the monitor: issue nothing more.
    stop: AtomicBool,
    /// Requests issued since warm-up ended (checked against the request bound).
    issued: AtomicU64,
    /// Requests sent and not yet answered.
    inflight: AtomicUsize,
    /// End of warm-up: the zero of every sample's clock.
    measure_from: Instant,
    /// The request bound.
    requests: u64,
}

impl Shared {
    fn new(bounds: &Bounds) -> Arc<Self> {
        Arc::new(Self {
            rec: Recorder::default(),
            stop: AtomicBool::new(false),
            issued: AtomicU64::new(0),
            inflight: AtomicUsize::new(0),
            measure_from: Instant::now() + Duration::from_secs_f64(bounds.warmup_s),
            requests: bounds.requests,
        })
    }

    /// Seconds since warm-up ended (negative during warm-up).
    fn clock(&self, t: Instant) -> f64 {
        if t >= self.measure_from {
            (t - self.measure_from).as_secs_f64()
        } else {
            -(self.measure_from - t).as_secs_f64()
        }
    }

    /// Claims one request slot and counts it in flight; false (and nothing counted)
    /// once stopped or the bound is used up. Counting it in flight first means the
    /// monitor never sees "bound used up, nothing in flight" before its reply is in.
    fn claim(&self) -> bool {
        self.inflight.fetch_add(1, Ordering::AcqRel);
        let ok = !self.stop.load(Ordering::Acquire)
            && (Instant::now() < self.measure_from
                || self.issued.fetch_add(1, Ordering::AcqRel) < self.requests);
        if !ok {
            self.inflight.fetch_sub(1, Ordering::AcqRel);
        }
        ok
    }

    /// Records a claimed request's result and releases its slot.
    fn finish(&self, scheduled: Instant, frames: u32, outcome: Outcome) {
        self.record(scheduled, frames, outcome);
        self.inflight.fetch_sub(1, Ordering::AcqRel);
    }

    fn exhausted(&self) -> bool {
        self.issued.load(Ordering::Acquire) >= self.requests
            && self.inflight.load(Ordering::Acquire) == 0
    }

    fn record(&self, scheduled: Instant, frames: u32, outcome: Outcome) {
        let now = Instant::now();
        self.rec.push(Sample {
            done_s: self.clock(now),
            latency_s: (now - scheduled).as_secs_f64(),
            frames,
            error: outcome.0,
            server: outcome.1,
        });
    }
}

/// A request's result: an error code, and the server's stage timings.
type Outcome = (Option<String>, Option<StageTimes>);

/// "ResourceExhausted" → "RESOURCE_EXHAUSTED", the canonical gRPC code names.
pub fn grpc_code_name(code: tonic::Code) -> String {
    let debug = format!("{code:?}");
    let mut out = String::new();
    for (i, c) in debug.chars().enumerate() {
        if c.is_ascii_uppercase() && i > 0 {
            out.push('_');
        }
        out.push(c.to_ascii_uppercase());
    }
    out
}

fn timings(t: Option<&pb::Timings>) -> Option<StageTimes> {
    t.map(|t| [t.decode, t.queue, t.infer, t.reconstruct, t.plan, t.total])
}

/// A connected client and the pre-built requests it sends.
#[derive(Clone)]
pub enum Client {
    /// gRPC over `channels` (requests spread round-robin).
    Grpc {
        /// One per HTTP/2 connection.
        channels: Vec<GraspPlannerClient<Channel>>,
        /// The requests, cycled through.
        requests: Arc<Vec<pb::PlanRequest>>,
        /// PlanStream instead of Plan.
        stream: bool,
    },
    /// HTTP/1.1 keep-alive (one connection per request in flight).
    Http {
        /// hyper's pooled client (boxed: it is much larger than the gRPC variant).
        client: Box<
            hyper_util::client::legacy::Client<
                hyper_util::client::legacy::connect::HttpConnector,
                Full<Bytes>,
            >,
        >,
        /// `http://addr/v1/plan`.
        uri: hyper::Uri,
        /// Serialised JSON bodies, cycled through.
        bodies: Arc<Vec<Bytes>>,
    },
}

impl Client {
    /// Connects to `addr`; `connections` HTTP/2 connections for gRPC.
    pub async fn grpc(
        addr: SocketAddr,
        connections: usize,
        requests: Vec<pb::PlanRequest>,
        stream: bool,
    ) -> anyhow::Result<Self> {
        let mut channels = Vec::with_capacity(connections);
        for _ in 0..connections {
            let ch = Channel::from_shared(format!("http://{addr}"))?
                .connect_timeout(Duration::from_secs(5))
                .connect()
                .await
                .map_err(|e| anyhow::anyhow!("cannot connect to gRPC {addr}: {e}"))?;
            channels.push(
                GraspPlannerClient::new(ch)
                    .max_decoding_message_size(MAX_MESSAGE)
                    .max_encoding_message_size(MAX_MESSAGE),
            );
        }
        Ok(Client::Grpc {
            channels,
            requests: Arc::new(requests),
            stream,
        })
    }

    pub fn http(addr: SocketAddr, bodies: Vec<Vec<u8>>) -> anyhow::Result<Self> {
        let client =
            hyper_util::client::legacy::Client::builder(hyper_util::rt::TokioExecutor::new())
                .pool_idle_timeout(Duration::from_secs(30))
                .build_http();
        Ok(Client::Http {
            client: Box::new(client),
            uri: format!("http://{addr}/v1/plan").parse()?,
            bodies: Arc::new(bodies.into_iter().map(Bytes::from).collect()),
        })
    }

    /// The server's model and limits (gRPC ModelInfo or GET /v1/model), for the report.
    pub async fn server_info(&self) -> Option<serde_json::Value> {
        match self {
            Client::Grpc { channels, .. } => {
                let r = channels[0]
                    .clone()
                    .model_info(pb::ModelInfoRequest {})
                    .await
                    .ok()?
                    .into_inner();
                Some(serde_json::json!({
                    "model": r.model.map(|m| format!("{} {}", m.name, m.version)),
                    "input": format!("{}x{}", r.input_width, r.input_height),
                    "execution_provider": r.execution_provider,
                    "max_batch_size": r.max_batch_size,
                    "max_queue_size": r.max_queue_size,
                    "max_queue_delay_ms": r.max_queue_delay_ms,
                }))
            }
            Client::Http { client, uri, .. } => {
                let model_uri: hyper::Uri = format!(
                    "http://{}/v1/model",
                    uri.authority().map(|a| a.as_str()).unwrap_or("127.0.0.1")
                )
                .parse()
                .ok()?;
                let resp = client.get(model_uri).await.ok()?;
                let body = resp.into_body().collect().await.ok()?.to_bytes();
                serde_json::from_slice(&body).ok()
            }
        }
    }

    /// One unary request (gRPC Plan or HTTP POST) for frame `i`.
    async fn call(&self, i: usize) -> Outcome {
        match self {
            Client::Grpc {
                channels, requests, ..
            } => {
                let mut c = channels[i % channels.len()].clone();
                match c.plan(requests[i % requests.len()].clone()).await {
                    Ok(r) => (None, timings(r.get_ref().timings_ms.as_ref())),
                    Err(s) => (Some(grpc_code_name(s.code())), None),
                }
            }
            Client::Http {
                client,
                uri,
                bodies,
            } => {
                let req = hyper::Request::post(uri.clone())
                    .header(hyper::header::CONTENT_TYPE, "application/json")
                    .body(Full::new(bodies[i % bodies.len()].clone()))
                    .expect("static request parts");
                let resp = match client.request(req).await {
                    Ok(r) => r,
                    Err(_) => return (Some("TRANSPORT".into()), None),
                };
                let status = resp.status();
                let body = match resp.into_body().collect().await {
                    Ok(b) => b.to_bytes(),
                    Err(_) => return (Some("TRANSPORT".into()), None),
                };
                if !status.is_success() {
                    return (Some(status.as_u16().to_string()), None);
                }
                (None, http_timings(&body))
            }
        }
    }
}

/// `timings_ms` from an HTTP plan reply.
fn http_timings(body: &[u8]) -> Option<StageTimes> {
    #[derive(serde::Deserialize)]
    struct Reply {
        /// The only part of the plan read here.
        timings_ms: std::collections::BTreeMap<String, f64>,
    }
    let r: Reply = serde_json::from_slice(body).ok()?;
    let g = |k: &str| r.timings_ms.get(k).copied().unwrap_or(0.0);
    Some([
        g("decode"),
        g("queue"),
        g("infer"),
        g("reconstruct"),
        g("plan"),
        g("total"),
    ])
}

/// Runs the load `load` against `client` and measures it.
pub async fn run_service(client: &Client, load: Load, bounds: Bounds, seed: u64) -> Measured {
    let shared = Shared::new(&bounds);
    let mut tasks = Vec::new();
    match load {
        Load::Closed(n) => {
            for w in 0..n {
                let (client, shared) = (client.clone(), Arc::clone(&shared));
                tasks.push(tokio::spawn(async move {
                    match &client {
                        Client::Grpc { stream: true, .. } => {
                            stream_worker(&client, w, &shared, bounds.timeout).await
                        }
                        _ => closed_worker(&client, w, &shared, bounds.timeout).await,
                    }
                }));
            }
        }
        Load::Open(rate) => {
            let (client, shared) = (client.clone(), Arc::clone(&shared));
            tasks.push(tokio::spawn(async move {
                open_dispatcher(client, rate, &shared, bounds, seed).await
            }));
        }
    }
    let measured = monitor(&shared, &bounds).await;
    // Let in-flight requests finish (bounded by their own timeout) so none is left behind.
    let _ = tokio::time::timeout(bounds.timeout + Duration::from_secs(1), async {
        for t in tasks {
            let _ = t.await;
        }
        while shared.inflight.load(Ordering::Acquire) > 0 {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    })
    .await;
    measured
}

async fn timed(fut: impl std::future::Future<Output = Outcome>, timeout: Duration) -> Outcome {
    tokio::time::timeout(timeout, fut)
        .await
        .unwrap_or((Some("CLIENT_TIMEOUT".into()), None))
}

async fn closed_worker(client: &Client, worker: usize, shared: &Shared, timeout: Duration) {
    let mut i = worker;
    while shared.claim() {
        let start = Instant::now();
        let outcome = timed(client.call(i), timeout).await;
        shared.finish(start, 1, outcome);
        i += 1;
    }
}

/// One PlanStream per worker, one request outstanding on it at a time; a failed
/// frame ends the stream (the service's contract), so the worker opens a new one.
async fn stream_worker(client: &Client, worker: usize, shared: &Shared, timeout: Duration) {
    let Client::Grpc {
        channels, requests, ..
    } = client
    else {
        return;
    };
    let mut i = worker;
    'streams: while !shared.stop.load(Ordering::Acquire) {
        let (tx, rx) = tokio::sync::mpsc::channel::<pb::PlanRequest>(1);
        let mut c = channels[worker % channels.len()].clone();
        let mut replies = match c
            .plan_stream(tokio_stream::wrappers::ReceiverStream::new(rx))
            .await
        {
            Ok(r) => r.into_inner(),
            Err(s) => {
                // Could not open a stream: count it as a failed request and back off.
                if shared.claim() {
                    shared.finish(Instant::now(), 1, (Some(grpc_code_name(s.code())), None));
                }
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
        };
        while shared.claim() {
            let start = Instant::now();
            let sent = tx.send(requests[i % requests.len()].clone()).await.is_ok();
            i += 1;
            let outcome = if !sent {
                (Some("STREAM_CLOSED".into()), None)
            } else {
                timed(
                    async {
                        match replies.message().await {
                            Ok(Some(r)) => (None, timings(r.timings_ms.as_ref())),
                            Ok(None) => (Some("STREAM_CLOSED".into()), None),
                            Err(s) => (Some(grpc_code_name(s.code())), None),
                        }
                    },
                    timeout,
                )
                .await
            };
            let failed = outcome.0.is_some();
            shared.finish(start, 1, outcome);
            if failed {
                continue 'streams;
            }
        }
        break;
    }
}

/// Poisson arrivals at `rate`: exponential gaps, each request timed from its
/// scheduled arrival (so a late client cannot hide queueing: no coordinated omission).
async fn open_dispatcher(
    client: Client,
    rate: f64,
    shared: &Arc<Shared>,
    bounds: Bounds,
    seed: u64,
) {
    let mut rng = Rng::new(seed ^ rate.to_bits());
    let mut next = Instant::now();
    let mut i = 0usize;
    loop {
        let gap = -(1.0 - rng.f64()).ln() / rate;
        next += Duration::from_secs_f64(gap);
        tokio::time::sleep_until(next).await;
        if !shared.claim() {
            break;
        }
        if shared.inflight.load(Ordering::Acquire) > bounds.max_outstanding {
            shared.finish(next, 1, (Some("CLIENT_BACKLOG".into()), None));
            continue;
        }
        let (client, shared, scheduled) = (client.clone(), Arc::clone(shared), next);
        tokio::spawn(async move {
            let outcome = timed(client.call(i), bounds.timeout).await;
            shared.finish(scheduled, 1, outcome);
        });
        i += 1;
    }
}

/// The raw ceiling: `batch` run back to back on `backend` (on a blocking thread),
/// measured with the same windows as the service. Returns the backend for the next run.
pub async fn run_raw(
    backends: Vec<Box<dyn DepthBackend>>,
    batch: Arc<ModelInput>,
    bounds: Bounds,
) -> (Vec<Box<dyn DepthBackend>>, Measured) {
    let shared = Shared::new(&bounds);
    let frames = batch.len() as u32;
    // One tight loop per session, all drawing on the same request budget, as the
    // service's instances draw on one queue.
    let workers: Vec<_> = backends
        .into_iter()
        .map(|mut backend| {
            let shared = Arc::clone(&shared);
            let batch = Arc::clone(&batch);
            tokio::task::spawn_blocking(move || {
                while shared.claim() {
                    let start = Instant::now();
                    let r = backend.run(&batch);
                    let err = r.err().map(|e| {
                        eprintln!("raw: model execution failed: {e}");
                        "ORT_ERROR".to_string()
                    });
                    shared.finish(start, frames, (err, None));
                }
                backend
            })
        })
        .collect();
    let measured = monitor(&shared, &bounds).await;
    let mut backends = Vec::with_capacity(workers.len());
    for w in workers {
        backends.push(w.await.expect("the raw loop does not panic"));
    }
    (backends, measured)
}

/// Cuts windows from warm-up's end, samples RSS, and stops the run at the first of:
/// three stable windows (unless `full`), the duration, or the request bound used up.
async fn monitor(shared: &Shared, bounds: &Bounds) -> Measured {
    tokio::time::sleep_until(shared.measure_from).await;
    let cpu_start = cpu_snapshot(bounds.pid);
    let mut windows: Vec<Window> = Vec::new();
    let mut stop_s;
    let mut k = 1u32;
    'run: loop {
        let start_s = f64::from(k - 1) * bounds.window_s;
        let end_s = (f64::from(k) * bounds.window_s).min(bounds.duration_s);
        let end = shared.measure_from + Duration::from_secs_f64(end_s);
        while Instant::now() < end {
            tokio::time::sleep((end - Instant::now()).min(Duration::from_millis(20))).await;
            if shared.exhausted() {
                stop_s = shared.clock(Instant::now());
                break 'run;
            }
        }
        stop_s = end_s;
        let s = Summary::of(&shared.rec.between(start_s, end_s), end_s - start_s);
        windows.push(Window {
            end_s,
            throughput_rps: round3(s.throughput),
            p50_ms: s.latency.p50,
            p99_ms: s.latency.p99,
            errors: s.errors.values().sum(),
            rss_mb: bounds.pid.and_then(|p| rss::read(p).map(|r| r.rss_mb)),
        });
        if (!bounds.full && stable(&windows, STABILITY)) || end_s >= bounds.duration_s {
            break;
        }
        k += 1;
    }
    shared.stop.store(true, Ordering::Release);
    let cpu = cpu_start
        .zip(cpu_snapshot(bounds.pid))
        .map(|(a, b)| cpu_share(a, b, stop_s, bounds.pid));
    let samples = shared.rec.between(0.0, stop_s + 1e-9);
    Measured {
        seconds: stop_s,
        summary: Summary::of(&samples, stop_s),
        completed: samples.len() as u64,
        stable: stable(&windows, STABILITY),
        windows,
        rss_hwm_mb: bounds.pid.and_then(|p| rss::read(p).map(|r| r.hwm_mb)),
        cpu,
    }
}

fn round3(v: f64) -> f64 {
    (v * 1e3).round() / 1e3
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grpc_codes_get_their_canonical_names() {
        assert_eq!(
            grpc_code_name(tonic::Code::ResourceExhausted),
            "RESOURCE_EXHAUSTED"
        );
        assert_eq!(
            grpc_code_name(tonic::Code::DeadlineExceeded),
            "DEADLINE_EXCEEDED"
        );
        assert_eq!(grpc_code_name(tonic::Code::Internal), "INTERNAL");
        assert_eq!(grpc_code_name(tonic::Code::Ok), "OK");
    }

    #[test]
    fn http_replies_yield_their_stage_timings() {
        let body = br#"{"grasps": [], "timings_ms": {"decode": 1.5, "queue": 2, "infer": 9, "reconstruct": 0.5, "plan": 3, "total": 16}}"#;
        assert_eq!(http_timings(body), Some([1.5, 2.0, 9.0, 0.5, 3.0, 16.0]));
        assert_eq!(http_timings(b"not json"), None);
    }
}

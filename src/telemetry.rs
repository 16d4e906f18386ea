//! Logs (tracing, optionally JSON) and Prometheus metrics. Every metric name is
//! here, with explicit histogram buckets, so dashboards have one place to read.

use metrics_exporter_prometheus::{Matcher, PrometheusBuilder, PrometheusHandle};
use std::sync::OnceLock;
use std::time::Duration;

pub const REQUESTS: &str = "quaygrasp_requests_total";
pub const REQUEST_DURATION: &str = "quaygrasp_request_duration_seconds";
pub const STAGE_DURATION: &str = "quaygrasp_stage_duration_seconds";
pub const QUEUE_DEPTH: &str = "quaygrasp_queue_depth";
pub const BATCH_SIZE: &str = "quaygrasp_batch_size";
pub const MODEL_EXECUTIONS: &str = "quaygrasp_model_executions_total";
pub const MODEL_INFERENCES: &str = "quaygrasp_model_inferences_total";
pub const GRASPS_RETURNED: &str = "quaygrasp_grasps_returned_total";
pub const GRASP_CONFIDENCE: &str = "quaygrasp_grasp_confidence";
pub const REJECTED: &str = "quaygrasp_rejected_total";
pub const READY: &str = "quaygrasp_ready";
pub const PRIOR_CACHE: &str = "quaygrasp_prior_cache_total";
pub const MODEL_RELOADS: &str = "quaygrasp_model_reloads_total";
pub const FUSIONS: &str = "quaygrasp_fusions_total";
pub const PLANS: &str = "quaygrasp_plans_total";

static PROMETHEUS: OnceLock<PrometheusHandle> = OnceLock::new();

/// Installs the Prometheus recorder once per process and returns its handle.
pub fn prometheus() -> &'static PrometheusHandle {
    PROMETHEUS.get_or_init(|| {
        let seconds = [
            0.001, 0.0025, 0.005, 0.01, 0.015, 0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.25, 0.5, 1.0,
            2.5, 5.0,
        ];
        let handle = PrometheusBuilder::new()
            .set_buckets_for_metric(Matcher::Full(REQUEST_DURATION.into()), &seconds)
            .and_then(|b| b.set_buckets_for_metric(Matcher::Full(STAGE_DURATION.into()), &seconds))
            .and_then(|b| {
                b.set_buckets_for_metric(
                    Matcher::Full(BATCH_SIZE.into()),
                    &[1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 32.0],
                )
            })
            .and_then(|b| {
                b.set_buckets_for_metric(
                    Matcher::Full(GRASP_CONFIDENCE.into()),
                    &[0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 1.0],
                )
            })
            .expect("static buckets are valid")
            .install_recorder()
            .expect("one recorder per process");
        describe();
        // The exporter keeps histograms in buckets that need periodic upkeep.
        let upkeep = handle.clone();
        std::thread::Builder::new()
            .name("metrics-upkeep".into())
            .spawn(move || loop {
                std::thread::sleep(Duration::from_secs(5));
                upkeep.run_upkeep();
            })
            .expect("spawn upkeep");
        handle
    })
}

fn describe() {
    metrics::describe_counter!(
        REQUESTS,
        "Plan requests answered, by protocol and status code."
    );
    metrics::describe_histogram!(
        REQUEST_DURATION,
        metrics::Unit::Seconds,
        "Plan request wall time."
    );
    metrics::describe_histogram!(
        STAGE_DURATION,
        metrics::Unit::Seconds,
        "Time per pipeline stage."
    );
    metrics::describe_gauge!(QUEUE_DEPTH, "Requests waiting for the depth model.");
    metrics::describe_histogram!(BATCH_SIZE, "Frames per model execution.");
    metrics::describe_counter!(MODEL_EXECUTIONS, "Depth model executions (batches).");
    metrics::describe_counter!(MODEL_INFERENCES, "Frames the depth model inferred.");
    metrics::describe_counter!(GRASPS_RETURNED, "Grasps returned in plans.");
    metrics::describe_histogram!(GRASP_CONFIDENCE, "Confidence of returned grasps.");
    metrics::describe_counter!(REJECTED, "Requests refused or dropped, by reason.");
    metrics::describe_gauge!(READY, "1 when the service reports ready.");
    metrics::describe_counter!(
        PRIOR_CACHE,
        "Structure-prior lookups, by result (hit: reused; miss: ray-cast for this frame)."
    );
    metrics::describe_counter!(
        MODEL_RELOADS,
        "Model reloads (SIGHUP), by result (ok: swapped in; error: the running model kept)."
    );
    metrics::describe_counter!(
        PLANS,
        "Plans made, by outcome (grasps; last_resort: only the relaxed second pass found \
         any, at lower confidence; no_grasp: nothing to grasp). A rising no_grasp or \
         last_resort share means the cargo or the view has drifted from what the planner \
         handles."
    );
    metrics::describe_counter!(
        FUSIONS,
        "RGB + sensor frames, by result (filled: the prediction filled the sensor's holes; \
         sensor_only: it disagreed with the sensor, the holes stayed unknown). A rising \
         sensor_only share means the camera's scenes have drifted from the model's."
    );
}

pub fn queue_depth(n: usize) {
    metrics::gauge!(QUEUE_DEPTH).set(n as f64);
}

pub fn model_execution(batch: usize, took: Duration) {
    metrics::counter!(MODEL_EXECUTIONS).increment(1);
    metrics::counter!(MODEL_INFERENCES).increment(batch as u64);
    metrics::histogram!(BATCH_SIZE).record(batch as f64);
    stage("infer", took);
}

pub fn stage(name: &'static str, took: Duration) {
    metrics::histogram!(STAGE_DURATION, "stage" => name).record(took.as_secs_f64());
}

pub fn prior_cache(outcome: crate::depth::CacheOutcome) {
    let result = match outcome {
        crate::depth::CacheOutcome::Hit => "hit",
        crate::depth::CacheOutcome::Miss => "miss",
    };
    metrics::counter!(PRIOR_CACHE, "result" => result).increment(1);
}

pub fn rejected(reason: &'static str) {
    metrics::counter!(REJECTED, "reason" => reason).increment(1);
}

pub fn request(protocol: &'static str, code: &str, took: Duration) {
    metrics::counter!(REQUESTS, "protocol" => protocol, "code" => code.to_string()).increment(1);
    metrics::histogram!(REQUEST_DURATION, "protocol" => protocol).record(took.as_secs_f64());
}

pub fn grasps(confidences: impl Iterator<Item = f64>) {
    let mut n = 0;
    for c in confidences {
        metrics::histogram!(GRASP_CONFIDENCE).record(c);
        n += 1;
    }
    metrics::counter!(GRASPS_RETURNED).increment(n);
}

/// Counts a plan by its outcome (see [`PLANS`]).
pub fn plan_outcome(grasps: usize, last_resort: bool) {
    let outcome = match (grasps, last_resort) {
        (0, _) => "no_grasp",
        (_, true) => "last_resort",
        _ => "grasps",
    };
    metrics::counter!(PLANS, "outcome" => outcome).increment(1);
}

pub fn model_reload(ok: bool) {
    metrics::counter!(MODEL_RELOADS, "result" => if ok { "ok" } else { "error" }).increment(1);
}

pub fn fusion(filled: bool) {
    let result = if filled { "filled" } else { "sensor_only" };
    metrics::counter!(FUSIONS, "result" => result).increment(1);
}

pub fn ready(is_ready: bool) {
    metrics::gauge!(READY).set(if is_ready { 1.0 } else { 0.0 });
}

/// Starts logging: `RUST_LOG` filters (default info), JSON lines when asked.
pub fn init_logging(json: bool) {
    let filter =
        tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into());
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let _ = if json {
        builder.json().try_init()
    } else {
        builder.try_init()
    };
}

//! Results as JSON (CONTRACT.md keys at the top level) and CSV rows.

use crate::stats::{Latency, Window};
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

/// Resident memory over a run, MiB.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RssReport {
    /// VmRSS at the end of the first window.
    pub first: f64,
    /// VmRSS at the end of the last window.
    pub last: f64,
    /// Smallest window reading.
    pub min: f64,
    /// Largest window reading.
    pub max: f64,
    /// VmHWM at the end: the process's peak resident size.
    pub peak: f64,
    /// max / min of the window readings ≤ 1.10: memory stayed flat within 10%.
    pub flat_within_10pct: bool,
}

impl RssReport {
    /// From the windows' readings and the final VmHWM; None without readings.
    pub fn of(windows: &[Window], hwm: Option<f64>) -> Option<Self> {
        let v: Vec<f64> = windows.iter().filter_map(|w| w.rss_mb).collect();
        let (first, last) = (*v.first()?, *v.last()?);
        let min = v.iter().copied().fold(f64::MAX, f64::min);
        let max = v.iter().copied().fold(f64::MIN, f64::max);
        Some(Self {
            first,
            last,
            min,
            max,
            peak: hwm.unwrap_or(max).max(max),
            flat_within_10pct: min > 0.0 && max / min <= 1.10,
        })
    }
}

/// One measured run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    /// Series name for plots and CSV (--label, else target and settings).
    pub label: String,
    /// grpc, http or raw.
    pub target: String,
    /// unary, stream, http or ort: what carried the requests.
    pub transport: String,
    /// closed or open loop.
    pub mode: String,
    /// Closed loop: requests in flight (raw: 1).
    pub concurrency: Option<usize>,
    /// Open loop: the Poisson arrival rate asked for, requests/s.
    pub rate: Option<f64>,
    /// Raw: frames per model execution.
    pub batch: Option<usize>,
    /// Frame size, WxH.
    pub size: String,
    /// RGB encoding of the requests (raw: none, the model takes tensors).
    pub encoding: String,
    /// Whether requests carried sensor depth (the fused path).
    pub with_depth: bool,
    /// Requests (raw: model executions) that completed while measuring, ok or not.
    pub requests: u64,
    /// Of those, the successful ones.
    pub ok: u64,
    /// Measured seconds, warm-up excluded.
    pub duration_s: f64,
    /// Successful frames per second over the measured period.
    pub throughput_rps: f64,
    /// Latency of successful requests (raw: of one execution).
    pub latency_ms: Latency,
    /// Failed requests by status code (gRPC code name, HTTP status, or CLIENT_*).
    pub errors: BTreeMap<String, u64>,
    /// Three consecutive windows within 10% on throughput and median latency.
    pub stable: bool,
    /// The measurement windows.
    pub windows: Vec<Window>,
    /// Resident memory of the sampled process (--pid; raw: loadtest itself).
    pub rss_mb: Option<RssReport>,
    /// Mean per-stage times the server reported (timings_ms), ms.
    pub server_ms: Option<BTreeMap<String, f64>>,
    /// The server's model and batching settings (gRPC ModelInfo / GET /v1/model), or raw's session.
    pub server: Option<serde_json::Value>,
    /// Average cores busy while measuring: the machine, the server, loadtest, and other work.
    #[serde(default)]
    pub cpu: Option<crate::drive::CpuShare>,
    /// When the run ended, seconds since the Unix epoch.
    pub ended_unix_s: u64,
}

/// What --json writes: the best run's figures at the top level (so the contract's keys
/// are always there), and every run of a sweep under `sweep`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Report {
    /// The run with the highest throughput.
    #[serde(flatten)]
    pub best: RunResult,
    /// Every run, in the order they ran.
    #[serde(default)]
    pub sweep: Vec<RunResult>,
}

impl Report {
    /// None for an empty list.
    pub fn of(runs: &[RunResult]) -> Option<Self> {
        let best = runs
            .iter()
            .max_by(|a, b| a.throughput_rps.total_cmp(&b.throughput_rps))?
            .clone();
        Some(Self {
            best,
            sweep: runs.to_vec(),
        })
    }

    /// Every run the report holds (a single-run file has an empty or one-entry sweep).
    pub fn runs(&self) -> Vec<RunResult> {
        if self.sweep.is_empty() {
            vec![self.best.clone()]
        } else {
            self.sweep.clone()
        }
    }

    pub fn write(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self)? + "\n";
        std::fs::write(path, text)
            .with_context(|| format!("cannot write --json {}", path.display()))
    }

    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        serde_json::from_str(&text)
            .with_context(|| format!("{} is not a loadtest result", path.display()))
    }
}

/// The CSV columns, in order.
pub const CSV_HEADER: &str = "label,target,transport,mode,size,encoding,with_depth,concurrency,rate,batch,requests,ok,errors,duration_s,throughput_rps,p50_ms,p90_ms,p99_ms,p999_ms,mean_ms,stable,rss_peak_mb,rss_first_mb,rss_last_mb,rss_flat,cpu_server,cpu_loadtest,cpu_other";

/// One CSV row for a run (no quoting needed: labels have their commas replaced).
pub fn csv_row(r: &RunResult) -> String {
    let opt = |v: Option<String>| v.unwrap_or_default();
    let rss = r.rss_mb;
    [
        r.label.replace(',', ";"),
        r.target.clone(),
        r.transport.clone(),
        r.mode.clone(),
        r.size.clone(),
        r.encoding.clone(),
        r.with_depth.to_string(),
        opt(r.concurrency.map(|c| c.to_string())),
        opt(r.rate.map(|c| c.to_string())),
        opt(r.batch.map(|c| c.to_string())),
        r.requests.to_string(),
        r.ok.to_string(),
        r.errors.values().sum::<u64>().to_string(),
        format!("{:.3}", r.duration_s),
        format!("{:.3}", r.throughput_rps),
        r.latency_ms.p50.to_string(),
        r.latency_ms.p90.to_string(),
        r.latency_ms.p99.to_string(),
        r.latency_ms.p999.to_string(),
        r.latency_ms.mean.to_string(),
        r.stable.to_string(),
        opt(rss.map(|x| x.peak.to_string())),
        opt(rss.map(|x| x.first.to_string())),
        opt(rss.map(|x| x.last.to_string())),
        opt(rss.map(|x| x.flat_within_10pct.to_string())),
        opt(r.cpu.map(|c| c.server.to_string())),
        opt(r.cpu.map(|c| c.loadtest.to_string())),
        opt(r.cpu.map(|c| c.other.to_string())),
    ]
    .join(",")
}

/// Appends rows to `path`, writing the header first when the file is new or empty.
pub fn append_csv(path: &Path, runs: &[RunResult]) -> Result<()> {
    let fresh = std::fs::metadata(path)
        .map(|m| m.len() == 0)
        .unwrap_or(true);
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("cannot open --csv {}", path.display()))?;
    if fresh {
        writeln!(f, "{CSV_HEADER}")?;
    }
    for r in runs {
        writeln!(f, "{}", csv_row(r))?;
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub fn run(label: &str, target: &str, rps: f64, p50: f64, p99: f64) -> RunResult {
        RunResult {
            label: label.into(),
            target: target.into(),
            transport: "unary".into(),
            mode: "closed".into(),
            concurrency: Some(4),
            rate: None,
            batch: None,
            size: "320x240".into(),
            encoding: "jpeg".into(),
            with_depth: false,
            requests: 100,
            ok: 99,
            duration_s: 10.0,
            throughput_rps: rps,
            latency_ms: Latency {
                p50,
                p90: p50 * 1.2,
                p99,
                p999: p99,
                mean: p50,
                max: p99,
            },
            errors: BTreeMap::from([("RESOURCE_EXHAUSTED".to_string(), 1)]),
            stable: true,
            windows: vec![],
            rss_mb: None,
            server_ms: None,
            server: None,
            cpu: None,
            ended_unix_s: 0,
        }
    }

    #[test]
    fn json_has_the_contract_keys_and_reads_back() {
        let runs = vec![
            run("a", "grpc", 50.0, 20.0, 40.0),
            run("a", "grpc", 80.0, 30.0, 60.0),
        ];
        let report = Report::of(&runs).unwrap();
        let v: serde_json::Value = serde_json::to_value(&report).unwrap();
        for key in [
            "target",
            "concurrency",
            "rate",
            "requests",
            "throughput_rps",
            "latency_ms",
            "errors",
        ] {
            assert!(v.get(key).is_some(), "missing {key}");
        }
        for key in ["p50", "p90", "p99", "p999"] {
            assert!(
                v["latency_ms"].get(key).is_some(),
                "missing latency_ms.{key}"
            );
        }
        assert_eq!(v["throughput_rps"], 80.0, "the best run is on top");
        assert_eq!(v["errors"]["RESOURCE_EXHAUSTED"], 1);
        assert_eq!(v["sweep"].as_array().unwrap().len(), 2);
        let dir = std::env::temp_dir().join(format!("loadtest-report-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.json");
        report.write(&path).unwrap();
        assert_eq!(Report::read(&path).unwrap().runs(), runs);
        let csv = dir.join("r.csv");
        let _ = std::fs::remove_file(&csv);
        append_csv(&csv, &runs).unwrap();
        append_csv(&csv, &runs[..1]).unwrap();
        let text = std::fs::read_to_string(&csv).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 4, "one header, three rows");
        assert_eq!(lines[0], CSV_HEADER);
        assert_eq!(lines[1].split(',').count(), CSV_HEADER.split(',').count());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn rss_flatness_is_max_over_min() {
        let w = |rss: f64| Window {
            end_s: 0.0,
            throughput_rps: 1.0,
            p50_ms: 1.0,
            p99_ms: 1.0,
            errors: 0,
            rss_mb: Some(rss),
        };
        let r = RssReport::of(&[w(200.0), w(210.0), w(205.0)], Some(230.0)).unwrap();
        assert!(r.flat_within_10pct);
        assert_eq!(
            (r.first, r.last, r.min, r.max, r.peak),
            (200.0, 205.0, 200.0, 210.0, 230.0)
        );
        assert!(
            !RssReport::of(&[w(200.0), w(240.0)], None)
                .unwrap()
                .flat_within_10pct
        );
        assert!(RssReport::of(&[], None).is_none());
    }
}

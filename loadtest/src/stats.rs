//! Samples, percentiles, measurement windows and perf_analyzer's stability rule.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Mutex;

/// Per-stage server timings echoed in a plan reply (CONTRACT.md `timings_ms`).
pub type StageTimes = [f64; 6];
/// Names of [`StageTimes`] entries, in order.
pub const STAGES: [&str; 6] = ["decode", "queue", "infer", "reconstruct", "plan", "total"];

/// One finished request (raw: one model execution).
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Completion time, seconds since the end of warm-up (negative: during warm-up).
    pub done_s: f64,
    /// From the request's scheduled start to its reply, seconds.
    pub latency_s: f64,
    /// Frames it carried (raw: the batch size; else 1).
    pub frames: u32,
    /// None when it succeeded, else the status code's name (RESOURCE_EXHAUSTED, 429, ...).
    pub error: Option<String>,
    /// The server's own stage timings, when the reply carried them.
    pub server: Option<StageTimes>,
}

/// Samples shared by every worker of a run; a mutex is plenty at these rates.
#[derive(Debug, Default)]
pub struct Recorder {
    /// Everything recorded so far, in completion order.
    samples: Mutex<Vec<Sample>>,
}

impl Recorder {
    pub fn push(&self, s: Sample) {
        self.samples
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(s);
    }

    /// The samples that completed in `[from, to)` seconds.
    pub fn between(&self, from: f64, to: f64) -> Vec<Sample> {
        self.samples
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
            .filter(|s| s.done_s >= from && s.done_s < to)
            .cloned()
            .collect()
    }
}

/// Nearest-rank percentile (q in [0, 1]) of ascending `sorted`; 0 when empty.
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// Latency figures of a set of successful requests, milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Latency {
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Arithmetic mean.
    pub mean: f64,
    /// Slowest.
    pub max: f64,
}

impl Latency {
    /// From latencies in seconds (any order).
    pub fn of(latencies_s: &[f64]) -> Self {
        let mut ms: Vec<f64> = latencies_s.iter().map(|s| s * 1e3).collect();
        ms.sort_by(f64::total_cmp);
        let mean = if ms.is_empty() {
            0.0
        } else {
            ms.iter().sum::<f64>() / ms.len() as f64
        };
        let r = |v: f64| (v * 1e3).round() / 1e3;
        Self {
            p50: r(percentile(&ms, 0.50)),
            p90: r(percentile(&ms, 0.90)),
            p99: r(percentile(&ms, 0.99)),
            p999: r(percentile(&ms, 0.999)),
            mean: r(mean),
            max: r(ms.last().copied().unwrap_or(0.0)),
        }
    }
}

/// Throughput, latency and errors of a set of samples over `seconds`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Summary {
    /// Successful requests.
    pub ok: u64,
    /// Frames in successful requests per second (raw: frames, else requests).
    pub throughput: f64,
    /// Latency of successful requests.
    pub latency: Latency,
    /// Failed requests by code.
    pub errors: BTreeMap<String, u64>,
    /// Mean server stage timings over the successful requests that reported them.
    pub server_ms: Option<BTreeMap<String, f64>>,
}

impl Summary {
    pub fn of(samples: &[Sample], seconds: f64) -> Self {
        let ok: Vec<&Sample> = samples.iter().filter(|s| s.error.is_none()).collect();
        let frames: u64 = ok.iter().map(|s| u64::from(s.frames)).sum();
        let mut errors = BTreeMap::new();
        for s in samples {
            if let Some(code) = &s.error {
                *errors.entry(code.clone()).or_insert(0) += 1;
            }
        }
        let timed: Vec<&StageTimes> = ok.iter().filter_map(|s| s.server.as_ref()).collect();
        let server_ms = (!timed.is_empty()).then(|| {
            STAGES
                .iter()
                .enumerate()
                .map(|(i, name)| {
                    let mean = timed.iter().map(|t| t[i]).sum::<f64>() / timed.len() as f64;
                    (name.to_string(), (mean * 1e3).round() / 1e3)
                })
                .collect()
        });
        Self {
            ok: ok.len() as u64,
            throughput: if seconds > 0.0 {
                frames as f64 / seconds
            } else {
                0.0
            },
            latency: Latency::of(&ok.iter().map(|s| s.latency_s).collect::<Vec<_>>()),
            errors,
            server_ms,
        }
    }
}

/// One measurement window of a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Window {
    /// End of the window, seconds since warm-up ended.
    pub end_s: f64,
    /// Throughput in the window (frames/s).
    pub throughput_rps: f64,
    /// Median latency in the window, ms.
    pub p50_ms: f64,
    /// 99th-percentile latency in the window, ms.
    pub p99_ms: f64,
    /// Failed requests in the window.
    pub errors: u64,
    /// VmRSS of the sampled process at the window's end, MiB.
    pub rss_mb: Option<f64>,
}

/// perf_analyzer's rule: the last three windows are stable when, for throughput
/// and for median latency alike, max/min ≤ 1 + `tolerance` (0.10 for 10%).
pub fn stable(windows: &[Window], tolerance: f64) -> bool {
    if windows.len() < 3 {
        return false;
    }
    let last = &windows[windows.len() - 3..];
    let within = |f: fn(&Window) -> f64| {
        let (lo, hi) = last
            .iter()
            .map(f)
            .fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
        lo > 0.0 && hi / lo <= 1.0 + tolerance
    };
    within(|w| w.throughput_rps) && within(|w| w.p50_ms)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ok(done_s: f64, latency_ms: f64) -> Sample {
        Sample {
            done_s,
            latency_s: latency_ms / 1e3,
            frames: 1,
            error: None,
            server: None,
        }
    }

    #[test]
    fn nearest_rank_percentiles() {
        let v: Vec<f64> = (1..=1000).map(f64::from).collect();
        assert_eq!(percentile(&v, 0.5), 500.0);
        assert_eq!(percentile(&v, 0.99), 990.0);
        assert_eq!(percentile(&v, 0.999), 999.0);
        assert_eq!(percentile(&v, 1.0), 1000.0);
        assert_eq!(percentile(&v, 0.0), 1.0);
        assert_eq!(percentile(&[], 0.5), 0.0);
        assert_eq!(percentile(&[7.0], 0.999), 7.0);
    }

    #[test]
    fn summary_counts_frames_errors_and_server_stages() {
        let mut samples: Vec<Sample> = (0..10)
            .map(|i| ok(i as f64 * 0.1, 10.0 + i as f64))
            .collect();
        samples[0].frames = 4;
        samples[1].server = Some([1.0, 2.0, 3.0, 4.0, 5.0, 15.0]);
        samples[2].server = Some([3.0, 2.0, 3.0, 4.0, 5.0, 17.0]);
        samples.push(Sample {
            error: Some("RESOURCE_EXHAUSTED".into()),
            ..ok(0.5, 1.0)
        });
        samples.push(Sample {
            error: Some("RESOURCE_EXHAUSTED".into()),
            ..ok(0.6, 1.0)
        });
        let s = Summary::of(&samples, 2.0);
        assert_eq!(s.ok, 10);
        assert_eq!(s.throughput, 13.0 / 2.0, "the 4-frame batch counts 4");
        assert_eq!(s.errors["RESOURCE_EXHAUSTED"], 2);
        assert_eq!(s.latency.p50, 14.0, "errors' latencies are not mixed in");
        assert_eq!(s.latency.max, 19.0);
        let server = s.server_ms.unwrap();
        assert_eq!(server["decode"], 2.0);
        assert_eq!(server["total"], 16.0);
    }

    #[test]
    fn recorder_selects_by_completion_time() {
        let r = Recorder::default();
        for t in [-1.0, 0.0, 0.5, 1.0, 1.5] {
            r.push(ok(t, 1.0));
        }
        assert_eq!(
            r.between(0.0, 1.0).len(),
            2,
            "warm-up and the window's end are excluded"
        );
        assert_eq!(r.between(-5.0, 5.0).len(), 5);
    }

    fn w(rps: f64, p50: f64) -> Window {
        Window {
            end_s: 0.0,
            throughput_rps: rps,
            p50_ms: p50,
            p99_ms: p50 * 2.0,
            errors: 0,
            rss_mb: None,
        }
    }

    #[test]
    fn stability_needs_three_windows_within_ten_percent_on_both() {
        assert!(!stable(&[w(100.0, 10.0), w(100.0, 10.0)], 0.1));
        assert!(stable(
            &[
                w(50.0, 30.0),
                w(100.0, 10.0),
                w(105.0, 10.5),
                w(109.0, 10.9)
            ],
            0.1
        ));
        assert!(
            !stable(&[w(100.0, 10.0), w(105.0, 10.0), w(111.0, 10.0)], 0.1),
            "throughput spread 11%"
        );
        assert!(
            !stable(&[w(100.0, 10.0), w(100.0, 10.0), w(100.0, 12.0)], 0.1),
            "latency spread 20%"
        );
        assert!(
            !stable(&[w(0.0, 0.0), w(0.0, 0.0), w(0.0, 0.0)], 0.1),
            "an idle run is not a measurement"
        );
    }
}

//! quaygrasp's load generator (issue 6): gRPC (unary and stream) and HTTP load from
//! simulator frames, closed-loop concurrency sweeps and open-loop Poisson arrivals,
//! and the raw ONNX Runtime ceiling the service is measured against.
//!
//! - [`cli`]: flags (CONTRACT.md `loadtest`), bounds and the loopback-only check;
//! - [`workload`]: simulated frames encoded into requests before timing starts;
//! - [`drive`]: the workers, the Poisson dispatcher, the raw loop and the monitor;
//! - [`stats`]: percentiles, windows and the stability rule;
//! - [`report`], [`plot`], [`rss`]: JSON/CSV, the PNG, memory readings.
#![forbid(unsafe_code)]

pub mod cli;
pub mod drive;
pub mod plot;
pub mod report;
pub mod rss;
pub mod stats;
pub mod workload;

//! quaygrasp plans grasps for ship unloaders and quayside cranes from camera frames.
//!
//! Module layout, one concern each:
//! - [`camera`]: the pinhole model and camera-to-world extrinsics (CONTRACT.md conventions).
//! - [`rng`]: the deterministic generator behind every seeded result.
//! - [`sim`]: the scene simulator (ship holds and the reference bench), an analytic
//!   ray caster that writes RGB, depth, sensor depth, masks and scene.json.
//! - [`depth`]: monocular metric depth: preprocessing, the prior (plane, or the empty
//!   hold), the ONNX Runtime backend, sensor/prediction fusion, the image-guided
//!   refinement of predictions without a sensor, png16_mm.
//! - [`grasp`]: the grasp planner: depth frame → height map → segments → ranked,
//!   collision-checked picks (unit loads) and digs (bulk).
//! - [`frame`]: request images (JPEG, PNG, raw RGB8; depth png16_mm, f32_m) with limits.
//! - [`batcher`]: the dynamic batcher: one queue task, model threads, deadlines.
//! - [`service`]: the pipeline every listener shares (validate, infer, fuse, plan).
//! - [`api`], [`server`]: gRPC and HTTP listeners in one process; start-up, health, drain.
//! - [`error`]: one error enum mapped to HTTP and gRPC codes.
//! - [`config`], [`telemetry`]: configuration; logs and Prometheus metrics.
//! - [`eval`]: grasp quality against the simulator's ground truth, with calibration.
//! - [`cli`]: the `quaygrasp` subcommands; the binary only calls [`cli::main`].
//!
//! The core (geometry, simulator, planner) does no network I/O.
#![forbid(unsafe_code)]

pub mod api;
pub mod batcher;
pub mod camera;
pub mod cli;
pub mod config;
pub mod depth;
pub mod error;
pub mod eval;
pub mod frame;
pub mod grasp;
pub mod rng;
pub mod server;
pub mod service;
pub mod sim;
pub mod telemetry;

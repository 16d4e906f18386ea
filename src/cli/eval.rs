//! `quaygrasp eval`: grasp quality on fresh simulated scenes (CONTRACT.md),
//! through the service's pipeline with the committed depth model.

use crate::batcher::{BatchConfig, Batcher};
use crate::depth::{DepthBackend, OrtBackend, OrtConfig, Provider};
use crate::eval::{self, EvalConfig, Mode};
use crate::service::{Engine, EngineConfig};
use crate::sim::Scenario;
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Which protocol: `bench` (9 objects) or `hold` (cargo classes × arrangements, and bulk).
    #[arg(long, value_enum)]
    scenario: Scenario,
    /// Test scenes (attempts); 135 = 9 × 15 for bench, 375 = 25 × 15 for hold.
    #[arg(long)]
    scenes: usize,
    /// Test seed; the calibration split uses seed + 1000003.
    #[arg(long)]
    seed: u64,
    /// Depth source: rgb (predicted), rgbd (sensor fused with the prediction), depth (sensor).
    #[arg(long, value_enum)]
    mode: Mode,
    /// Output directory for results.json and the pictures.
    #[arg(long)]
    out: PathBuf,
    /// Calibration-split scenes (default: as many as --scenes).
    #[arg(long, default_value_t = 0)]
    calibration_scenes: usize,
    /// Failures shown in failures.png.
    #[arg(long, default_value_t = 10)]
    gallery: usize,
    /// The ONNX depth model.
    #[arg(long, default_value = crate::depth::DEFAULT_MODEL_PATH)]
    model: PathBuf,
    /// ONNX Runtime intra-op threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Execution provider: cpu or cuda.
    #[arg(long, default_value = "cpu")]
    provider: String,
    /// Send each request the stowage plan's unit height (`unit_height_m`: the
    /// tallest unit load in the scene), as a crane system that knows its cargo
    /// would. Off by default: the protocol's figures are without it.
    #[arg(long)]
    unit_height_hint: bool,
    /// Plan without the unit-load catalogue (`[[unit_loads]]`; the service's
    /// default holds the 50 kg sack): stacks of sacks are then gripped by
    /// their whole height, as before the twenty-sixth pass.
    #[arg(long)]
    no_unit_loads: bool,
}

pub fn run(args: EvalArgs) -> Result<()> {
    let provider: Provider = args
        .provider
        .parse()
        .map_err(|e: crate::depth::DepthError| anyhow::anyhow!("{e}"))?;
    let mut c = OrtConfig::new(&args.model);
    c.intra_threads = Some(args.threads);
    c.provider = provider;
    let backend = OrtBackend::new(&c)
        .with_context(|| format!("cannot load the model {}", args.model.display()))?;
    let model = backend.info().clone();
    eprintln!("eval: {}", model.summary());
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let cfg = EvalConfig {
        scenario: args.scenario,
        scenes: args.scenes,
        seed: args.seed,
        mode: args.mode,
        calibration_scenes: args.calibration_scenes,
        gallery: args.gallery,
        unit_height_hint: args.unit_height_hint,
    };
    let results = runtime.block_on(async {
        let batcher = Batcher::start(
            BatchConfig {
                max_batch_size: 4,
                max_queue_delay: Duration::from_millis(2),
                max_queue_size: 64,
            },
            vec![Box::new(backend) as Box<dyn DepthBackend>],
        );
        let engine = Arc::new(Engine::new(
            EngineConfig {
                max_timeout: Duration::from_secs(120),
                unit_loads: if args.no_unit_loads {
                    Arc::from(Vec::new())
                } else {
                    crate::grasp::units::default_unit_loads()
                },
                ..Default::default()
            },
            batcher,
            model,
        ));
        eval::run(engine, &cfg, &args.out).await
    })?;
    let o = &results.overall;
    println!(
        "{} {}: success {}/{} = {:.1} % ({} with no passing pick), pose accuracy {}, ECE {:.3} (raw {:.3}), depth AbsRel {:.3}; {:.0} s -> {}",
        results.scenario,
        results.mode,
        o.successes,
        o.attempts,
        100.0 * o.success_rate,
        o.no_passing_pick,
        o.pose_accuracy
            .map_or("n/a".into(), |p| format!("{:.1} %", 100.0 * p)),
        o.ece,
        o.ece_raw,
        results.depth.abs_rel,
        results.wall_s,
        args.out.join("results.json").display()
    );
    Ok(())
}

//! `cargo run --release -p loadtest -- --target grpc --concurrency 1,2,4,8 --json out.json`
//! (see loadtest/README.md for the measured figures and the commands behind them).
#![forbid(unsafe_code)]

use anyhow::{bail, Context, Result};
use clap::Parser;
use loadtest::cli::{self, Args, Load, Target};
use loadtest::drive::{self, Bounds, Client, Measured};
use loadtest::report::{self, Report, RssReport, RunResult};
use loadtest::{plot, workload};
use quaygrasp::depth::{self, DepthBackend, OrtBackend, OrtConfig};
use std::sync::Arc;
use std::time::Duration;

fn main() -> Result<()> {
    let args = Args::parse();
    if args.target.is_none() && !args.from.is_empty() {
        let out = args
            .plot
            .as_deref()
            .context("--from needs --plot FILE.png")?;
        let series = args
            .from
            .iter()
            .map(|p| {
                let r = Report::read(p)?;
                let name = r.best.label.clone();
                Ok((name, r.runs()))
            })
            .collect::<Result<Vec<_>>>()?;
        plot::draw(
            &series,
            args.label.as_deref().unwrap_or("LATENCY VS THROUGHPUT"),
            out,
        )?;
        eprintln!("wrote {}", out.display());
        return Ok(());
    }
    let runs = cli::plan_runs(&args)?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let results = runtime.block_on(run_all(&args, &runs))?;
    if let Some(path) = &args.json {
        Report::of(&results)
            .context("no run finished")?
            .write(path)?;
    }
    if let Some(path) = &args.csv {
        report::append_csv(path, &results)?;
    }
    if let Some(path) = &args.plot {
        let name = results[0].label.clone();
        plot::draw(&[(name.clone(), results.clone())], &name, path)?;
    }
    Ok(())
}

fn bounds(args: &Args, pid: Option<u32>) -> Bounds {
    Bounds {
        warmup_s: args.warmup,
        duration_s: args.duration,
        window_s: args.window,
        requests: args.requests,
        full: args.full,
        timeout: Duration::from_millis(args.timeout_ms.max(1)),
        max_outstanding: args.max_outstanding.max(1),
        pid,
    }
}

async fn run_all(args: &Args, runs: &[(Load, usize)]) -> Result<Vec<RunResult>> {
    let target = args.target.expect("checked by plan_runs");
    let size = format!("{}x{}", args.size.0, args.size.1);
    let mut results = Vec::new();
    if target == Target::Raw {
        let provider: depth::Provider = args
            .provider
            .parse()
            .map_err(|e: depth::DepthError| anyhow::anyhow!("{e}"))?;
        let config = OrtConfig {
            model_path: args.model.clone(),
            intra_threads: Some(args.intra_threads),
            provider,
            runtime_path: None,
        };
        let mut backends = (0..args.instances)
            .map(|_| {
                OrtBackend::new(&config)
                    .map(|b| Box::new(b) as Box<dyn DepthBackend>)
                    .with_context(|| format!("cannot load {}", args.model.display()))
            })
            .collect::<Result<Vec<_>>>()?;
        let info = backends[0].info().clone();
        eprintln!("raw: {}", info.summary());
        let max_batch = runs.iter().map(|r| r.1).max().unwrap_or(1);
        let frames = workload::frames(max_batch.min(8), args.size, args.seed, cli::Encoding::Rgb8)?;
        let rgbs: Vec<image::RgbImage> = frames
            .iter()
            .map(|f| {
                let im = &f.frame.images;
                image::RgbImage::from_raw(im.width, im.height, im.rgb.clone()).expect("sized")
            })
            .collect();
        for &(_, batch) in runs {
            let inputs: Vec<depth::Frame<'_>> = (0..batch)
                .map(|i| {
                    let f = &frames[i % frames.len()];
                    let floor = f.frame.scene.structure.as_ref().map_or(0.0, |h| h.floor_z);
                    depth::Frame::new(&rgbs[i % rgbs.len()], &f.frame.scene.camera, floor)
                })
                .collect::<Result<_, _>>()?;
            let input = Arc::new(depth::preprocess(&inputs, info.input_size)?);
            let b = bounds(args, Some(std::process::id()));
            let (back, m) = drive::run_raw(backends, input, b).await;
            backends = back;
            let label = args.label.clone().unwrap_or_else(|| {
                format!(
                    "raw {} t{} x{}",
                    info.provider, args.intra_threads, args.instances
                )
            });
            let server = serde_json::json!({
                "model": format!("{} {}", info.name, info.version),
                "input": format!("{}x{}", info.input_size.0, info.input_size.1),
                "execution_provider": info.provider.to_string(),
                "intra_threads": args.intra_threads,
                "instances": args.instances,
                "batch": batch,
            });
            let r = result(
                args,
                target,
                "ort",
                &label,
                Load::Closed(1),
                Some(batch),
                &size,
                m,
                Some(server),
            );
            print_run(&r);
            results.push(r);
        }
        return Ok(results);
    }

    let default_port = if target == Target::Grpc { 50051 } else { 8080 };
    let addr = cli::loopback_addr(
        &args
            .addr
            .clone()
            .unwrap_or_else(|| format!("127.0.0.1:{default_port}")),
    )?;
    eprintln!("rendering {} simulated {size} frames ...", args.frames);
    let frames = workload::frames(args.frames, args.size, args.seed, args.encoding)?;
    let client = match target {
        Target::Grpc => {
            let reqs = frames
                .iter()
                .map(|f| workload::pb_request(f, args.with_depth, args.timeout_ms))
                .collect();
            Client::grpc(addr, args.connections, reqs, args.stream).await?
        }
        Target::Http => {
            let bodies = frames
                .iter()
                .map(|f| workload::json_request(f, args.with_depth, args.timeout_ms))
                .collect();
            Client::http(addr, bodies)?
        }
        Target::Raw => unreachable!("handled above"),
    };
    drop(frames);
    let server = client.server_info().await;
    if server.is_none() {
        bail!(
            "{addr} does not answer as a quaygrasp server ({} model info)",
            target.name()
        );
    }
    let transport = match (target, args.stream) {
        (Target::Grpc, true) => "stream",
        (Target::Grpc, false) => "unary",
        _ => "http",
    };
    let label = args
        .label
        .clone()
        .unwrap_or_else(|| format!("{transport} {size} {}", args.encoding.name()));
    for (i, &(load, _)) in runs.iter().enumerate() {
        if i > 0 {
            // Let the previous run's queue drain so runs do not overlap.
            tokio::time::sleep(Duration::from_secs(1)).await;
        }
        let m =
            drive::run_service(&client, load, bounds(args, args.pid), args.seed + i as u64).await;
        let r = result(
            args,
            target,
            transport,
            &label,
            load,
            None,
            &size,
            m,
            server.clone(),
        );
        print_run(&r);
        results.push(r);
    }
    Ok(results)
}

#[allow(clippy::too_many_arguments)]
fn result(
    args: &Args,
    target: Target,
    transport: &str,
    label: &str,
    load: Load,
    batch: Option<usize>,
    size: &str,
    m: Measured,
    server: Option<serde_json::Value>,
) -> RunResult {
    let (mode, concurrency, rate) = match load {
        Load::Closed(c) => ("closed", Some(c), None),
        Load::Open(r) => ("open", None, Some(r)),
    };
    RunResult {
        label: label.to_string(),
        target: target.name().into(),
        transport: transport.into(),
        mode: mode.into(),
        concurrency,
        rate,
        batch,
        size: size.into(),
        encoding: if target == Target::Raw {
            "tensor".into()
        } else {
            args.encoding.name().into()
        },
        with_depth: args.with_depth && target != Target::Raw,
        requests: m.completed,
        ok: m.summary.ok,
        duration_s: (m.seconds * 1e3).round() / 1e3,
        throughput_rps: (m.summary.throughput * 1e3).round() / 1e3,
        latency_ms: m.summary.latency,
        errors: m.summary.errors,
        stable: m.stable,
        rss_mb: RssReport::of(&m.windows, m.rss_hwm_mb),
        windows: m.windows,
        server_ms: m.summary.server_ms,
        server,
        cpu: m.cpu,
        ended_unix_s: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0),
    }
}

fn print_run(r: &RunResult) {
    let load = match (r.concurrency, r.rate, r.batch) {
        (_, _, Some(b)) => format!("batch {b}"),
        (Some(c), _, _) => format!("concurrency {c}"),
        (_, Some(rate), _) => format!("rate {rate}/s"),
        _ => String::new(),
    };
    let l = &r.latency_ms;
    let rss = r
        .rss_mb
        .map(|m| {
            format!(
                ", rss {:.0}→{:.0} MiB (peak {:.0}, flat {})",
                m.first, m.last, m.peak, m.flat_within_10pct
            )
        })
        .unwrap_or_default();
    println!(
        "{} {load}: {:.2} frames/s over {:.1} s, latency p50 {:.2} p90 {:.2} p99 {:.2} p99.9 {:.2} ms, {} ok, errors {:?}, stable {}{rss}",
        r.label, r.throughput_rps, r.duration_s, l.p50, l.p90, l.p99, l.p999, r.ok, r.errors, r.stable
    );
    if let Some(c) = &r.cpu {
        println!(
            "  cores busy: server {:.2}, loadtest {:.2}, other {:.2} (machine {:.2}){}",
            c.server,
            c.loadtest,
            c.other,
            c.machine,
            if c.other > 0.15 {
                "  WARNING: other work on the machine"
            } else {
                ""
            }
        );
    }
    if let Some(s) = &r.server_ms {
        println!("  server mean ms: {s:?}");
    }
}

//! `quaygrasp serve`: HTTP and gRPC in one process.

use crate::config::{ServeArgs, ServeConfig};
use crate::depth::{DepthBackend, OrtBackend, OrtConfig, Provider};
use anyhow::{Context, Result};
use std::io::Write;

/// Loads `config.instances` ONNX Runtime sessions of the model.
pub fn load_backends(config: &ServeConfig) -> Result<Vec<Box<dyn DepthBackend>>> {
    let provider: Provider = config
        .provider
        .parse()
        .map_err(|e: crate::depth::DepthError| anyhow::anyhow!("{e}"))?;
    (0..config.instances)
        .map(|_| {
            let mut c = OrtConfig::new(&config.model);
            c.intra_threads = Some(config.intra_op_threads);
            c.provider = provider;
            let mut b = OrtBackend::new(&c)
                .with_context(|| format!("cannot load the model {}", config.model.display()))?;
            warm_session(&mut b, config.max_batch_size)?;
            Ok(Box::new(b) as Box<dyn DepthBackend>)
        })
        .collect()
}

/// Runs one session once at every batch size it may get. The service's own warm-up
/// goes through the queue, which picks whichever session is free, so without this a
/// second session would grow its memory arena under load instead of before ready.
fn warm_session(backend: &mut dyn DepthBackend, max_batch_size: usize) -> Result<()> {
    let (w, h) = backend.info().input_size;
    let (w, h) = (w as usize, h as usize);
    for n in 1..=max_batch_size {
        let input = crate::depth::ModelInput {
            rgb: ndarray::Array4::from_elem((n, 3, h, w), 0.4),
            plane_prior: ndarray::Array4::from_elem((n, 1, h, w), 1.0),
            frames: vec![
                crate::depth::FrameMeta {
                    width: w as u32,
                    height: h as u32,
                    h: 10.0,
                };
                n
            ],
        };
        backend
            .run(&input)
            .with_context(|| format!("warming the model up at batch size {n}"))?;
    }
    Ok(())
}

pub fn run(args: ServeArgs) -> Result<()> {
    let config = ServeConfig::resolve(&args)?;
    crate::telemetry::init_logging(config.log_json);
    tracing::info!(config = %serde_json::to_string(&config)?, "effective configuration");
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async {
        let backends = tokio::task::spawn_blocking({
            let config = config.clone();
            move || load_backends(&config)
        })
        .await??;
        let model = backends[0].info().clone();
        tracing::info!(model = %model.summary(), "model loaded");
        // SIGHUP reloads the model from the same paths; SIGTERM drains. Both
        // handlers are in place before the server reports ready: a signal sent
        // the moment it is ready (an orchestrator's, a test's) would otherwise
        // meet the default action and kill the process. A reload runs to its end
        // (a second or two) before a SIGTERM during it is served.
        let mut reload = crate::server::ReloadSignal::new()?;
        let mut shutdown = crate::server::ShutdownSignal::new()?;
        let server = crate::server::start(&config, backends, model).await?;
        // The addresses for whoever started the server (tests bind port 0).
        // A closed stdout (the reader gone, a log pipe that exited) must not
        // kill a serving process, as `println!` would by panicking on EPIPE.
        let mut out = std::io::stdout().lock();
        let printed = writeln!(out, "http listening on {}", server.http_addr)
            .and_then(|()| writeln!(out, "grpc listening on {}", server.grpc_addr))
            .and_then(|()| out.flush());
        drop(out);
        if let Err(e) = printed {
            tracing::warn!(error = %e, "cannot print the listening addresses to stdout");
        }
        loop {
            tokio::select! {
                _ = shutdown.recv() => break,
                _ = reload.recv() => {
                    let config = config.clone();
                    // Errors are logged and counted; the running model stays.
                    let _ = server.reload_with(move || load_backends(&config)).await;
                }
            }
        }
        server.shutdown().await;
        Ok(())
    })
}

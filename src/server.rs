//! Runs HTTP and gRPC in one process over one [`Engine`]: binds both
//! listeners, warms the model before reporting ready, and drains on SIGTERM
//! (readiness and gRPC health flip to not-serving, in-flight requests finish,
//! the wait is bounded). On SIGHUP the model and its calibration are reloaded
//! from the same paths while the running model keeps serving (see
//! [`Server::reload_with`]).

use crate::api::{grpc::GrpcApi, http, pb};
use crate::batcher::{BatchConfig, Batcher};
use crate::config::ServeConfig;
use crate::depth::{DepthBackend, ModelInfo};
use crate::frame::DecodeLimits;
use crate::service::{Engine, EngineConfig};
use crate::telemetry;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::watch;
use tokio::task::JoinHandle;
use tonic_health::ServingStatus;

/// A running server.
pub struct Server {
    pub http_addr: SocketAddr,
    pub grpc_addr: SocketAddr,
    pub engine: Arc<Engine>,
    shutdown: watch::Sender<bool>,
    tasks: Vec<JoinHandle<()>>,
    drain_timeout: Duration,
    health: tonic_health::server::HealthReporter,
    /// Re-read with the model on reload: a calibration is fitted for one model.
    calibration_path: std::path::PathBuf,
}

type PlannerServer = pb::grasp_planner_server::GraspPlannerServer<GrpcApi>;

async fn set_health(health: &tonic_health::server::HealthReporter, serving: bool) {
    let status = if serving {
        ServingStatus::Serving
    } else {
        ServingStatus::NotServing
    };
    health.set_service_status("", status).await;
    health
        .set_service_status(<PlannerServer as tonic::server::NamedService>::NAME, status)
        .await;
}

/// Starts both listeners with `backends` (one model thread each); returns once
/// bound. Readiness turns on after warm-up.
pub async fn start(
    config: &ServeConfig,
    backends: Vec<Box<dyn DepthBackend>>,
    model: ModelInfo,
) -> anyhow::Result<Server> {
    telemetry::prometheus();
    let batcher = Batcher::start(
        BatchConfig {
            max_batch_size: config.max_batch_size,
            max_queue_delay: config.max_queue_delay(),
            max_queue_size: config.max_queue_size,
        },
        backends,
    );
    let engine = Arc::new(Engine::new(
        EngineConfig {
            default_timeout: Duration::from_millis(config.default_timeout_ms),
            max_timeout: Duration::from_millis(config.max_timeout_ms),
            default_max_grasps: 5,
            decode_limits: DecodeLimits {
                max_pixels: (config.max_megapixels * 1e6) as u64,
                max_side: 8192,
            },
            calibration: load_calibration(&config.calibration)?.map(Arc::new),
            unit_loads: config.unit_loads.clone().into(),
        },
        batcher,
        model,
    ));
    let max_bytes = config.max_message_mib * 1024 * 1024;
    let (shutdown, rx) = watch::channel(false);
    let wait = |mut rx: watch::Receiver<bool>| async move {
        let _ = rx.wait_for(|stop| *stop).await;
    };

    let http_listener = tokio::net::TcpListener::bind(config.http_addr).await?;
    let grpc_listener = tokio::net::TcpListener::bind(config.grpc_addr).await?;
    let (http_addr, grpc_addr) = (http_listener.local_addr()?, grpc_listener.local_addr()?);

    let app = http::router(Arc::clone(&engine), max_bytes);
    let http_task = tokio::spawn({
        let rx = rx.clone();
        async move {
            // Replies are small and latency-bound: without TCP_NODELAY each waits on the
            // client's delayed ACK (about 40 ms on Linux).
            let http_listener = axum::serve::ListenerExt::tap_io(http_listener, |tcp| {
                if let Err(e) = tcp.set_nodelay(true) {
                    tracing::warn!(error = %e, "TCP_NODELAY not set");
                }
            });
            if let Err(e) = axum::serve(http_listener, app)
                .with_graceful_shutdown(wait(rx))
                .await
            {
                tracing::error!(error = %e, "http server failed");
            }
        }
    });

    let (health, health_service) = tonic_health::server::health_reporter();
    set_health(&health, false).await;
    let reflection = || {
        tonic_reflection::server::Builder::configure()
            .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
            .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
    };
    // Both reflection versions: grpcurl before 1.9 (and many tools) only speak v1alpha.
    let reflection_v1alpha = reflection().build_v1alpha()?;
    let reflection = reflection().build_v1()?;
    let planner = PlannerServer::new(GrpcApi {
        engine: Arc::clone(&engine),
    })
    .max_decoding_message_size(max_bytes)
    .max_encoding_message_size(max_bytes);
    let grpc_task = tokio::spawn({
        let rx = rx.clone();
        async move {
            // tonic's own nodelay setting does not reach a listener it is handed.
            let incoming =
                tonic::transport::server::TcpIncoming::from(grpc_listener).with_nodelay(Some(true));
            let r = tonic::transport::Server::builder()
                .add_service(health_service)
                .add_service(reflection)
                .add_service(reflection_v1alpha)
                .add_service(planner)
                .serve_with_incoming_shutdown(incoming, wait(rx))
                .await;
            if let Err(e) = r {
                tracing::error!(error = %e, "grpc server failed");
            }
        }
    });

    // Warm up, then keep readiness and gRPC health in step with the engine.
    let health_task = tokio::spawn({
        let engine = Arc::clone(&engine);
        let health = health.clone();
        let mut rx = rx.clone();
        async move {
            match engine.warm_up().await {
                Ok(()) => tracing::info!("warm-up done; ready"),
                Err(e) => tracing::error!(error = %e, "warm-up failed; staying not ready"),
            }
            let mut last = None;
            loop {
                let ready = engine.ready();
                if last != Some(ready) {
                    set_health(&health, ready).await;
                    telemetry::ready(ready);
                    last = Some(ready);
                }
                tokio::select! {
                    _ = tokio::time::sleep(Duration::from_millis(250)) => {}
                    _ = rx.wait_for(|stop| *stop) => break,
                }
            }
        }
    });
    tracing::info!(%http_addr, %grpc_addr, "listening");
    Ok(Server {
        http_addr,
        grpc_addr,
        engine,
        shutdown,
        tasks: vec![http_task, grpc_task, health_task],
        drain_timeout: Duration::from_secs(config.drain_timeout_s),
        health,
        calibration_path: config.calibration.clone(),
    })
}

impl Server {
    /// Loads new backends with `load` (off the async threads; it should warm
    /// them, as `cli::serve::load_backends` does) and the calibration file,
    /// then swaps both in. The running model serves throughout and stays in
    /// force if anything fails: a missing or broken file, a model of another
    /// input size. Readiness never drops.
    pub async fn reload_with<F>(&self, load: F) -> anyhow::Result<Arc<ModelInfo>>
    where
        F: FnOnce() -> anyhow::Result<Vec<Box<dyn DepthBackend>>> + Send + 'static,
    {
        let path = self.calibration_path.clone();
        let result = async {
            let (backends, calibration) = tokio::task::spawn_blocking(move || {
                anyhow::Ok((load()?, load_calibration(&path)?.map(Arc::new)))
            })
            .await??;
            self.engine
                .reload(backends, calibration)
                .map_err(anyhow::Error::msg)
        }
        .await;
        telemetry::model_reload(result.is_ok());
        match &result {
            Ok(m) => tracing::info!(model = %m.summary(), "model reloaded"),
            Err(e) => {
                tracing::error!(error = %format!("{e:#}"), "model reload failed; the running model stays")
            }
        }
        result
    }

    /// Drains: not ready, no new plans, in-flight ones finish, bounded by the drain timeout.
    pub async fn shutdown(self) {
        tracing::info!(in_flight = self.engine.in_flight(), "draining");
        self.engine.start_drain();
        set_health(&self.health, false).await;
        let deadline = tokio::time::Instant::now() + self.drain_timeout;
        while self.engine.in_flight() > 0 && tokio::time::Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        let _ = self.shutdown.send(true);
        // Open streams and health watches hold tonic's shutdown: bound the wait.
        let joined = tokio::time::timeout_at(
            deadline.max(tokio::time::Instant::now() + Duration::from_millis(200)),
            async {
                for t in self.tasks {
                    let _ = t.await;
                }
            },
        )
        .await;
        match joined {
            Ok(()) => tracing::info!("drained"),
            Err(_) => tracing::warn!(left = self.engine.in_flight(), "drain timed out; closing"),
        }
    }
}

/// Yields once per SIGHUP (never on platforms without it).
pub struct ReloadSignal {
    #[cfg(unix)]
    hangup: tokio::signal::unix::Signal,
}

impl ReloadSignal {
    pub fn new() -> std::io::Result<Self> {
        Ok(Self {
            #[cfg(unix)]
            hangup: tokio::signal::unix::signal(tokio::signal::unix::SignalKind::hangup())?,
        })
    }

    pub async fn recv(&mut self) {
        // A closed signal stream (the runtime shutting down) must not read
        // as an endless run of SIGHUPs.
        #[cfg(unix)]
        if self.hangup.recv().await.is_some() {
            return;
        }
        std::future::pending::<()>().await
    }
}

/// Yields on SIGTERM or Ctrl-C. The handlers are installed by [`ShutdownSignal::new`],
/// not on first wait: a signal that arrives between readiness and the first
/// wait must drain the server, not kill it with the default action.
pub struct ShutdownSignal {
    #[cfg(unix)]
    term: tokio::signal::unix::Signal,
    #[cfg(unix)]
    interrupt: tokio::signal::unix::Signal,
}

impl ShutdownSignal {
    pub fn new() -> std::io::Result<Self> {
        #[cfg(unix)]
        {
            use tokio::signal::unix::{signal, SignalKind};
            Ok(Self {
                term: signal(SignalKind::terminate())?,
                interrupt: signal(SignalKind::interrupt())?,
            })
        }
        #[cfg(not(unix))]
        Ok(Self {})
    }

    pub async fn recv(&mut self) {
        #[cfg(unix)]
        tokio::select! {
            _ = self.term.recv() => {}
            _ = self.interrupt.recv() => {}
        }
        #[cfg(not(unix))]
        let _ = tokio::signal::ctrl_c().await;
    }
}

/// The confidence calibration, if its file exists; a file that exists but does not
/// parse is a configuration error.
fn load_calibration(
    path: &std::path::Path,
) -> anyhow::Result<Option<crate::eval::calibrate::CalibrationSet>> {
    if !path.exists() {
        tracing::warn!(path = %path.display(), "no confidence calibration: grasps carry the planner's raw scores");
        return Ok(None);
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| anyhow::anyhow!("calibration {}: {e}", path.display()))?;
    let set: crate::eval::calibrate::CalibrationSet = serde_json::from_str(&text)
        .map_err(|e| anyhow::anyhow!("calibration {}: {e}", path.display()))?;
    tracing::info!(path = %path.display(), maps = ?set.maps.keys().collect::<Vec<_>>(), "confidence calibration loaded");
    Ok(Some(set))
}

//! The plan pipeline shared by gRPC, HTTP and `quaygrasp plan`: validate and
//! decode, batch into the depth model, fuse with sensor depth, reconstruct and
//! plan. Protocol-neutral and free of network I/O; the api module adapts it.

pub mod request;

use crate::batcher::{Batcher, PreparedFrame};
use crate::camera::CameraModel;
use crate::depth::{self, fusion, ModelInfo};
use crate::error::ServiceError;
use crate::eval::calibrate::CalibrationSet;
use crate::frame::{DecodeLimits, DepthFrame};
use crate::grasp::{self, DepthImage, Grasp, GripperSpec, Workspace};
use crate::telemetry;
pub use request::{RawCamera, RawPlanRequest};
use serde::Serialize;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, RwLock};
use std::time::Duration;
use tokio::time::Instant;

/// Where the depth the plan stands on came from (CONTRACT.md `depth_source`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DepthSource {
    Predicted,
    Sensor,
    Fused,
}

impl DepthSource {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Predicted => "predicted",
            Self::Sensor => "sensor",
            Self::Fused => "fused",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelVersion {
    pub name: String,
    pub version: String,
}

impl ModelVersion {
    pub fn of(model: &ModelInfo) -> Self {
        Self {
            name: model.name.clone(),
            version: model.version.clone(),
        }
    }
}

/// Milliseconds per stage (CONTRACT.md `timings_ms`).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Timings {
    pub decode: f64,
    pub queue: f64,
    pub infer: f64,
    pub reconstruct: f64,
    pub plan: f64,
    pub total: f64,
}

/// The plan (CONTRACT.md "The plan").
#[derive(Debug, Clone, Serialize)]
pub struct PlanResponse {
    pub frame_id: String,
    pub grasps: Vec<Grasp>,
    pub depth_source: DepthSource,
    pub model: ModelVersion,
    pub timings_ms: Timings,
    /// Every pose is in this frame: the crane's world frame.
    pub frame: &'static str,
    /// How the prediction was aligned to the sensor, when fused.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub alignment: Option<AlignmentReport>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AlignmentReport {
    pub scale: f64,
    pub shift: f64,
    pub inlier_share: f64,
    /// Median relative misfit of the aligned prediction on the measured pixels.
    pub residual: f64,
    /// False when the misfit exceeded [`fusion::MAX_FILL_RESIDUAL`]: the holes
    /// stayed unknown and `depth_source` says `sensor`.
    pub filled_holes: bool,
}

/// Server-side limits and defaults for plan requests.
#[derive(Debug, Clone, Serialize)]
pub struct EngineConfig {
    /// Used when a request sets no timeout.
    pub default_timeout: Duration,
    /// Caps any timeout a request or gRPC deadline asks for.
    pub max_timeout: Duration,
    /// Grasps returned when a request does not say.
    pub default_max_grasps: usize,
    #[serde(skip)]
    pub decode_limits: DecodeLimits,
    /// Maps the planner's raw scores to success probabilities; None keeps them raw.
    /// The engine starts with this one; a reload replaces it.
    #[serde(skip)]
    pub calibration: Option<Arc<CalibrationSet>>,
    /// Unit loads the planner knows by their footprint (`[[unit_loads]]`).
    #[serde(skip)]
    pub unit_loads: Arc<[grasp::units::UnitLoad]>,
}

impl Default for EngineConfig {
    fn default() -> Self {
        Self {
            default_timeout: Duration::from_secs(2),
            max_timeout: Duration::from_secs(10),
            default_max_grasps: 5,
            decode_limits: DecodeLimits::default(),
            calibration: None,
            unit_loads: grasp::units::default_unit_loads(),
        }
    }
}

/// The pipeline with its model queue; shared by every listener.
pub struct Engine {
    pub config: EngineConfig,
    batcher: Batcher,
    /// The model new requests are prepared for; a reload replaces it (replies
    /// name the model that actually ran them).
    model: RwLock<Arc<ModelInfo>>,
    /// The confidence calibration in force; a reload replaces it with the model.
    calibration: RwLock<Option<Arc<CalibrationSet>>>,
    /// Set on SIGTERM: new requests are refused, running ones finish.
    draining: AtomicBool,
    /// Set once warm-up has run.
    warmed: AtomicBool,
    /// Requests inside `plan`, for a bounded drain.
    in_flight: AtomicUsize,
    /// Structure priors of recent (workspace, camera) pairs: tracing one costs more
    /// than the rest of a frame's preprocessing.
    priors: Arc<depth::PriorCache>,
}

/// Structure priors kept: a few cameras over a few holds (300 KiB each at 320×240).
const PRIOR_CACHE_ENTRIES: usize = 16;

/// Counts a request in flight for as long as it lives.
struct InFlight<'a>(&'a AtomicUsize);

impl Drop for InFlight<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::AcqRel);
    }
}

/// What validation yields: everything decoded and checked.
pub struct Decoded {
    pub frame_id: String,
    pub rgb: Option<image::RgbImage>,
    pub sensor: Option<DepthFrame>,
    pub camera: CameraModel,
    pub gripper: GripperSpec,
    pub workspace: Option<Workspace>,
    pub floor_z: f64,
    pub max_grasps: usize,
    /// Height of one unit load, from the request's stowage-plan hint.
    pub unit_height: Option<f64>,
    /// Unit loads known by their footprint, for stacks the request gives no
    /// unit height for: the server's catalogue (validation sets the default).
    pub unit_loads: Arc<[grasp::units::UnitLoad]>,
}

fn ms(d: Duration) -> f64 {
    (d.as_secs_f64() * 1e6).round() / 1e3
}

async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<T, ServiceError> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| ServiceError::Internal(format!("worker failed: {e}")))
}

impl Engine {
    pub fn new(config: EngineConfig, batcher: Batcher, model: ModelInfo) -> Self {
        let calibration = RwLock::new(config.calibration.clone());
        Self {
            config,
            batcher,
            model: RwLock::new(Arc::new(model)),
            calibration,
            draining: AtomicBool::new(false),
            priors: Arc::new(depth::PriorCache::new(PRIOR_CACHE_ENTRIES)),
            warmed: AtomicBool::new(false),
            in_flight: AtomicUsize::new(0),
        }
    }

    /// The model in force (the last one loaded or reloaded).
    pub fn model(&self) -> Arc<ModelInfo> {
        Arc::clone(&self.model.read().unwrap_or_else(|e| e.into_inner()))
    }

    /// The confidence calibration in force.
    pub fn calibration(&self) -> Option<Arc<CalibrationSet>> {
        self.calibration
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// Swaps in `backends` (one per model thread, loaded and warmed) and the
    /// calibration fitted for them. The new model must take the same input size
    /// and prior as the running one: requests already queued were prepared for
    /// it. Requests in flight finish; each reply names the model that ran it.
    pub fn reload(
        &self,
        backends: Vec<Box<dyn depth::DepthBackend>>,
        calibration: Option<Arc<CalibrationSet>>,
    ) -> Result<Arc<ModelInfo>, String> {
        let new = backends
            .first()
            .map(|b| Arc::new(b.info().clone()))
            .ok_or("no backend loaded")?;
        let old = self.model();
        if new.input_size != old.input_size {
            return Err(format!(
                "the new model takes {}x{}, the running one {}x{}; restart to change the input size",
                new.input_size.0, new.input_size.1, old.input_size.0, old.input_size.1
            ));
        }
        if new.structure_prior != old.structure_prior {
            return Err(
                "the new model differs in its prior input (structure vs plane); restart to change it"
                    .into(),
            );
        }
        self.batcher.stage_backends(backends)?;
        *self.model.write().unwrap_or_else(|e| e.into_inner()) = Arc::clone(&new);
        *self.calibration.write().unwrap_or_else(|e| e.into_inner()) = calibration;
        Ok(new)
    }

    pub fn batcher(&self) -> &Batcher {
        &self.batcher
    }

    pub fn model_version(&self) -> ModelVersion {
        ModelVersion::of(&self.model())
    }

    /// Ready: warmed up, the model healthy, not draining.
    pub fn ready(&self) -> bool {
        self.warmed.load(Ordering::Acquire)
            && !self.draining.load(Ordering::Acquire)
            && self.batcher.healthy()
    }

    pub fn start_drain(&self) {
        self.draining.store(true, Ordering::Release);
        telemetry::ready(false);
    }

    pub fn draining(&self) -> bool {
        self.draining.load(Ordering::Acquire)
    }

    pub fn in_flight(&self) -> usize {
        self.in_flight.load(Ordering::Acquire)
    }

    /// Runs the model once at every batch size up to the limit, so the first real
    /// requests meet warm caches and allocated arenas.
    pub async fn warm_up(&self) -> Result<(), ServiceError> {
        let input_size = self.model().input_size;
        let (w, h) = input_size;
        let rgb = image::RgbImage::from_pixel(w, h, image::Rgb([110, 100, 90]));
        let camera = CameraModel {
            width: w,
            height: h,
            fx: w as f64,
            fy: w as f64,
            cx: (w as f64 - 1.0) / 2.0,
            cy: (h as f64 - 1.0) / 2.0,
            camera_to_world: crate::camera::RigidTransform {
                rotation: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
                translation: [0.0, 0.0, 15.0],
            },
        };
        let deadline = Instant::now() + Duration::from_secs(120);
        for n in 1..=self.batcher.config().max_batch_size {
            // Submitted together so the batcher forms a batch of n.
            let mut jobs = Vec::with_capacity(n);
            for _ in 0..n {
                let frame = prepare(&rgb, &camera, 0.0, None, input_size)?;
                let batcher = self.batcher.clone();
                jobs.push(tokio::spawn(
                    async move { batcher.infer(frame, deadline).await },
                ));
            }
            for job in jobs {
                job.await
                    .map_err(|e| ServiceError::Internal(format!("warm-up task failed: {e}")))??;
            }
        }
        self.warmed.store(true, Ordering::Release);
        telemetry::ready(self.ready());
        Ok(())
    }

    /// The deadline for a request: its own timeout (or the transport's), else the
    /// default, never past the server's cap.
    pub fn deadline(&self, start: Instant, requested: Option<Duration>) -> Instant {
        let t = requested
            .filter(|d| !d.is_zero())
            .unwrap_or(self.config.default_timeout)
            .min(self.config.max_timeout);
        start + t
    }

    /// Plans one request. `deadline` already includes the transport's deadline.
    pub async fn plan(
        self: &Arc<Self>,
        raw: RawPlanRequest,
        deadline: Instant,
    ) -> Result<PlanResponse, ServiceError> {
        self.plan_with_depth(raw, deadline)
            .await
            .map(|(plan, _)| plan)
    }

    /// [`Engine::plan`], also returning the depth the plan was made from (the
    /// evaluation scores it against ground truth).
    pub async fn plan_with_depth(
        self: &Arc<Self>,
        raw: RawPlanRequest,
        deadline: Instant,
    ) -> Result<(PlanResponse, DepthImage), ServiceError> {
        let start = Instant::now();
        self.in_flight.fetch_add(1, Ordering::AcqRel);
        let _guard = InFlight(&self.in_flight);
        if self.draining() {
            return Err(ServiceError::Unavailable("draining for shutdown".into()));
        }
        match tokio::time::timeout_at(deadline, self.run(raw, deadline, start)).await {
            Ok(r) => r,
            Err(_) => Err(ServiceError::DeadlineExceeded {
                elapsed_ms: start.elapsed().as_millis() as u64,
            }),
        }
    }

    async fn run(
        self: &Arc<Self>,
        raw: RawPlanRequest,
        deadline: Instant,
        start: Instant,
    ) -> Result<(PlanResponse, DepthImage), ServiceError> {
        let limits = self.config.decode_limits;
        let default_grasps = self.config.default_max_grasps;
        let (input_size, structure_prior) = {
            let m = self.model();
            (m.input_size, m.structure_prior)
        };
        let priors = self.priors.clone();
        let unit_loads = self.config.unit_loads.clone();
        let (decoded, prepared) = blocking(move || {
            let d = Decoded {
                unit_loads,
                ..request::validate(raw, &limits, default_grasps)?
            };
            let prepared = match &d.rgb {
                Some(rgb) => {
                    // The empty hold as the model's prior, when the request describes it
                    // and the model was trained for it.
                    let traced = d.workspace.as_ref().filter(|_| structure_prior).map(|ws| {
                        let k = d.camera.intrinsics().rescaled(rgb.dimensions(), input_size);
                        let (map, outcome) =
                            priors.get_or_trace(ws, &k, &d.camera.camera_to_world, input_size);
                        telemetry::prior_cache(outcome);
                        (ws.tank_top_z(), map)
                    });
                    let traced = traced.as_ref().map(|(z, map)| (*z, &map[..]));
                    Some(prepare(rgb, &d.camera, d.floor_z, traced, input_size)?)
                }
                None => None,
            };
            Ok::<_, ServiceError>((d, prepared))
        })
        .await??;
        let mut timings = Timings {
            decode: ms(start.elapsed()),
            ..Default::default()
        };
        telemetry::stage("decode", start.elapsed());
        // A sensor-only plan names the model in force; a predicted one, the model that ran.
        let mut model = None;
        let predicted = match prepared {
            Some(frame) => {
                let inferred = self.batcher.infer(frame, deadline).await?;
                timings.queue = ms(inferred.queue_time);
                timings.infer = ms(inferred.infer_time);
                telemetry::stage("queue", inferred.queue_time);
                model = Some(ModelVersion::of(&inferred.model));
                Some(inferred.depth)
            }
            None => None,
        };
        let with_workspace = decoded.workspace.is_some();
        let mut planned = blocking(move || reconstruct_and_plan(decoded, predicted)).await??;
        if let Some(calibration) = self.calibration() {
            let key = CalibrationSet::key(with_workspace, planned.source.as_str());
            for g in &mut planned.grasps {
                g.confidence = calibration.apply(&key, g.confidence);
            }
        }
        timings.reconstruct = planned.reconstruct_ms;
        timings.plan = planned.plan_ms;
        telemetry::stage(
            "reconstruct",
            Duration::from_secs_f64(planned.reconstruct_ms / 1e3),
        );
        telemetry::stage("plan", Duration::from_secs_f64(planned.plan_ms / 1e3));
        timings.total = ms(start.elapsed());
        telemetry::grasps(planned.grasps.iter().map(|g| g.confidence));
        let response = PlanResponse {
            frame_id: planned.frame_id,
            grasps: planned.grasps,
            depth_source: planned.source,
            model: model.unwrap_or_else(|| self.model_version()),
            timings_ms: timings,
            frame: "world",
            alignment: planned.alignment,
        };
        Ok((response, planned.depth))
    }
}

/// A plan before the response is assembled.
pub struct Planned {
    pub frame_id: String,
    pub grasps: Vec<Grasp>,
    pub source: DepthSource,
    pub alignment: Option<AlignmentReport>,
    pub reconstruct_ms: f64,
    pub plan_ms: f64,
    /// The depth the plan was made from, at the frame's resolution.
    pub depth: DepthImage,
    /// What the planner saw and rejected, for logs and tests.
    pub diagnostics: grasp::PlanDiagnostics,
}

/// Preprocesses one RGB frame for the model: the structure prior of a known hold
/// (`traced`: its tank top's z and the prior at model resolution), or the plane prior
/// of the reference plane at `floor_z`.
pub fn prepare(
    rgb: &image::RgbImage,
    camera: &CameraModel,
    floor_z: f64,
    traced: Option<(f64, &[f32])>,
    input_size: (u32, u32),
) -> Result<PreparedFrame, ServiceError> {
    let mut frame = depth::Frame::new(rgb, camera, floor_z)?;
    if let Some((tank_top_z, map)) = traced {
        frame = frame.with_traced_prior(tank_top_z, map);
    }
    let input = depth::preprocess(&[frame], input_size)?;
    Ok(PreparedFrame::from_input(input))
}

/// Chooses the depth (fusing sensor and prediction when both exist) and plans.
pub fn reconstruct_and_plan(
    d: Decoded,
    predicted: Option<depth::DepthMap>,
) -> Result<Planned, ServiceError> {
    let t0 = std::time::Instant::now();
    let (w, h) = (d.camera.width, d.camera.height);
    // Before fusing: the speckled holes are filled from the sensor's own returns,
    // which the prediction would otherwise fill at its own height.
    let sensor = d.sensor.map(|mut s| {
        fusion::fill_speckled_holes(&mut s.data, w as usize, h as usize);
        s
    });
    let (data, measured, source, alignment) = match (sensor, predicted) {
        (Some(s), Some(p)) => {
            let f = fusion::fuse(&s.data, &p.data, w, h);
            let a = AlignmentReport {
                scale: f.alignment.scale,
                shift: f.alignment.shift,
                inlier_share: f.alignment.inlier_share,
                residual: f.alignment.residual,
                filled_holes: f.filled(),
            };
            telemetry::fusion(f.filled());
            let source = if f.filled() {
                DepthSource::Fused
            } else {
                tracing::debug!(
                    residual = f.alignment.residual,
                    "the prediction disagrees with the sensor: its holes stay unknown"
                );
                DepthSource::Sensor
            };
            (f.depth, Some(f.measured), source, Some(a))
        }
        (Some(s), None) => {
            let measured = s.data.iter().map(|&z| z > 0.0).collect();
            (s.data, Some(measured), DepthSource::Sensor, None)
        }
        (None, Some(mut p)) => {
            // Without a sensor the image sharpens the prediction on a plane-dominated view.
            if let Some(rgb) = &d.rgb {
                // A hold's loads may be darker than its tank top; on a bench
                // (no workspace) only shadows are.
                let dark_loads = d.workspace.is_some();
                let refined = depth::refine::refine_on_plane(
                    rgb,
                    &mut p.data,
                    &d.camera,
                    d.floor_z,
                    dark_loads,
                );
                tracing::debug!(?refined, "prediction refined on the reference plane");
            }
            (p.data, None, DepthSource::Predicted, None)
        }
        (None, None) => {
            return Err(ServiceError::invalid(
                "rgb",
                "a request needs rgb, depth or both",
            ))
        }
    };
    let depth = DepthImage {
        width: w,
        height: h,
        data,
    };
    let reconstruct_ms = ms(t0.elapsed());
    let t1 = std::time::Instant::now();
    let out = grasp::plan(&grasp::PlanRequest {
        depth: &depth,
        camera: &d.camera,
        gripper: &d.gripper,
        workspace: d.workspace.as_ref(),
        floor_z: d.floor_z,
        max_grasps: d.max_grasps,
        sensor_valid: measured.as_deref(),
        prediction_only: source == DepthSource::Predicted,
        unit_height: d.unit_height,
        rgb: d.rgb.as_ref(),
        unit_loads: &d.unit_loads,
    });
    telemetry::plan_outcome(out.grasps.len(), out.diagnostics.last_resort);
    // Why a frame got few or no grasps: the candidates rejected, by reason.
    tracing::debug!(
        frame_id = %d.frame_id,
        grasps = out.grasps.len(),
        diagnostics = ?out.diagnostics,
        "planned"
    );
    Ok(Planned {
        frame_id: d.frame_id,
        grasps: out.grasps,
        source,
        alignment,
        reconstruct_ms,
        plan_ms: ms(t1.elapsed()),
        depth,
        diagnostics: out.diagnostics,
    })
}

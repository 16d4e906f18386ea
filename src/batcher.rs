//! Dynamic batching into the depth model (Triton's semantics, TEI's mechanics).
//!
//! One task owns the queue: it takes the oldest request, waits at most
//! `max_queue_delay` (from that request's arrival) for more, up to
//! `max_batch_size`, and hands the batch to a model thread. The hand-off channel
//! holds one batch, so the next batch is formed while the model runs. Requests
//! whose client has gone, or whose deadline has passed, are dropped before
//! inference, both when the batch forms and again just before it runs.
//! `max_queue_size` bounds the requests waiting; past it `submit` fails at once.
//!
//! The model thread does nothing but stack and run: a lone frame's tensors are moved
//! into the batch, not copied, and each request turns its own slice of the shared
//! output into metric depth on its own task (a blocking one when the frame must be
//! resampled), so post-processing overlaps the next model execution.
//!
//! A reload stages new backends, already loaded and warmed; each model thread
//! swaps its own in before its next batch, so a batch always runs whole on one
//! model and every reply names the model that produced its depth.

use crate::depth::{self, DepthBackend, DepthError, DepthMap, FrameMeta, ModelInfo, ModelInput};
use crate::error::ServiceError;
use crate::telemetry;
use ndarray::{Array4, Axis, Slice};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::{mpsc, oneshot};
use tokio::time::Instant;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct BatchConfig {
    /// Most frames per model execution.
    pub max_batch_size: usize,
    /// Longest a request waits for company before its batch runs anyway.
    pub max_queue_delay: Duration,
    /// Most requests waiting for the model; more are refused at once.
    pub max_queue_size: usize,
}

/// One frame's model input, prepared before queueing so the model thread only stacks.
#[derive(Debug, Clone)]
pub struct PreparedFrame {
    /// `[3, H, W]` RGB at model resolution, u8/255.
    pub rgb: Vec<f32>,
    /// `[1, H, W]` plane prior at model resolution.
    pub plane_prior: Vec<f32>,
    /// Model resolution (width, height) the tensors were made for.
    pub size: (u32, u32),
    /// What postprocessing needs to return metric depth at the frame's resolution.
    pub meta: FrameMeta,
}

impl PreparedFrame {
    /// Splits a one-frame [`ModelInput`] into its parts.
    pub fn from_input(input: ModelInput) -> Self {
        let size = input.size();
        let meta = input.frames[0];
        Self {
            rgb: input.rgb.into_raw_vec_and_offset().0,
            plane_prior: input.plane_prior.into_raw_vec_and_offset().0,
            size,
            meta,
        }
    }
}

/// What a request gets back from the model.
#[derive(Debug, Clone)]
pub struct Inferred {
    /// Metric depth at the frame's own resolution.
    pub depth: DepthMap,
    /// From submission to the start of its model execution.
    pub queue_time: Duration,
    /// The model execution's wall time (shared by the batch).
    pub infer_time: Duration,
    /// Frames in that execution.
    pub batch_size: usize,
    /// The model that ran it (a reload may have swapped models since).
    pub model: Arc<ModelInfo>,
}

/// One frame's share of a model execution, before post-processing.
struct Executed {
    /// The whole batch's `depth_norm`, `[N,1,H,W]`, shared by the batch's requests.
    output: Arc<Array4<f32>>,
    /// This frame's index in the batch.
    index: usize,
    /// What post-processing needs (size to resample to, h).
    meta: FrameMeta,
    /// From submission to the start of its model execution.
    queue_time: Duration,
    /// The model execution's wall time.
    infer_time: Duration,
    /// Frames in that execution.
    batch_size: usize,
    /// The model that ran it.
    model: Arc<ModelInfo>,
}

impl Executed {
    /// Metric depth at the frame's own resolution from its slice of the output, through
    /// the same [`depth::postprocess`] the CLI uses, on a one-frame batch description
    /// (zero channels: postprocess reads only the size and the frame metadata).
    fn postprocess(self) -> Result<Inferred, ServiceError> {
        let (_, _, h, w) = self.output.dim();
        let one = ModelInput {
            rgb: Array4::zeros((1, 0, h, w)),
            plane_prior: Array4::zeros((1, 0, h, w)),
            frames: vec![self.meta],
        };
        let range = Slice::from(self.index..self.index + 1);
        let mut maps = depth::postprocess(&one, self.output.slice_axis(Axis(0), range))?;
        let depth = maps.pop().ok_or_else(|| {
            ServiceError::from(DepthError::InvalidBatch(
                "postprocess returned no map".into(),
            ))
        })?;
        Ok(Inferred {
            depth,
            queue_time: self.queue_time,
            infer_time: self.infer_time,
            batch_size: self.batch_size,
            model: self.model,
        })
    }

    /// Whether post-processing resamples (a frame larger or smaller than the model's input).
    fn resamples(&self) -> bool {
        let (_, _, h, w) = self.output.dim();
        (self.meta.width as usize, self.meta.height as usize) != (w, h)
    }
}

struct Job {
    frame: PreparedFrame,
    deadline: Instant,
    enqueued: Instant,
    reply: oneshot::Sender<Result<Executed, ServiceError>>,
}

/// State shared by the queue task, the model threads and submitters.
struct Shared {
    /// Requests submitted and not yet run or dropped; bounded by `max_queue_size`.
    queued: AtomicUsize,
    /// Smoothed model time per batch, µs, for Retry-After hints.
    batch_time_us: AtomicU64,
    /// False after a model failure, until a batch succeeds again.
    healthy: AtomicBool,
    /// Model executions and frames inferred, for the batching ratio.
    executions: AtomicU64,
    inferred: AtomicU64,
    /// Backends a reload staged, one slot per model thread; each thread takes
    /// its own before its next batch.
    staged: Mutex<Vec<Option<Box<dyn DepthBackend>>>>,
}

/// Handle to the batcher; cheap to clone.
#[derive(Clone)]
pub struct Batcher {
    tx: mpsc::UnboundedSender<Job>,
    shared: Arc<Shared>,
    config: BatchConfig,
}

impl Batcher {
    /// Starts the queue task on the current runtime and one OS thread per backend.
    pub fn start(config: BatchConfig, backends: Vec<Box<dyn DepthBackend>>) -> Self {
        assert!(config.max_batch_size >= 1 && config.max_queue_size >= 1 && !backends.is_empty());
        let shared = Arc::new(Shared {
            queued: AtomicUsize::new(0),
            batch_time_us: AtomicU64::new(20_000),
            healthy: AtomicBool::new(true),
            executions: AtomicU64::new(0),
            inferred: AtomicU64::new(0),
            staged: Mutex::new((0..backends.len()).map(|_| None).collect()),
        });
        let (tx, rx) = mpsc::unbounded_channel();
        // Capacity one: a single batch waits, already formed, while the model runs.
        let (work_tx, work_rx) = mpsc::channel::<Vec<Job>>(1);
        let work_rx = Arc::new(Mutex::new(work_rx));
        let runtime = tokio::runtime::Handle::current();
        for (i, backend) in backends.into_iter().enumerate() {
            let work_rx = Arc::clone(&work_rx);
            let shared = Arc::clone(&shared);
            let runtime = runtime.clone();
            std::thread::Builder::new()
                .name(format!("quaygrasp-model-{i}"))
                .spawn(move || {
                    // The runtime's clock, so deadlines read the same time as the queue task.
                    let _clock = runtime.enter();
                    model_thread(i, backend, &work_rx, &shared)
                })
                .expect("spawn model thread");
        }
        tokio::spawn(queue_task(config, rx, work_tx, Arc::clone(&shared)));
        Self { tx, shared, config }
    }

    pub fn config(&self) -> BatchConfig {
        self.config
    }

    /// Stages one replacement backend per model thread. Each thread swaps its
    /// own in before its next batch (a batch already running finishes on the
    /// old model); a second reload before then replaces the staged one.
    pub fn stage_backends(&self, backends: Vec<Box<dyn DepthBackend>>) -> Result<(), String> {
        let mut staged = self
            .shared
            .staged
            .lock()
            .map_err(|_| "a model thread panicked".to_string())?;
        if backends.len() != staged.len() {
            return Err(format!(
                "{} backends for {} model threads",
                backends.len(),
                staged.len()
            ));
        }
        for (slot, b) in staged.iter_mut().zip(backends) {
            *slot = Some(b);
        }
        Ok(())
    }

    /// Requests waiting or about to run.
    pub fn queued(&self) -> usize {
        self.shared.queued.load(Ordering::Relaxed)
    }

    pub fn healthy(&self) -> bool {
        self.shared.healthy.load(Ordering::Relaxed)
    }

    /// (model executions, frames inferred) since start.
    pub fn counts(&self) -> (u64, u64) {
        (
            self.shared.executions.load(Ordering::Relaxed),
            self.shared.inferred.load(Ordering::Relaxed),
        )
    }

    /// Queues a frame and waits for its depth, or for its deadline.
    pub async fn infer(
        &self,
        frame: PreparedFrame,
        deadline: Instant,
    ) -> Result<Inferred, ServiceError> {
        let enqueued = Instant::now();
        if enqueued >= deadline {
            return Err(ServiceError::DeadlineExceeded { elapsed_ms: 0 });
        }
        let before = self.shared.queued.fetch_add(1, Ordering::AcqRel);
        if before >= self.config.max_queue_size {
            self.shared.queued.fetch_sub(1, Ordering::AcqRel);
            let per_batch = self.shared.batch_time_us.load(Ordering::Relaxed);
            let batches = before.div_ceil(self.config.max_batch_size) as u64;
            return Err(ServiceError::QueueFull {
                queued: before,
                retry_after_ms: (per_batch * batches).div_ceil(1000).max(1),
            });
        }
        telemetry::queue_depth(before + 1);
        let (reply, rx) = oneshot::channel();
        if self
            .tx
            .send(Job {
                frame,
                deadline,
                enqueued,
                reply,
            })
            .is_err()
        {
            self.shared.queued.fetch_sub(1, Ordering::AcqRel);
            return Err(ServiceError::Unavailable(
                "the model queue has stopped".into(),
            ));
        }
        match tokio::time::timeout_at(deadline, rx).await {
            Ok(Ok(Ok(executed))) if executed.resamples() => {
                // Resampling a large frame takes milliseconds: off the async threads.
                tokio::task::spawn_blocking(move || executed.postprocess())
                    .await
                    .map_err(|e| ServiceError::Internal(format!("post-processing failed: {e}")))?
            }
            Ok(Ok(result)) => result.and_then(Executed::postprocess),
            Ok(Err(_)) => Err(ServiceError::Internal(
                "the model thread dropped the request".into(),
            )),
            // Dropping `rx` here marks the job cancelled; it will not run.
            Err(_) => Err(ServiceError::DeadlineExceeded {
                elapsed_ms: enqueued.elapsed().as_millis() as u64,
            }),
        }
    }
}

/// Removes jobs nobody waits for or that can no longer meet their deadline.
fn drop_dead(batch: &mut Vec<Job>, shared: &Shared) {
    let now = Instant::now();
    batch.retain_mut(|job| {
        if job.reply.is_closed() {
            shared.queued.fetch_sub(1, Ordering::AcqRel);
            telemetry::rejected("cancelled");
            return false;
        }
        if now >= job.deadline {
            shared.queued.fetch_sub(1, Ordering::AcqRel);
            let elapsed_ms = (now - job.enqueued).as_millis() as u64;
            let (tx, _) = oneshot::channel();
            let reply = std::mem::replace(&mut job.reply, tx);
            let _ = reply.send(Err(ServiceError::DeadlineExceeded { elapsed_ms }));
            return false;
        }
        true
    });
}

async fn queue_task(
    config: BatchConfig,
    mut rx: mpsc::UnboundedReceiver<Job>,
    work_tx: mpsc::Sender<Vec<Job>>,
    shared: Arc<Shared>,
) {
    while let Some(first) = rx.recv().await {
        let fill_until = first.enqueued + config.max_queue_delay;
        let mut batch = vec![first];
        while batch.len() < config.max_batch_size {
            // Take what is already waiting before considering a wait.
            match rx.try_recv() {
                Ok(job) => {
                    batch.push(job);
                    continue;
                }
                Err(mpsc::error::TryRecvError::Disconnected) => break,
                Err(mpsc::error::TryRecvError::Empty) => {}
            }
            drop_dead(&mut batch, &shared);
            if batch.is_empty() {
                break;
            }
            tokio::select! {
                job = rx.recv() => match job {
                    Some(job) => batch.push(job),
                    None => break,
                },
                _ = tokio::time::sleep_until(fill_until) => break,
            }
        }
        drop_dead(&mut batch, &shared);
        if batch.is_empty() {
            continue;
        }
        if work_tx.send(batch).await.is_err() {
            break;
        }
    }
}

/// Stacks the batch's tensors; a lone frame's buffers are moved, not copied. The
/// jobs' tensors are consumed either way (only their replies are needed afterwards).
fn stack(jobs: &mut [Job]) -> Result<ModelInput, ServiceError> {
    let (w, h) = jobs[0].frame.size;
    let n = jobs.len();
    let (hw, w_us, h_us) = ((w * h) as usize, w as usize, h as usize);
    for job in jobs.iter() {
        if job.frame.size != (w, h)
            || job.frame.rgb.len() != 3 * hw
            || job.frame.plane_prior.len() != hw
        {
            return Err(ServiceError::Internal(
                "frames of one batch differ in size".into(),
            ));
        }
    }
    let (rgb, prior) = if n == 1 {
        let f = &mut jobs[0].frame;
        (
            std::mem::take(&mut f.rgb),
            std::mem::take(&mut f.plane_prior),
        )
    } else {
        let mut rgb = Vec::with_capacity(n * 3 * hw);
        let mut prior = Vec::with_capacity(n * hw);
        for job in jobs.iter_mut() {
            rgb.extend_from_slice(&job.frame.rgb);
            prior.extend_from_slice(&job.frame.plane_prior);
            // Freed here rather than when the reply goes: the batch holds the copy.
            job.frame.rgb = Vec::new();
            job.frame.plane_prior = Vec::new();
        }
        (rgb, prior)
    };
    let shape_err = |e: ndarray::ShapeError| ServiceError::Internal(e.to_string());
    Ok(ModelInput {
        rgb: Array4::from_shape_vec((n, 3, h_us, w_us), rgb).map_err(shape_err)?,
        plane_prior: Array4::from_shape_vec((n, 1, h_us, w_us), prior).map_err(shape_err)?,
        frames: jobs.iter().map(|j| j.frame.meta).collect(),
    })
}

fn model_thread(
    index: usize,
    mut backend: Box<dyn DepthBackend>,
    work_rx: &Mutex<mpsc::Receiver<Vec<Job>>>,
    shared: &Shared,
) {
    let mut model = Arc::new(backend.info().clone());
    loop {
        let next = {
            let Ok(mut rx) = work_rx.lock() else { return };
            rx.blocking_recv()
        };
        let Some(mut batch) = next else { return };
        let swapped = shared
            .staged
            .lock()
            .ok()
            .and_then(|mut staged| staged.get_mut(index).and_then(Option::take));
        if let Some(new) = swapped {
            // The old session is dropped here, on its own thread, between batches.
            backend = new;
            model = Arc::new(backend.info().clone());
            tracing::info!(thread = index, model = %model.summary(), "model swapped in");
        }
        // The batch may have waited in the hand-off slot: check once more.
        drop_dead(&mut batch, shared);
        if batch.is_empty() {
            continue;
        }
        shared.queued.fetch_sub(batch.len(), Ordering::AcqRel);
        telemetry::queue_depth(shared.queued.load(Ordering::Relaxed));
        let start = Instant::now();
        let metas: Vec<FrameMeta> = batch.iter().map(|j| j.frame.meta).collect();
        let result = stack(&mut batch).and_then(|input| {
            let (w, h) = input.size();
            let out = backend.run(&input).map_err(ServiceError::from)?;
            let expected = [input.len(), 1, h as usize, w as usize];
            if out.shape() != expected {
                return Err(ServiceError::from(DepthError::OutputShape {
                    got: out.shape().to_vec(),
                    expected: expected.to_vec(),
                }));
            }
            Ok(Arc::new(out))
        });
        let infer_time = start.elapsed();
        let n = batch.len();
        shared.executions.fetch_add(1, Ordering::Relaxed);
        shared.inferred.fetch_add(n as u64, Ordering::Relaxed);
        telemetry::model_execution(n, infer_time);
        let us = infer_time.as_micros() as u64;
        let old = shared.batch_time_us.load(Ordering::Relaxed);
        shared
            .batch_time_us
            .store((old * 7 + us) / 8, Ordering::Relaxed);
        match result {
            Ok(output) => {
                shared.healthy.store(true, Ordering::Relaxed);
                for (index, (job, meta)) in batch.into_iter().zip(metas).enumerate() {
                    let queue_time = start.saturating_duration_since(job.enqueued);
                    let _ = job.reply.send(Ok(Executed {
                        output: Arc::clone(&output),
                        index,
                        meta,
                        queue_time,
                        infer_time,
                        batch_size: n,
                        model: Arc::clone(&model),
                    }));
                }
            }
            Err(e) => {
                tracing::error!(error = %e, batch = n, "model execution failed");
                shared.healthy.store(false, Ordering::Relaxed);
                for job in batch {
                    let _ = job.reply.send(Err(e.clone()));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::depth::{DepthError, ModelInfo, Provider};

    /// A backend that answers depth_norm = 1 and counts its executions.
    pub struct CountingBackend {
        info: ModelInfo,
        executions: Arc<AtomicU64>,
        work: std::time::Duration,
    }

    pub fn test_info() -> ModelInfo {
        ModelInfo {
            name: "test".into(),
            version: "0".into(),
            input_size: (8, 6),
            structure_prior: false,
            fixed_batch: None,
            requested_provider: Provider::Cpu,
            provider: Provider::Cpu,
            provider_note: None,
            model_path: "test.onnx".into(),
            runtime_path: "none".into(),
        }
    }

    impl DepthBackend for CountingBackend {
        fn info(&self) -> &ModelInfo {
            &self.info
        }
        fn run(&mut self, batch: &ModelInput) -> Result<Array4<f32>, DepthError> {
            self.executions.fetch_add(1, Ordering::SeqCst);
            std::thread::sleep(self.work);
            let (w, h) = batch.size();
            Ok(Array4::from_elem(
                (batch.len(), 1, h as usize, w as usize),
                1.0,
            ))
        }
    }

    fn frame() -> PreparedFrame {
        PreparedFrame {
            rgb: vec![0.5; 3 * 48],
            plane_prior: vec![1.0; 48],
            size: (8, 6),
            meta: FrameMeta {
                width: 8,
                height: 6,
                h: 10.0,
            },
        }
    }

    fn start(config: BatchConfig, work_ms: u64) -> (Batcher, Arc<AtomicU64>) {
        let executions = Arc::new(AtomicU64::new(0));
        let backend = CountingBackend {
            info: test_info(),
            executions: Arc::clone(&executions),
            work: Duration::from_millis(work_ms),
        };
        (Batcher::start(config, vec![Box::new(backend)]), executions)
    }

    /// Answers depth_norm = the frame's own plane prior, so each reply shows whose it is.
    struct EchoBackend {
        info: ModelInfo,
    }

    impl DepthBackend for EchoBackend {
        fn info(&self) -> &ModelInfo {
            &self.info
        }
        fn run(&mut self, batch: &ModelInput) -> Result<Array4<f32>, DepthError> {
            Ok(batch.plane_prior.clone())
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn each_request_gets_its_own_slice_resampled_to_its_size() {
        let b = Batcher::start(
            BatchConfig {
                max_batch_size: 4,
                max_queue_delay: Duration::from_millis(200),
                max_queue_size: 8,
            },
            vec![Box::new(EchoBackend { info: test_info() })],
        );
        let deadline = Instant::now() + Duration::from_secs(10);
        let tasks: Vec<_> = (0..4)
            .map(|k| {
                let b = b.clone();
                let mut f = frame();
                f.plane_prior = vec![k as f32 + 1.0; 48];
                // Odd frames are twice the model's size: their depth is resampled.
                if k % 2 == 1 {
                    f.meta.width = 16;
                    f.meta.height = 12;
                }
                tokio::spawn(async move { (k, b.infer(f, deadline).await.unwrap()) })
            })
            .collect();
        for t in tasks {
            let (k, out) = t.await.unwrap();
            assert_eq!(out.batch_size, 4, "all four waited for each other");
            let want = (8 << (k % 2), 6 << (k % 2));
            assert_eq!((out.depth.width, out.depth.height), want);
            assert_eq!(out.depth.data.len(), (want.0 * want.1) as usize);
            let z = 10.0 * (k as f32 + 1.0);
            assert!(
                out.depth.data.iter().all(|&d| (d - z).abs() < 1e-4),
                "frame {k} got another frame's depth"
            );
        }
    }

    // Real clock: the model runs on its own OS thread, which a paused tokio clock
    // would race (auto-advance fires deadlines while the thread computes).
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_lone_request_waits_no_longer_than_max_queue_delay() {
        let delay = Duration::from_millis(25);
        let (b, _) = start(
            BatchConfig {
                max_batch_size: 8,
                max_queue_delay: delay,
                max_queue_size: 8,
            },
            0,
        );
        let out = b
            .infer(frame(), Instant::now() + Duration::from_secs(5))
            .await
            .unwrap();
        // It waited for company, then ran alone; the slack covers thread wake-up only.
        assert!(out.queue_time >= delay, "{:?}", out.queue_time);
        assert!(
            out.queue_time <= delay + Duration::from_millis(20),
            "{:?}",
            out.queue_time
        );
        assert_eq!(out.batch_size, 1);
        assert!(
            out.depth.data.iter().all(|&z| (z - 10.0).abs() < 1e-6),
            "depth_norm 1 × h 10 m"
        );
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn sixteen_requests_in_at_most_five_executions() {
        let (b, executions) = start(
            BatchConfig {
                max_batch_size: 4,
                max_queue_delay: Duration::from_millis(20),
                max_queue_size: 64,
            },
            15,
        );
        let deadline = Instant::now() + Duration::from_secs(10);
        let tasks: Vec<_> = (0..16)
            .map(|_| {
                let b = b.clone();
                tokio::spawn(async move { b.infer(frame(), deadline).await })
            })
            .collect();
        for t in tasks {
            assert!(t.await.unwrap().unwrap().batch_size >= 1);
        }
        let n = executions.load(Ordering::SeqCst);
        assert!(n <= 5, "{n} executions for 16 requests");
        assert_eq!(b.counts(), (n, 16));
        assert_eq!(b.queued(), 0);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_full_queue_refuses_at_once_and_every_request_is_answered() {
        let (b, _) = start(
            BatchConfig {
                max_batch_size: 2,
                max_queue_delay: Duration::from_millis(1),
                max_queue_size: 4,
            },
            30,
        );
        let deadline = Instant::now() + Duration::from_secs(20);
        let tasks: Vec<_> = (0..40)
            .map(|_| {
                let b = b.clone();
                tokio::spawn(async move { b.infer(frame(), deadline).await })
            })
            .collect();
        let (mut ok, mut full) = (0, 0);
        for t in tasks {
            match t.await.unwrap() {
                Ok(_) => ok += 1,
                Err(ServiceError::QueueFull { retry_after_ms, .. }) => {
                    assert!(retry_after_ms >= 1);
                    full += 1
                }
                Err(e) => panic!("unexpected {e}"),
            }
        }
        assert_eq!(ok + full, 40);
        assert!(full > 0 && ok >= 4, "ok {ok}, refused {full}");
        assert!(b.healthy());
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn expired_and_cancelled_requests_never_run() {
        let (b, executions) = start(
            BatchConfig {
                max_batch_size: 4,
                max_queue_delay: Duration::from_millis(60),
                max_queue_size: 8,
            },
            0,
        );
        // Already past its deadline: refused before queueing.
        let now = Instant::now();
        assert!(matches!(
            b.infer(frame(), now).await,
            Err(ServiceError::DeadlineExceeded { .. })
        ));
        // Deadline inside the batching window: it expires while the batch forms.
        let r = b
            .infer(frame(), Instant::now() + Duration::from_millis(10))
            .await;
        assert!(
            matches!(r, Err(ServiceError::DeadlineExceeded { .. })),
            "{r:?}"
        );
        // Cancelled: the caller gives up (drops the future) inside the window.
        let cancelled = tokio::time::timeout(
            Duration::from_millis(10),
            b.infer(frame(), Instant::now() + Duration::from_secs(5)),
        )
        .await;
        assert!(cancelled.is_err());
        tokio::time::sleep(Duration::from_millis(150)).await;
        assert_eq!(executions.load(Ordering::SeqCst), 0, "nothing ran");
        assert_eq!(b.queued(), 0);
        // The batcher still serves.
        assert!(b
            .infer(frame(), Instant::now() + Duration::from_secs(5))
            .await
            .is_ok());
        assert_eq!(executions.load(Ordering::SeqCst), 1);
    }
}

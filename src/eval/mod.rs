//! `quaygrasp eval`: grasp quality on fresh simulated scenes, through the
//! service's own pipeline ([`Engine`]: decode, batcher and ONNX model, fusion,
//! reconstruction, planner), judged against ground truth by [`judge`].
//!
//! Protocols ([`protocol`]): `bench` cycles the paper's nine objects, one new
//! scene and pose per attempt (135 scenes = 9 × 15, the paper's Figure 11);
//! `hold` cycles every cargo class in each arrangement (alone, side by side,
//! stacked) plus bulk dig scenes (375 = 25 × 15). Modes: `rgb` (predicted
//! depth), `rgbd` (sensor fused with the prediction), `depth` (sensor only).
//!
//! Every run fits the confidence calibration on its own calibration split
//! (seed `seed + CALIBRATION_SEED_OFFSET`, same protocol) and reports it on
//! the test split (seed `seed`). Scene seeds are disjoint from the depth
//! model's training seeds (1000, 2000, 3000: model/quaydepth/pipeline.py).

pub mod calibrate;
pub mod gallery;
pub mod judge;

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use rayon::prelude::*;
use serde::Serialize;

use crate::frame::EncodedImage;
use crate::grasp::{DepthImage, Grasp, GripperSpec, Workspace};
use crate::service::{Engine, RawCamera, RawPlanRequest};
use crate::sim::{self, Arrangement, Scenario, SceneSpec};
use calibrate::{reliability, Bin, Calibration};
use judge::Verdict;

/// The calibration split's seed is the test seed plus this.
pub const CALIBRATION_SEED_OFFSET: u64 = 1_000_003;
/// Seeds the depth model was trained, validated and tested on.
pub const MODEL_SEEDS: [u64; 3] = [1000, 2000, 3000];
/// Frame size of every evaluated scene.
const WIDTH: u32 = 320;
const HEIGHT: u32 = 240;
/// Scenes simulated and planned together (one model batch).
const CHUNK: usize = 4;

/// Where the depth comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// RGB only: the depth model's prediction.
    Rgb,
    /// RGB and sensor depth, fused.
    Rgbd,
    /// Sensor depth only.
    Depth,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Rgb => "rgb",
            Mode::Rgbd => "rgbd",
            Mode::Depth => "depth",
        }
    }
    fn rgb(self) -> bool {
        self != Mode::Depth
    }
    fn sensor(self) -> bool {
        self != Mode::Rgb
    }
}

/// One protocol cell: what the k-th attempt's scene must hold.
#[derive(Debug, Clone)]
pub struct Cell {
    /// Class name in results.json: the object class, or `bulk`.
    pub class: String,
    /// `alone`, `side_by_side`, `stacked`; None for bench and bulk.
    pub arrangement: Option<Arrangement>,
    /// The simulator's request for this cell.
    pub spec: SceneSpec,
}

/// The cells a scenario's protocol cycles through, in order.
pub fn protocol(scenario: Scenario, sensor: bool) -> Vec<Cell> {
    match scenario {
        Scenario::Bench => sim::cargo::BENCH_CLASSES
            .iter()
            .map(|c| Cell {
                class: c.to_string(),
                arrangement: None,
                spec: SceneSpec {
                    class: Some(c.to_string()),
                    sensor,
                    ..Default::default()
                },
            })
            .collect(),
        Scenario::Hold => {
            let mut cells = Vec::new();
            for c in sim::cargo::HOLD_CLASSES {
                for a in [
                    Arrangement::Alone,
                    Arrangement::SideBySide,
                    Arrangement::Stacked,
                ] {
                    cells.push(Cell {
                        class: c.to_string(),
                        arrangement: Some(a),
                        spec: SceneSpec {
                            class: Some(c.to_string()),
                            arrangement: Some(a),
                            groups: Some(1),
                            bulk: Some(false),
                            sensor,
                        },
                    });
                }
            }
            cells.push(Cell {
                class: "bulk".into(),
                arrangement: None,
                spec: SceneSpec {
                    bulk: Some(true),
                    sensor,
                    ..Default::default()
                },
            });
            cells
        }
    }
}

fn arrangement_name(a: Arrangement) -> &'static str {
    match a {
        Arrangement::Alone => "alone",
        Arrangement::SideBySide => "side_by_side",
        Arrangement::Stacked => "stacked",
        Arrangement::Mixed => "mixed",
        Arrangement::Bulk => "bulk",
    }
}

/// Whether a crane could pick something: a load with nothing on it whose
/// footprint lies inside the hatch opening (it cannot reach under the deck),
/// or bulk; a bench always qualifies. Scenes without one are redrawn, not counted.
pub fn has_reachable_load(scene: &sim::scene::Scene) -> bool {
    let Some(st) = scene.structure.as_ref() else {
        return true;
    };
    scene.objects.iter().any(|o| {
        if o.heap.is_some() {
            return true;
        }
        if scene.carries_load(o) {
            return false;
        }
        let r = o.pose.rotation_matrix();
        let t = o.pose.translation_vector();
        (0..8).all(|c| {
            let half = |i: usize, bit: usize| {
                if c & bit == 0 {
                    -0.5 * o.size[i]
                } else {
                    0.5 * o.size[i]
                }
            };
            let p = r * nalgebra::Vector3::new(half(0, 1), half(1, 2), half(2, 4)) + t;
            (0..2).all(|i| p[i] > st.hatch.min[i] && p[i] < st.hatch.max[i])
        })
    })
}

/// One judged attempt.
#[derive(Debug, Clone, Serialize)]
pub struct Attempt {
    /// Scene index within its seed (after redraws).
    pub index: u64,
    pub class: String,
    pub arrangement: Option<&'static str>,
    /// The top grasp's raw planner confidence.
    pub raw_confidence: f64,
    /// After calibration (test split only).
    pub confidence: f64,
    pub success: bool,
    pub failed: Vec<&'static str>,
    pub pose_ok: Option<bool>,
    pub kind: Option<&'static str>,
    pub bite_m3: Option<f64>,
    pub grip_share: Option<f64>,
    /// Picks: whether the scene has a pick that passes the judge at all
    /// ([`judge::oracle_pick`], planned from the ground truth); None for digs.
    pub pick_exists: Option<bool>,
    /// The grasp itself, for the gallery.
    #[serde(skip)]
    pub grasp: Option<Grasp>,
}

/// Depth accuracy of the depth the planner used, pooled over valid pixels.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct DepthScore {
    pub abs_rel: f64,
    pub rmse: f64,
    pub log10: f64,
    pub delta1: f64,
    pub delta2: f64,
    pub delta3: f64,
    /// Pixels with both ground truth and a depth.
    pub pixels: u64,
}

#[derive(Debug, Clone, Copy, Default)]
struct DepthAcc {
    n: u64,
    abs_rel: f64,
    sq: f64,
    log10: f64,
    d: [u64; 3],
}

impl DepthAcc {
    fn add(&mut self, pred: &[f32], gt: &[f32]) {
        for (&p, &g) in pred.iter().zip(gt) {
            if !(p > 0.0 && g > 0.0 && p.is_finite()) {
                continue;
            }
            let (p, g) = (p as f64, g as f64);
            self.n += 1;
            self.abs_rel += (p - g).abs() / g;
            self.sq += (p - g) * (p - g);
            self.log10 += (p.log10() - g.log10()).abs();
            let r = (p / g).max(g / p);
            for (k, t) in [1.25f64, 1.5625, 1.953125].iter().enumerate() {
                if r < *t {
                    self.d[k] += 1;
                }
            }
        }
    }
    fn merge(&mut self, o: &DepthAcc) {
        self.n += o.n;
        self.abs_rel += o.abs_rel;
        self.sq += o.sq;
        self.log10 += o.log10;
        for k in 0..3 {
            self.d[k] += o.d[k];
        }
    }
    fn score(&self) -> DepthScore {
        let n = self.n.max(1) as f64;
        DepthScore {
            abs_rel: self.abs_rel / n,
            rmse: (self.sq / n).sqrt(),
            log10: self.log10 / n,
            delta1: self.d[0] as f64 / n,
            delta2: self.d[1] as f64 / n,
            delta3: self.d[2] as f64 / n,
            pixels: self.n,
        }
    }
}

/// What `quaygrasp eval` runs.
#[derive(Debug, Clone)]
pub struct EvalConfig {
    pub scenario: Scenario,
    pub scenes: usize,
    pub seed: u64,
    pub mode: Mode,
    /// Calibration-split scenes (0: as many as the test split).
    pub calibration_scenes: usize,
    /// Failure-gallery size.
    pub gallery: usize,
    /// Requests carry the stowage plan's unit height ([`stowage_unit_height`]).
    pub unit_height_hint: bool,
}

/// A split's attempts with their pictures kept for the gallery.
struct SplitRun {
    attempts: Vec<Attempt>,
    depth: DepthAcc,
    /// Scenes drawn but not counted: no reachable load.
    redrawn: u64,
    /// Per attempt: the frame and the depth it was planned from.
    frames: Vec<(sim::Frame, DepthImage)>,
}

/// The plan request a client would send for this frame and mode.
pub fn request(frame: &sim::Frame, mode: Mode) -> RawPlanRequest {
    let s = &frame.scene;
    let im = &frame.images;
    let sensor = im.sensor_depth.as_ref().filter(|_| mode.sensor());
    RawPlanRequest {
        frame_id: format!("{}-{}", s.seed, s.index),
        rgb: mode.rgb().then(|| EncodedImage {
            encoding: "rgb8".into(),
            data: im.rgb.clone(),
            width: im.width,
            height: im.height,
            stride: im.width * 3,
        }),
        depth: sensor.map(|d| EncodedImage {
            encoding: "f32_m".into(),
            data: d.iter().flat_map(|z| z.to_le_bytes()).collect(),
            width: im.width,
            height: im.height,
            stride: 0,
        }),
        camera: Some(RawCamera::from(&s.camera)),
        gripper: Some(GripperSpec::from(&s.gripper)),
        workspace: s.structure.as_ref().map(Workspace::from),
        floor_z: s.structure.as_ref().map(|st| st.floor_z).or(s.table_z),
        max_grasps: Some(5),
        unit_height_m: None,
    }
}

/// What a stowage plan would say of the unit loads in `scene`: the tallest
/// one's height (a consignment's units share a size; where side-by-side
/// units differ, the tallest bounds every grip). None for bulk and bare scenes.
pub fn stowage_unit_height(scene: &sim::scene::Scene) -> Option<f64> {
    let z = nalgebra::Vector3::z();
    scene
        .objects
        .iter()
        .filter(|o| o.heap.is_none())
        .map(|o| judge::extent_along(o, &z))
        .reduce(f64::max)
}

/// The `k`-th attempt's frame of a `scenario` eval split with `seed` (sensor
/// depth rendered where `sensor`), as `quaygrasp eval` judges it: a frame
/// in a test can be the very scene an eval attempt failed on.
pub fn attempt(scenario: Scenario, seed: u64, k: usize, sensor: bool) -> sim::Frame {
    let cells = protocol(scenario, sensor);
    attempt_frame(scenario, seed, &cells, k).0
}

/// The `k`-th attempt's scene: the protocol cell's spec at the first index
/// (k, then k + 10⁶, …) whose scene has a reachable load.
fn attempt_frame(scenario: Scenario, seed: u64, cells: &[Cell], k: usize) -> (sim::Frame, u64) {
    let cell = &cells[k % cells.len()];
    let mut redrawn = 0;
    for r in 0..50u64 {
        let index = k as u64 + r * 1_000_000;
        let scene = sim::generate_scene(scenario, seed, index, WIDTH, HEIGHT, &cell.spec);
        if has_reachable_load(&scene) {
            let images = sim::render::render(&scene);
            return (sim::Frame { scene, images }, redrawn);
        }
        redrawn += 1;
    }
    // Practically unreachable; the last draw is judged as it is.
    let index = k as u64 + 50 * 1_000_000;
    (
        sim::simulate(scenario, seed, index, WIDTH, HEIGHT, &cell.spec),
        redrawn,
    )
}

async fn run_split(
    engine: &Arc<Engine>,
    cfg: &EvalConfig,
    seed: u64,
    scenes: usize,
    bar: &indicatif::ProgressBar,
    keep_frames: bool,
) -> Result<SplitRun> {
    let cells = protocol(cfg.scenario, cfg.mode.sensor());
    let mut run = SplitRun {
        attempts: Vec::with_capacity(scenes),
        depth: DepthAcc::default(),
        redrawn: 0,
        frames: Vec::new(),
    };
    for chunk in (0..scenes).collect::<Vec<_>>().chunks(CHUNK) {
        let frames: Vec<(sim::Frame, u64)> = chunk
            .par_iter()
            .map(|&k| attempt_frame(cfg.scenario, seed, &cells, k))
            .collect();
        let mut jobs = Vec::with_capacity(frames.len());
        for (f, _) in &frames {
            let engine = engine.clone();
            let mut raw = request(f, cfg.mode);
            if cfg.unit_height_hint {
                raw.unit_height_m = stowage_unit_height(&f.scene);
            }
            jobs.push(tokio::spawn(async move {
                let deadline = tokio::time::Instant::now() + Duration::from_secs(120);
                engine.plan_with_depth(raw, deadline).await
            }));
        }
        let mut planned = Vec::with_capacity(jobs.len());
        for job in jobs {
            let (plan, depth) = job.await.context("plan task")?.context("plan")?;
            planned.push((plan.grasps.into_iter().next(), depth));
        }
        let judged: Vec<(Verdict, DepthAcc, Option<bool>)> = frames
            .par_iter()
            .zip(&planned)
            .map(|((f, _), (g, depth))| {
                let verdict = match g {
                    Some(g) => judge::judge(&f.scene, g),
                    None => judge::no_grasp(),
                };
                let mut acc = DepthAcc::default();
                acc.add(&depth.data, &f.images.depth);
                let bulk = f.scene.objects.iter().any(|o| o.heap.is_some());
                let pick_exists = (!bulk).then(|| judge::oracle_pick(&f.scene).is_some());
                (verdict, acc, pick_exists)
            })
            .collect();
        for ((&k, ((frame, redrawn), (grasp, depth))), (verdict, acc, pick_exists)) in chunk
            .iter()
            .zip(frames.into_iter().zip(planned))
            .zip(judged)
        {
            let cell = &cells[k % cells.len()];
            run.redrawn += redrawn;
            run.depth.merge(&acc);
            let raw = grasp.as_ref().map_or(0.0, |g| g.confidence);
            run.attempts.push(Attempt {
                index: frame.scene.index,
                class: cell.class.clone(),
                arrangement: cell.arrangement.map(arrangement_name),
                raw_confidence: raw,
                confidence: raw,
                success: verdict.success(),
                failed: verdict.failed.iter().map(|r| r.name()).collect(),
                pose_ok: verdict.pose_ok,
                kind: grasp.as_ref().map(|g| match g.kind {
                    crate::grasp::GraspKind::Pick => "pick",
                    crate::grasp::GraspKind::Dig => "dig",
                }),
                bite_m3: verdict.bite_m3,
                grip_share: verdict.grip_share,
                pick_exists,
                grasp,
            });
            if keep_frames {
                run.frames.push((frame, depth));
            }
            bar.inc(1);
        }
    }
    Ok(run)
}

/// Per-class (or per-cell) tallies.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Tally {
    pub attempts: usize,
    pub successes: usize,
    pub success_rate: f64,
    /// Share of targeted objects whose pose was detected (picks).
    pub pose_accuracy: Option<f64>,
    /// Failures by rule.
    pub failures: BTreeMap<&'static str, usize>,
    /// Pick attempts whose scene has no pick that passes the judge at all
    /// (no planner could succeed there): the success rate's ceiling is
    /// `1 - no_passing_pick / attempts`.
    pub no_passing_pick: usize,
}

fn tally<'a>(attempts: impl IntoIterator<Item = &'a Attempt>) -> Tally {
    let mut t = Tally::default();
    let (mut poses, mut pose_hits) = (0, 0);
    for a in attempts {
        t.attempts += 1;
        t.successes += a.success as usize;
        for r in &a.failed {
            *t.failures.entry(r).or_default() += 1;
        }
        if let Some(p) = a.pose_ok {
            poses += 1;
            pose_hits += p as usize;
        }
        t.no_passing_pick += (a.pick_exists == Some(false)) as usize;
    }
    t.success_rate = t.successes as f64 / t.attempts.max(1) as f64;
    t.pose_accuracy = (poses > 0).then(|| pose_hits as f64 / poses as f64);
    t
}

/// results.json (CONTRACT.md's fields first).
#[derive(Debug, Serialize)]
pub struct Results {
    pub scenario: &'static str,
    pub mode: &'static str,
    /// Whether requests carried the stowage plan's unit height.
    pub unit_height_hint: bool,
    /// The unit-load catalogue the planner ran with, by name.
    pub unit_loads: Vec<String>,
    pub seed: u64,
    pub scenes: usize,
    pub classes: BTreeMap<String, Tally>,
    pub overall: Overall,
    pub depth: DepthScore,
    /// Per class and arrangement (hold).
    pub cells: BTreeMap<String, Tally>,
    pub calibration: CalibrationReport,
    pub judge: JudgeSettings,
    pub model: String,
    pub redrawn_scenes: u64,
    pub wall_s: f64,
}

#[derive(Debug, Serialize)]
pub struct Overall {
    pub attempts: usize,
    pub successes: usize,
    pub success_rate: f64,
    pub pose_accuracy: Option<f64>,
    /// Expected calibration error (10 bins) of the calibrated confidence, test split.
    pub ece: f64,
    /// The same for the planner's raw confidence.
    pub ece_raw: f64,
    pub failures: BTreeMap<&'static str, usize>,
    /// See [`Tally::no_passing_pick`].
    pub no_passing_pick: usize,
}

#[derive(Debug, Serialize)]
pub struct CalibrationReport {
    pub seed: u64,
    pub scenes: usize,
    /// Success rate on the calibration split.
    pub success_rate: f64,
    pub map: Calibration,
    /// Reliability bins of the test split, calibrated.
    pub bins: Vec<Bin>,
}

#[derive(Debug, Serialize)]
pub struct JudgeSettings {
    pub axis_tol_deg: f64,
    pub stable_share: f64,
    pub min_grip_share: f64,
    pub contact_tol_m: f64,
    /// The tolerance is also at most this share of the finger depth.
    pub contact_tol_finger_share: f64,
    pub pose_position_share: f64,
    pub pose_yaw_deg: f64,
    pub min_bite_share: f64,
}

/// Runs the evaluation and writes `out/results.json`, `out/attempts.json`,
/// `out/calibration.json`, `out/reliability.png` and `out/failures.png`.
pub async fn run(engine: Arc<Engine>, cfg: &EvalConfig, out: &Path) -> Result<Results> {
    anyhow::ensure!(cfg.scenes > 0, "--scenes must be at least 1");
    let calibration_seed = cfg.seed.wrapping_add(CALIBRATION_SEED_OFFSET);
    for s in [cfg.seed, calibration_seed] {
        anyhow::ensure!(
            !MODEL_SEEDS.contains(&s),
            "seed {s} is one of the depth model's training/validation/test seeds {MODEL_SEEDS:?}"
        );
    }
    std::fs::create_dir_all(out).with_context(|| format!("--out {}", out.display()))?;
    let t0 = Instant::now();
    let cal_scenes = if cfg.calibration_scenes == 0 {
        cfg.scenes
    } else {
        cfg.calibration_scenes
    };
    let bar = indicatif::ProgressBar::new((cfg.scenes + cal_scenes) as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} [{elapsed_precise}] {wide_bar} {pos}/{len} scenes ({per_sec}, eta {eta})",
        )
        .expect("valid template"),
    );
    bar.set_prefix(format!("eval {} {}", cfg.scenario.name(), cfg.mode.name()));
    let cal = run_split(&engine, cfg, calibration_seed, cal_scenes, &bar, false).await?;
    let mut test = run_split(&engine, cfg, cfg.seed, cfg.scenes, &bar, true).await?;
    bar.finish();

    let map = Calibration::fit(
        &cal.attempts
            .iter()
            .map(|a| a.raw_confidence)
            .collect::<Vec<_>>(),
        &cal.attempts.iter().map(|a| a.success).collect::<Vec<_>>(),
    );
    for a in &mut test.attempts {
        a.confidence = map.apply(a.raw_confidence);
    }
    let outcomes: Vec<bool> = test.attempts.iter().map(|a| a.success).collect();
    let (bins, ece) = reliability(
        &test
            .attempts
            .iter()
            .map(|a| a.confidence)
            .collect::<Vec<_>>(),
        &outcomes,
    );
    let (_, ece_raw) = reliability(
        &test
            .attempts
            .iter()
            .map(|a| a.raw_confidence)
            .collect::<Vec<_>>(),
        &outcomes,
    );

    let mut classes: BTreeMap<String, Vec<&Attempt>> = BTreeMap::new();
    let mut cells: BTreeMap<String, Vec<&Attempt>> = BTreeMap::new();
    for a in &test.attempts {
        classes.entry(a.class.clone()).or_default().push(a);
        if let Some(arr) = a.arrangement {
            cells
                .entry(format!("{}/{arr}", a.class))
                .or_default()
                .push(a);
        }
    }
    let all = tally(&test.attempts);
    let results = Results {
        scenario: cfg.scenario.name(),
        mode: cfg.mode.name(),
        unit_height_hint: cfg.unit_height_hint,
        unit_loads: engine
            .config
            .unit_loads
            .iter()
            .map(|u| u.name.clone())
            .collect(),
        seed: cfg.seed,
        scenes: cfg.scenes,
        classes: classes.into_iter().map(|(k, v)| (k, tally(v))).collect(),
        overall: Overall {
            attempts: all.attempts,
            successes: all.successes,
            success_rate: all.success_rate,
            pose_accuracy: all.pose_accuracy,
            ece,
            ece_raw,
            failures: all.failures,
            no_passing_pick: all.no_passing_pick,
        },
        depth: test.depth.score(),
        cells: cells.into_iter().map(|(k, v)| (k, tally(v))).collect(),
        calibration: CalibrationReport {
            seed: calibration_seed,
            scenes: cal_scenes,
            success_rate: tally(&cal.attempts).success_rate,
            map,
            bins: bins.clone(),
        },
        judge: JudgeSettings {
            axis_tol_deg: judge::AXIS_TOL_DEG,
            stable_share: judge::STABLE_SHARE,
            min_grip_share: judge::MIN_GRIP_SHARE,
            contact_tol_m: judge::CONTACT_TOL,
            contact_tol_finger_share: judge::CONTACT_TOL_FINGER_SHARE,
            pose_position_share: judge::POSE_POSITION_SHARE,
            pose_yaw_deg: judge::POSE_YAW_DEG,
            min_bite_share: judge::MIN_BITE_SHARE,
        },
        model: format!("{} {}", engine.model().name, engine.model().version),
        redrawn_scenes: test.redrawn + cal.redrawn,
        wall_s: t0.elapsed().as_secs_f64(),
    };
    let write = |name: &str, bytes: Vec<u8>| -> Result<()> {
        let p = out.join(name);
        std::fs::write(&p, bytes).with_context(|| format!("writing {}", p.display()))
    };
    write("results.json", serde_json::to_vec_pretty(&results)?)?;
    write("attempts.json", serde_json::to_vec(&test.attempts)?)?;
    write(
        "calibration.json",
        serde_json::to_vec_pretty(&results.calibration.map)?,
    )?;
    gallery::reliability_diagram(&bins)
        .save(out.join("reliability.png"))
        .context("reliability.png")?;
    write_gallery(&test, cfg.gallery, out)?;
    Ok(results)
}

/// The `n` worst failures (most confident first): RGB and depth side by side,
/// the grasp drawn on both, a stripe per failed rule; failures.json lists them.
fn write_gallery(test: &SplitRun, n: usize, out: &Path) -> Result<()> {
    let mut worst: Vec<usize> = (0..test.attempts.len())
        .filter(|&i| !test.attempts[i].success)
        .collect();
    worst.sort_by(|&a, &b| {
        test.attempts[b]
            .raw_confidence
            .total_cmp(&test.attempts[a].raw_confidence)
    });
    worst.truncate(n);
    let mut tiles = Vec::new();
    let mut listed = Vec::new();
    for &i in &worst {
        let a = &test.attempts[i];
        let (frame, depth) = &test.frames[i];
        let im = &frame.images;
        let mut rgb =
            image::RgbImage::from_raw(im.width, im.height, im.rgb.clone()).context("frame RGB")?;
        let mut dimg = gallery::depth_image(depth.width, depth.height, &depth.data);
        if let Some(g) = &a.grasp {
            let jaw = (
                frame.scene.gripper.jaw_thickness.unwrap_or(0.1),
                frame.scene.gripper.jaw_width,
            );
            gallery::draw_grasp(&mut rgb, &frame.scene.camera, g, jaw);
            gallery::draw_grasp(&mut dimg, &frame.scene.camera, g, jaw);
        }
        gallery::stripe(&mut rgb, &a.failed);
        gallery::stripe(&mut dimg, &a.failed);
        tiles.push(rgb);
        tiles.push(dimg);
        listed.push(serde_json::json!({
            "tile_row": listed.len(),
            "index": a.index, "class": a.class, "arrangement": a.arrangement,
            "failed": a.failed, "raw_confidence": a.raw_confidence, "confidence": a.confidence,
            "stripe_colours": a.failed.iter().map(|r| gallery::rule_colour(r).0).collect::<Vec<_>>(),
        }));
    }
    if !tiles.is_empty() {
        gallery::grid(&tiles, 2)
            .save(out.join("failures.png"))
            .context("failures.png")?;
    }
    std::fs::write(
        out.join("failures.json"),
        serde_json::to_vec_pretty(&serde_json::json!({
            "layout": "one row per failure, most confident first: RGB | depth used, both with the grasp's jaws (red) and centre (green); stripes along the top: failed rules",
            "failures": listed,
        }))?,
    )
    .context("failures.json")?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn attempt(success: bool, pick_exists: Option<bool>) -> Attempt {
        Attempt {
            index: 0,
            class: "crate".into(),
            arrangement: Some("alone"),
            raw_confidence: 0.5,
            confidence: 0.5,
            success,
            failed: if success { vec![] } else { vec!["collision"] },
            pose_ok: Some(success),
            kind: Some(if pick_exists.is_some() { "pick" } else { "dig" }),
            bite_m3: None,
            grip_share: None,
            pick_exists,
            grasp: None,
        }
    }

    #[test]
    fn a_tally_counts_the_picks_no_planner_could_make() {
        let t = tally(&[
            attempt(true, Some(true)),
            attempt(false, Some(true)),
            attempt(false, Some(false)),
            attempt(false, None),
        ]);
        assert_eq!((t.attempts, t.successes), (4, 1));
        assert_eq!(t.failures["collision"], 3);
        // Only the pick whose scene has no passing pick; a dig is never counted.
        assert_eq!(t.no_passing_pick, 1);
    }
}

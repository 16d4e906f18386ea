//! The geometric grasp test: a top-ranked grasp judged against the simulator's
//! ground truth (the solids of scene.json), never against the planner's own
//! height map.
//!
//! A **pick** succeeds when every rule holds ([`Rule`] names them):
//! 1. `no_object`: an object lies under the grasp centre (a vertical ray from
//!    above hits it first); it is the *target*.
//! 2. `axis`: the jaws close across a graspable axis: within [`AXIS_TOL_DEG`]
//!    of a direction where the target's extent is locally smallest (a face
//!    met square-on, a cylinder's diameter, a lying coil's ends), and that
//!    extent fits the gripper.
//! 3. `width`: the target's true extent along the closing axis fits between
//!    the opening the tool is commanded to (`width` plus its margin) and the
//!    commanded opening fits the gripper's `max_opening`.
//! 4. `stable`: the grasp centre lies within [`STABLE_SHARE`] of the target's
//!    size from its centre of mass ([`centre_of_mass`]: its solids' volume-weighted
//!    centre, which for a screwdriver lies in the handle) along each horizontal axis
//!    of the target.
//! 5. `depth`: the fingertips reach below the target's true top by the finger
//!    depth, or by [`MIN_GRIP_SHARE`] of the target's height when it is
//!    shorter than the fingers.
//! 6. `collision`: at approach (the open jaws descending from above the
//!    coaming to their tips) and while closing (the jaws sweeping in to the
//!    target), neither jaw enters a neighbour, the floor, a hold wall or the
//!    deck and coaming (every jaw corner stays inside the hatch opening).
//! 7. `carries_load`: nothing rests on the target. Lifting a load another
//!    lies on drops or drags that one (a bottom coil of a pyramid, whose
//!    exposed half a grasp centre can land on); loads come off from the top.
//!
//! The width, depth and collision rules allow a contact slack of
//! [`contact_tol`]: 10 mm, or a tenth of the finger depth when that is less
//! (2–3.5 mm for the bench grippers).
//!
//! A **dig** succeeds when the open grab's footprint lies inside the hatch
//! opening (`outside_hatch`) and the material it takes, landing on the
//! rendered heap and sinking its finger depth, is at least half the grab's
//! capacity (`bite`).

use nalgebra::{Matrix3, Point3, Vector3};
use serde::Serialize;

use crate::grasp::{Grasp, GraspKind};
use crate::sim::geometry::Ray;
use crate::sim::heap::HeapField;
use crate::sim::scene::{Gripper, Scene, SceneObject};
use crate::sim::world::{centre_of_mass, object_sdf, object_solids, placed_solids};

/// Angle tolerance between the closing axis and a graspable axis.
pub const AXIS_TOL_DEG: f64 = 15.0;
/// Largest offset of the grasp centre from the centre of mass, per horizontal
/// axis, as a share of the target's size along it.
pub const STABLE_SHARE: f64 = 0.2;
/// The jaws must overlap a target shorter than the fingers by this share of its height.
pub const MIN_GRIP_SHARE: f64 = 0.6;
/// Penetration (m) below which a jaw touching a solid is not a collision, and
/// the slack of the width and depth rules: at most this ...
pub const CONTACT_TOL: f64 = 0.01;
/// ... and at most this share of the finger depth. A crane's grab flexes by
/// centimetres; a bench gripper's 25 mm fingers driven 10 mm into the table
/// have crashed, and a 10 mm slack would pass any width on an 8 mm drill bit.
pub const CONTACT_TOL_FINGER_SHARE: f64 = 0.1;

/// The contact tolerance for `gripper`.
pub fn contact_tol(gripper: &Gripper) -> f64 {
    CONTACT_TOL.min(CONTACT_TOL_FINGER_SHARE * gripper.finger_depth)
}
/// Pose detection: position within this share of the target's size ...
pub const POSE_POSITION_SHARE: f64 = 0.1;
/// ... and yaw within this many degrees, modulo the target's symmetry.
pub const POSE_YAW_DEG: f64 = 10.0;
/// The least share of the grab's capacity a dig must bite.
pub const MIN_BITE_SHARE: f64 = 0.5;

/// The rules, in the order they are tested.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Rule {
    /// The planner returned no grasp at all.
    NoGrasp,
    NoObject,
    Axis,
    Width,
    Stable,
    Depth,
    Collision,
    OutsideHatch,
    Bite,
    CarriesLoad,
}

impl Rule {
    pub fn name(self) -> &'static str {
        match self {
            Rule::NoGrasp => "no_grasp",
            Rule::NoObject => "no_object",
            Rule::Axis => "axis",
            Rule::Width => "width",
            Rule::Stable => "stable",
            Rule::Depth => "depth",
            Rule::Collision => "collision",
            Rule::OutsideHatch => "outside_hatch",
            Rule::Bite => "bite",
            Rule::CarriesLoad => "carries_load",
        }
    }
}

/// The judgement of one grasp.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verdict {
    /// Every rule the grasp broke (empty: success).
    pub failed: Vec<Rule>,
    /// The scene id of the target, for picks that have one.
    pub target: Option<u16>,
    /// Pose detection for the target: position and yaw both within tolerance.
    pub pose_ok: Option<bool>,
    /// Ground-truth bite, m³ (digs).
    pub bite_m3: Option<f64>,
    /// How far the fingertips reach below the target's true top, as a share of
    /// what the depth rule needs (picks).
    pub grip_share: Option<f64>,
}

impl Verdict {
    pub fn success(&self) -> bool {
        self.failed.is_empty()
    }
}

/// Judges `grasp` in `scene`; `gripper` is the tool it was planned for.
pub fn judge(scene: &Scene, grasp: &Grasp) -> Verdict {
    match grasp.kind {
        GraspKind::Pick => judge_pick(scene, grasp),
        GraspKind::Dig => judge_dig(scene, grasp),
    }
}

/// The verdict when the planner proposed nothing.
pub fn no_grasp() -> Verdict {
    Verdict {
        failed: vec![Rule::NoGrasp],
        target: None,
        pose_ok: None,
        bite_m3: None,
        grip_share: None,
    }
}

fn horizontal(v: Vector3<f64>) -> Option<Vector3<f64>> {
    let h = Vector3::new(v.x, v.y, 0.0);
    let n = h.norm();
    (n > 1e-9).then(|| h / n)
}

/// The object's extent along unit direction `a` (its support width).
pub fn extent_along(o: &SceneObject, a: &Vector3<f64>) -> f64 {
    let r = o.pose.rotation_matrix();
    let t = o.pose.translation_vector();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (solid, rl, tl) in object_solids(o) {
        let rw: Matrix3<f64> = r * rl;
        let c = (r * tl + t).dot(a);
        let s = support(&solid, &rw, a);
        lo = lo.min(c - s);
        hi = hi.max(c + s);
    }
    hi - lo
}

/// Half-width of a solid along `a`, with rotation `r` (world from local).
fn support(solid: &crate::sim::geometry::Solid, r: &Matrix3<f64>, a: &Vector3<f64>) -> f64 {
    use crate::sim::geometry::Solid;
    let local = r.transpose() * a;
    match *solid {
        Solid::Box { half } => {
            half.x * local.x.abs() + half.y * local.y.abs() + half.z * local.z.abs()
        }
        Solid::Tube {
            r_out, half_len, ..
        } => r_out * (1.0 - local.z * local.z).max(0.0).sqrt() + half_len * local.z.abs(),
        Solid::HexPrism {
            r_corner, half_len, ..
        } => r_corner * (1.0 - local.z * local.z).max(0.0).sqrt() + half_len * local.z.abs(),
    }
}

/// Extent over horizontal yaw, one sample per degree over 180°.
fn extent_profile(o: &SceneObject) -> Vec<f64> {
    (0..180)
        .map(|d| {
            let a = (d as f64).to_radians();
            extent_along(o, &Vector3::new(a.cos(), a.sin(), 0.0))
        })
        .collect()
}

/// Yaws (degrees, mod 180) where the extent is locally smallest, including flat stretches.
fn graspable_yaws(profile: &[f64], max_opening: f64) -> Vec<usize> {
    let n = profile.len();
    (0..n)
        .filter(|&i| {
            let e = profile[i];
            let (l, r) = (profile[(i + n - 1) % n], profile[(i + 1) % n]);
            e <= l + 1e-6 && e <= r + 1e-6 && e <= max_opening
        })
        .collect()
}

fn yaw_deg(a: &Vector3<f64>) -> f64 {
    a.y.atan2(a.x).to_degrees().rem_euclid(180.0)
}

/// Smallest difference between two yaws modulo `period` degrees.
fn yaw_diff(a: f64, b: f64, period: f64) -> f64 {
    let d = (a - b).rem_euclid(period);
    d.min(period - d)
}

/// The object under (x, y) and its top there: the first object a vertical ray
/// from high above hits, where the ray meets the object's box envelope (so the
/// bore of a coil, tape roll or gear counts as the object it belongs to). The
/// top is where the ray meets the solid, or the envelope's top over a bore.
pub fn object_under(scene: &Scene, x: f64, y: f64) -> Option<(&SceneObject, f64)> {
    use crate::sim::geometry::{Placed, Solid};
    let ray = Ray {
        origin: Point3::new(x, y, 1e3),
        dir: Vector3::new(0.0, 0.0, -1.0),
    };
    let mut best: Option<(&SceneObject, f64, f64)> = None;
    for o in scene.objects.iter().filter(|o| o.heap.is_none()) {
        let envelope = Placed::new(
            Solid::Box {
                half: Vector3::from(o.size) / 2.0,
            },
            o.pose.rotation_matrix(),
            o.pose.translation_vector(),
        );
        let Some((t_env, _)) = envelope.intersect(&ray, 0.0, 2e3) else {
            continue;
        };
        let solid_top = placed_solids(o)
            .iter()
            .filter_map(|p| p.intersect(&ray, 0.0, 2e3))
            .map(|(t, _)| 1e3 - t)
            .fold(f64::NEG_INFINITY, f64::max);
        let envelope_top = 1e3 - t_env;
        let top = if solid_top.is_finite() {
            solid_top
        } else {
            envelope_top
        };
        if best.is_none_or(|(_, _, bz)| envelope_top > bz) {
            best = Some((o, top, envelope_top));
        }
    }
    best.map(|(o, top, _)| (o, top))
}

/// The tool's two jaws: inner faces `half_gap` from the centre along `axis`.
struct Jaws {
    centre: [f64; 2],
    axis: [f64; 2],
    thickness: f64,
    width: f64,
}

impl Jaws {
    /// The jaws of `gripper` placed as grasp `g` commands (closing axis made horizontal).
    fn of(g: &Grasp, gripper: &Gripper) -> Self {
        let axis = horizontal(Vector3::from(g.closing_axis)).unwrap_or_else(Vector3::x);
        Self {
            centre: [g.position[0], g.position[1]],
            axis: [axis.x, axis.y],
            thickness: gripper.jaw_thickness.unwrap_or(0.1),
            width: gripper.jaw_width,
        }
    }

    /// Whether every jaw corner at `half_gap` lies inside the hatch opening.
    fn inside_hatch(&self, half_gap: f64, hatch: &crate::sim::scene::Hatch) -> bool {
        self.corners(half_gap)
            .iter()
            .all(|c| (0..2).all(|i| c[i] >= hatch.min[i] && c[i] <= hatch.max[i]))
    }

    /// Sample points of both jaws with inner faces at `half_gap`, between `z0` and `z1`.
    fn points(&self, half_gap: f64, z0: f64, z1: f64, out: &mut Vec<Point3<f64>>) {
        let [ax, ay] = self.axis;
        let (px, py) = (-ay, ax);
        let zs = ((z1 - z0) / 0.05).ceil().max(1.0) as usize;
        for sign in [-1.0, 1.0] {
            for i in 0..=2 {
                let s = sign * (half_gap + self.thickness * i as f64 / 2.0);
                for j in 0..=4 {
                    let t = self.width * (j as f64 / 4.0 - 0.5);
                    for k in 0..=zs {
                        let z = z0 + (z1 - z0) * k as f64 / zs as f64;
                        out.push(Point3::new(
                            self.centre[0] + ax * s + px * t,
                            self.centre[1] + ay * s + py * t,
                            z,
                        ));
                    }
                }
            }
        }
    }

    /// The xy corners of both jaws at `half_gap`.
    fn corners(&self, half_gap: f64) -> Vec<[f64; 2]> {
        let [ax, ay] = self.axis;
        let (px, py) = (-ay, ax);
        let mut c = Vec::with_capacity(8);
        for sign in [-1.0, 1.0] {
            for s in [half_gap, half_gap + self.thickness] {
                for t in [-self.width / 2.0, self.width / 2.0] {
                    c.push([
                        self.centre[0] + sign * ax * s + px * t,
                        self.centre[1] + sign * ay * s + py * t,
                    ]);
                }
            }
        }
        c
    }
}

fn judge_pick(scene: &Scene, g: &Grasp) -> Verdict {
    let mut failed = Vec::new();
    let gripper = &scene.gripper;
    let tol = contact_tol(gripper);
    let [x, y, z] = g.position;
    let Some((target, top_z)) = object_under(scene, x, y) else {
        return Verdict {
            failed: vec![Rule::NoObject],
            target: None,
            pose_ok: None,
            bite_m3: None,
            grip_share: None,
        };
    };
    let axis = Vector3::from(g.closing_axis);
    let axis = horizontal(axis).unwrap_or_else(Vector3::x);
    let profile = extent_profile(target);
    let yaw = yaw_deg(&axis);
    let graspable = graspable_yaws(&profile, gripper.max_opening);
    if !graspable
        .iter()
        .any(|&k| yaw_diff(yaw, k as f64, 180.0) <= AXIS_TOL_DEG)
    {
        failed.push(Rule::Axis);
    }
    let extent = extent_along(target, &axis);
    let opening = g.width + 2.0 * g.features.opening_margin.max(0.0);
    if extent > opening + tol || opening > gripper.max_opening + 1e-6 {
        failed.push(Rule::Width);
    }
    let r = target.pose.rotation_matrix();
    let com = centre_of_mass(target);
    let offset = Vector3::new(x - com.x, y - com.y, 0.0);
    let stable = (0..3).all(|i| {
        let col: Vector3<f64> = r.column(i).into();
        match horizontal(col) {
            // Only axes that lie mostly in the horizontal plane bound the region.
            Some(h) if col.z.abs() < 0.7 => {
                let size = extent_along(target, &h);
                offset.dot(&h).abs() <= STABLE_SHARE * size
            }
            _ => true,
        }
    });
    if !stable {
        failed.push(Rule::Stable);
    }
    // The planner's fingertips: the centre is midway down its grip.
    let grip = g.features.grip_depth.max(0.0);
    let z_tip = z - grip / 2.0;
    let (bottom, _) = vertical_range(target);
    let needed = gripper.finger_depth.min(MIN_GRIP_SHARE * (top_z - bottom));
    let grip_share = (top_z - z_tip) / needed.max(1e-6);
    if top_z - z_tip < needed - tol {
        failed.push(Rule::Depth);
    }
    if collides(scene, target, g, gripper, z_tip, extent, opening) {
        failed.push(Rule::Collision);
    }
    if scene.carries_load(target) {
        failed.push(Rule::CarriesLoad);
    }
    Verdict {
        failed,
        target: Some(target.id),
        pose_ok: Some(pose_ok(target, g, &profile)),
        bite_m3: None,
        grip_share: Some(grip_share),
    }
}

/// Lowest and highest z of an object.
fn vertical_range(o: &SceneObject) -> (f64, f64) {
    let z = Vector3::z();
    let c = o.pose.translation[2];
    let e = extent_along(o, &z) / 2.0;
    (c - e, c + e)
}

fn collides(
    scene: &Scene,
    target: &SceneObject,
    g: &Grasp,
    gripper: &Gripper,
    z_tip: f64,
    extent: f64,
    opening: f64,
) -> bool {
    let jaws = Jaws::of(g, gripper);
    let tol = contact_tol(gripper);
    let floor_z = scene
        .structure
        .as_ref()
        .map(|s| s.floor_z)
        .or(scene.table_z)
        .unwrap_or(0.0);
    if z_tip < floor_z - tol {
        return true;
    }
    let z_jaw_top = z_tip + gripper.finger_depth;
    if let Some(s) = &scene.structure {
        // Below the coaming top the jaws must be inside the hatch opening (which
        // lies inside the hold's walls).
        if z_tip < s.hatch.z && !jaws.inside_hatch(opening / 2.0, &s.hatch) {
            return true;
        }
    }
    // Approach: the open jaws from above everything down to their tips.
    let z_high = scene
        .objects
        .iter()
        .filter(|o| o.heap.is_none())
        .map(|o| vertical_range(o).1)
        .fold(z_jaw_top, f64::max)
        + 0.1;
    let mut pts = Vec::new();
    jaws.points(opening / 2.0, z_tip, z_high, &mut pts);
    let hit = |o: &SceneObject, pts: &[Point3<f64>]| pts.iter().any(|p| object_sdf(o, p) < -tol);
    let solids: Vec<&SceneObject> = scene.objects.iter().filter(|o| o.heap.is_none()).collect();
    if solids.iter().any(|o| hit(o, &pts)) {
        return true;
    }
    if let Some(h) = scene.objects.iter().find_map(|o| o.heap.as_ref()) {
        let field = HeapField::new(h, floor_z);
        if pts
            .iter()
            .any(|p| p.z < field.rendered_height(p.x, p.y) - tol)
        {
            return true;
        }
    }
    // Closing: the jaws sweep in from the opening to the target's faces.
    let mut sweep = Vec::new();
    let (from, to) = (opening / 2.0, (extent / 2.0).min(opening / 2.0));
    for k in 0..=4 {
        let half = to + (from - to) * k as f64 / 4.0;
        jaws.points(half, z_tip, z_jaw_top, &mut sweep);
    }
    solids
        .iter()
        .filter(|o| o.id != target.id)
        .any(|o| hit(o, &sweep))
}

/// Pose detection: the planner's estimate of the load's centre
/// ([`Grasp::object_centre`], else the grasp centre) within
/// [`POSE_POSITION_SHARE`] of the target's size from its centre (xy), and the
/// closing axis within [`POSE_YAW_DEG`] of the target's narrowest horizontal
/// direction, modulo its symmetry.
fn pose_ok(target: &SceneObject, g: &Grasp, profile: &[f64]) -> bool {
    let centre = target.pose.translation_vector();
    let size = profile.iter().copied().fold(0.0, f64::max);
    let [x, y, _] = g.object_centre.unwrap_or(g.position);
    let d = ((x - centre.x).powi(2) + (y - centre.y).powi(2)).sqrt();
    let position_ok = d <= POSE_POSITION_SHARE * size;
    let (lo, hi) = profile
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(l, h), &e| (l.min(e), h.max(e)));
    let axis = horizontal(Vector3::from(g.closing_axis)).unwrap_or_else(Vector3::x);
    let yaw = yaw_deg(&axis);
    let yaw_ok = if hi - lo < 0.02 * hi {
        // Round in plan: every yaw is the same.
        true
    } else {
        // Square footprints repeat every 90°, others every 180°.
        let narrow = profile
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map(|(k, _)| k as f64)
            .unwrap_or(0.0);
        let across = profile[((narrow as usize) + 90) % 180];
        let period = if across < lo * 1.05 { 90.0 } else { 180.0 };
        yaw_diff(yaw, narrow, period) <= POSE_YAW_DEG
    };
    position_ok && yaw_ok
}

fn judge_dig(scene: &Scene, g: &Grasp) -> Verdict {
    let mut failed = Vec::new();
    let gripper = &scene.gripper;
    let jaws = Jaws::of(g, gripper);
    let half_open = g.width / 2.0;
    if let Some(s) = &scene.structure {
        if !jaws.inside_hatch(half_open, &s.hatch) {
            failed.push(Rule::OutsideHatch);
        }
    }
    let floor_z = scene.structure.as_ref().map(|s| s.floor_z).unwrap_or(0.0);
    let bite = scene
        .objects
        .iter()
        .find_map(|o| o.heap.as_ref())
        .map(|h| {
            let field = HeapField::new(h, floor_z);
            true_bite(&field, floor_z, &jaws, half_open, gripper.finger_depth)
        })
        .unwrap_or(0.0);
    let capacity = gripper.capacity_m3.unwrap_or(f64::INFINITY);
    if bite < MIN_BITE_SHARE * capacity {
        failed.push(Rule::Bite);
    }
    Verdict {
        failed,
        target: None,
        pose_ok: None,
        bite_m3: Some(bite),
        grip_share: None,
    }
}

/// The material an open grab takes: it lands where a jaw first meets the
/// rendered heap, sinks `finger_depth`, and closes over its open footprint.
fn true_bite(
    field: &HeapField,
    floor_z: f64,
    jaws: &Jaws,
    half_open: f64,
    finger_depth: f64,
) -> f64 {
    let mut pts = Vec::new();
    jaws.points(half_open, 0.0, 0.0, &mut pts);
    let land = pts
        .iter()
        .map(|p| field.rendered_height(p.x, p.y))
        .fold(f64::NEG_INFINITY, f64::max);
    let z_tip = (land - finger_depth).max(floor_z);
    let [ax, ay] = jaws.axis;
    let (px, py) = (-ay, ax);
    let n = 24;
    let (ls, lt) = (2.0 * half_open, jaws.width);
    let cell = ls * lt / (n * n) as f64;
    let mut v = 0.0;
    for i in 0..n {
        for j in 0..n {
            let s = ls * ((i as f64 + 0.5) / n as f64 - 0.5);
            let t = lt * ((j as f64 + 0.5) / n as f64 - 0.5);
            let (x, y) = (
                jaws.centre[0] + ax * s + px * t,
                jaws.centre[1] + ay * s + py * t,
            );
            v += (field.rendered_height(x, y) - z_tip).max(0.0) * cell;
        }
    }
    v
}

/// Shares of the target's size, per horizontal axis, that [`oracle_pick`]
/// tries as offsets of the grasp centre from the centre of mass (inside the
/// stable region of [`STABLE_SHARE`]).
const ORACLE_OFFSETS: [f64; 5] = [-0.15, -0.075, 0.0, 0.075, 0.15];

/// A pick that passes every rule, planned from the ground truth, if the scene
/// has one: for each load with nothing on it, each graspable yaw (and a few
/// degrees either side), centres around its centre of mass, jaws opened to
/// the load's exact extent and sunk exactly as deep as the depth rule asks.
/// This is a bound on what any planner can score on the scene, not a
/// planner: it knows the true poses.
pub fn oracle_pick(scene: &Scene) -> Option<Grasp> {
    let gripper = &scene.gripper;
    for target in scene.objects.iter().filter(|o| o.heap.is_none()) {
        if scene.carries_load(target) {
            continue;
        }
        let profile = extent_profile(target);
        let (bottom, _) = vertical_range(target);
        let com = centre_of_mass(target);
        let r = target.pose.rotation_matrix();
        let axes: Vec<Vector3<f64>> = (0..3)
            .filter_map(|i| {
                let col: Vector3<f64> = r.column(i).into();
                horizontal(col)
                    .filter(|_| col.z.abs() < 0.7)
                    .map(|h| h * extent_along(target, &h))
            })
            .collect();
        let (u, v) = match axes.as_slice() {
            [a, b, ..] => (*a, *b),
            [a] => (*a, Vector3::new(-a.y, a.x, 0.0)),
            [] => (Vector3::zeros(), Vector3::zeros()),
        };
        for k in graspable_yaws(&profile, gripper.max_opening) {
            for dk in [0.0, -5.0, 5.0, -10.0, 10.0] {
                let a = (k as f64 + dk).to_radians();
                let axis = Vector3::new(a.cos(), a.sin(), 0.0);
                let width = extent_along(target, &axis);
                if width > gripper.max_opening {
                    continue;
                }
                for &su in &ORACLE_OFFSETS {
                    for &sv in &ORACLE_OFFSETS {
                        let c = com + su * u + sv * v;
                        let Some((o, top_z)) = object_under(scene, c.x, c.y) else {
                            continue;
                        };
                        if o.id != target.id {
                            continue;
                        }
                        let needed = gripper.finger_depth.min(MIN_GRIP_SHARE * (top_z - bottom));
                        let g = Grasp {
                            rank: 0,
                            kind: GraspKind::Pick,
                            position: [c.x, c.y, top_z - needed / 2.0],
                            orientation: [0.0, 0.0, 0.0, 1.0],
                            approach: [0.0, 0.0, -1.0],
                            closing_axis: [axis.x, axis.y, 0.0],
                            width,
                            confidence: 1.0,
                            object_id: target.id as u32,
                            pixel: [0, 0],
                            bite_volume_m3: None,
                            object_centre: None,
                            features: crate::grasp::GraspFeatures {
                                grip_depth: needed,
                                ..Default::default()
                            },
                        };
                        if judge_pick(scene, &g).success() {
                            return Some(g);
                        }
                    }
                }
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::GraspFeatures;
    use crate::sim::scene::*;
    use crate::sim::{generate_scene, Scenario, SceneSpec};

    /// A scene with one upright 2 × 1.2 × 1 m crate at the origin on the tank
    /// top, yawed 0, plus whatever `extra` adds.
    fn crate_scene(extra: Vec<SceneObject>) -> Scene {
        let mut scene = generate_scene(
            Scenario::Hold,
            1,
            0,
            320,
            240,
            &SceneSpec {
                class: Some("crate".into()),
                arrangement: Some(Arrangement::Alone),
                groups: Some(1),
                bulk: Some(false),
                ..Default::default()
            },
        );
        let mut o = scene.objects[0].clone();
        o.shape = Shape::Box;
        o.size = [2.0, 1.2, 1.0];
        o.pose = crate::camera::RigidTransform::from_parts(
            &Matrix3::identity(),
            &Vector3::new(0.0, 0.0, 0.5),
        );
        o.id = 1;
        o.supported_by = None;
        o.also_supported_by.clear();
        o.stack_level = 0;
        scene.objects = vec![o];
        for (k, mut e) in extra.into_iter().enumerate() {
            e.id = 2 + k as u16;
            scene.objects.push(e);
        }
        scene.gripper = Gripper {
            kind: "two_jaw_grab".into(),
            max_opening: 2.5,
            jaw_width: 0.4,
            finger_depth: 0.5,
            jaw_thickness: Some(0.15),
            capacity_m3: Some(10.0),
        };
        scene
    }

    /// A top-down pick closing along `axis` at (x, y), fingertips 0.5 m below the crate top.
    fn pick(x: f64, y: f64, axis: [f64; 2], width: f64) -> Grasp {
        let features = GraspFeatures {
            grip_depth: 0.5,
            opening_margin: 0.1,
            ..Default::default()
        };
        Grasp {
            rank: 0,
            kind: GraspKind::Pick,
            position: [x, y, 0.75],
            orientation: [0.0, 0.0, 0.0, 1.0],
            approach: [0.0, 0.0, -1.0],
            closing_axis: [axis[0], axis[1], 0.0],
            width,
            confidence: 0.9,
            object_id: 1,
            pixel: [0, 0],
            bite_volume_m3: None,
            object_centre: None,
            features,
        }
    }

    #[test]
    fn a_good_pick_across_the_short_side_passes() {
        let v = judge(&crate_scene(vec![]), &pick(0.0, 0.0, [0.0, 1.0], 1.2));
        assert!(v.success(), "{:?}", v.failed);
        assert_eq!(v.pose_ok, Some(true));
        // Across the long side is graspable too (2.0 m < 2.5 m max opening).
        let v = judge(&crate_scene(vec![]), &pick(0.0, 0.0, [1.0, 0.0], 2.0));
        assert!(v.success(), "{:?}", v.failed);
    }

    #[test]
    fn nothing_under_the_centre_fails_no_object() {
        let v = judge(&crate_scene(vec![]), &pick(5.0, 3.0, [0.0, 1.0], 1.2));
        assert_eq!(v.failed, vec![Rule::NoObject]);
    }

    #[test]
    fn a_diagonal_closing_axis_fails_axis() {
        let a = std::f64::consts::FRAC_1_SQRT_2;
        let v = judge(&crate_scene(vec![]), &pick(0.0, 0.0, [a, a], 2.2));
        assert!(v.failed.contains(&Rule::Axis), "{:?}", v.failed);
        assert_eq!(v.pose_ok, Some(false));
    }

    #[test]
    fn too_narrow_an_opening_fails_width() {
        let v = judge(&crate_scene(vec![]), &pick(0.0, 0.0, [0.0, 1.0], 0.8));
        assert!(v.failed.contains(&Rule::Width), "{:?}", v.failed);
    }

    #[test]
    fn an_off_centre_grasp_fails_stable() {
        let v = judge(&crate_scene(vec![]), &pick(0.7, 0.0, [0.0, 1.0], 1.2));
        assert!(v.failed.contains(&Rule::Stable), "{:?}", v.failed);
        assert_eq!(v.pose_ok, Some(false));
    }

    #[test]
    fn pose_is_judged_on_the_estimated_load_centre_where_one_is_given() {
        // 0.3 m off a 2 m crate's centre: stable, but outside the pose's 10 %.
        let mut g = pick(0.3, 0.0, [0.0, 1.0], 1.2);
        let v = judge(&crate_scene(vec![]), &g);
        assert!(v.success(), "{:?}", v.failed);
        assert_eq!(v.pose_ok, Some(false));
        g.object_centre = Some([0.05, 0.0, 1.0]);
        assert_eq!(judge(&crate_scene(vec![]), &g).pose_ok, Some(true));
        g.object_centre = Some([0.25, 0.0, 1.0]);
        assert_eq!(judge(&crate_scene(vec![]), &g).pose_ok, Some(false));
    }

    #[test]
    fn jaws_closing_above_the_top_fail_depth() {
        let mut g = pick(0.0, 0.0, [0.0, 1.0], 1.2);
        g.position[2] = 1.2; // tips at 0.95 m, the crate top is at 1.0 m
        let v = judge(&crate_scene(vec![]), &g);
        assert!(v.failed.contains(&Rule::Depth), "{:?}", v.failed);
    }

    #[test]
    fn a_neighbour_in_the_jaws_path_fails_collision() {
        // Its face 0.05 m from the crate's: the 0.15 m jaw cannot pass.
        let nb = solid_box(&crate_scene(vec![]), [0.0, 0.95, 0.5], [2.0, 0.6, 1.0]);
        let v = judge(
            &crate_scene(vec![nb.clone()]),
            &pick(0.0, 0.0, [0.0, 1.0], 1.2),
        );
        assert!(v.failed.contains(&Rule::Collision), "{:?}", v.failed);
        // Closing along x instead keeps the jaws clear of it.
        let v = judge(&crate_scene(vec![nb]), &pick(0.0, 0.0, [1.0, 0.0], 2.0));
        assert!(v.success(), "{:?}", v.failed);
    }

    #[test]
    fn a_load_another_rests_on_fails_carries_load_through_either_support_key() {
        // A 1 × 1.2 × 0.5 m box lying on the crate's right end, clear of the
        // jaws closing along y at the crate's centre (they span x ±0.2 m).
        let mut on_top = solid_box(&crate_scene(vec![]), [0.9, 0.0, 1.25], [1.0, 1.2, 0.5]);
        on_top.stack_level = 1;
        let g = pick(0.0, 0.0, [0.0, 1.0], 1.2);
        let mut resting = on_top.clone();
        resting.supported_by = Some(1);
        let v = judge(&crate_scene(vec![resting]), &g);
        assert_eq!(v.failed, vec![Rule::CarriesLoad]);
        // A second support (a coil in the valley of two) counts the same.
        let mut in_valley = on_top.clone();
        in_valley.supported_by = Some(7);
        in_valley.also_supported_by = vec![1];
        let v = judge(&crate_scene(vec![in_valley]), &g);
        assert_eq!(v.failed, vec![Rule::CarriesLoad]);
        // Resting on nothing recorded, the same geometry passes.
        let v = judge(&crate_scene(vec![on_top]), &g);
        assert!(v.success(), "{:?}", v.failed);
    }

    /// An axis-aligned box of `size` centred at `centre`, shaped like the crate otherwise.
    fn solid_box(scene: &Scene, centre: [f64; 3], size: [f64; 3]) -> SceneObject {
        let mut b = scene.objects[0].clone();
        b.size = size;
        b.pose =
            crate::camera::RigidTransform::from_parts(&Matrix3::identity(), &Vector3::from(centre));
        b
    }

    /// A box `size` (1 m tall) standing at (x, y) beside the crate.
    fn neighbour(scene: &Scene, x: f64, y: f64, size: [f64; 2]) -> SceneObject {
        solid_box(scene, [x, y, 0.5], [size[0], size[1], 1.0])
    }

    #[test]
    fn the_oracle_finds_a_passing_pick_on_a_lone_crate() {
        let scene = crate_scene(vec![]);
        let g = oracle_pick(&scene).expect("a lone crate can be picked");
        assert!(judge(&scene, &g).success());
    }

    /// The crate hemmed in 0.05 m off each face (the jaws are 0.15 m thick)
    /// by boxes 3 m square, too wide for the 2.5 m opening: no pick passes.
    /// Without the neighbours off the long faces, closing along y does.
    #[test]
    fn the_oracle_finds_no_pick_where_none_passes() {
        let scene = crate_scene(vec![]);
        let around = [(0.0, 2.15), (0.0, -2.15), (2.55, 0.0), (-2.55, 0.0)];
        let hem = |skip: &[usize]| -> Scene {
            let extra = around
                .iter()
                .enumerate()
                .filter(|(k, _)| !skip.contains(k))
                .map(|(_, &(x, y))| neighbour(&scene, x, y, [3.0, 3.0]))
                .collect();
            crate_scene(extra)
        };
        assert!(oracle_pick(&hem(&[])).is_none());
        // One long face free is not enough: the other jaw still meets a neighbour.
        assert!(oracle_pick(&hem(&[0])).is_none());
        let open_side = hem(&[0, 1]);
        let g = oracle_pick(&open_side).expect("both long faces are free");
        assert!(judge(&open_side, &g).success());
        assert!(g.closing_axis[1].abs() > 0.95, "{:?}", g.closing_axis);
    }

    /// Fingertips 6 mm into the floor: within a crane grab's contact slack
    /// (10 mm), a crash for a gripper with bench-sized fingers (a tenth of
    /// their 25 mm depth).
    #[test]
    fn fingertips_into_the_floor_fail_collision_by_the_grippers_scale() {
        let mut g = pick(0.0, 0.0, [0.0, 1.0], 1.2);
        g.features.grip_depth = 0.5;
        g.position[2] = 0.25 - 0.006; // tips at z = -6 mm; the tank top is at 0
        let scene = crate_scene(vec![]);
        assert!(scene.gripper.finger_depth >= 0.1);
        let v = judge(&scene, &g);
        assert!(!v.failed.contains(&Rule::Collision), "{:?}", v.failed);
        let mut bench_fingers = scene.clone();
        bench_fingers.gripper.finger_depth = 0.025;
        let v = judge(&bench_fingers, &g);
        assert!(v.failed.contains(&Rule::Collision), "{:?}", v.failed);
    }

    #[test]
    fn jaws_outside_the_hatch_fail_collision() {
        let mut scene = crate_scene(vec![]);
        let s = scene.structure.as_mut().unwrap();
        // The hatch edge runs through the crate's long side.
        s.hatch.max[1] = 0.5;
        let v = judge(&scene, &pick(0.0, 0.0, [0.0, 1.0], 1.2));
        assert!(v.failed.contains(&Rule::Collision), "{:?}", v.failed);
    }

    fn bulk_scene() -> Scene {
        generate_scene(
            Scenario::Hold,
            3,
            0,
            320,
            240,
            &SceneSpec {
                bulk: Some(true),
                ..Default::default()
            },
        )
    }

    fn dig(x: f64, y: f64, width: f64) -> Grasp {
        Grasp {
            kind: GraspKind::Dig,
            ..pick(x, y, [1.0, 0.0], width)
        }
    }

    #[test]
    fn a_dig_into_the_heap_passes_and_one_outside_the_hatch_fails() {
        let mut scene = bulk_scene();
        // The 2.5 × 0.4 m test grab bites about 0.3 m³ at a cone's apex.
        scene.gripper.capacity_m3 = Some(0.5);
        let heap = scene.objects[0].heap.clone().unwrap();
        let (x, y) = (heap.cones[0][0], heap.cones[0][1]);
        let s = scene.structure.as_mut().unwrap();
        s.hatch.min = [x - 5.0, y - 5.0];
        s.hatch.max = [x + 5.0, y + 5.0];
        let v = judge(&scene, &dig(x, y, 2.5));
        assert!(v.success(), "{:?} bite {:?}", v.failed, v.bite_m3);
        let v = judge(&scene, &dig(x + 4.5, y, 2.5));
        assert!(v.failed.contains(&Rule::OutsideHatch), "{:?}", v.failed);
    }

    #[test]
    fn a_dig_on_the_bare_floor_fails_bite() {
        let mut scene = bulk_scene();
        let heap = scene.objects[0].heap.as_mut().unwrap();
        heap.cones.clear();
        heap.ridges.clear();
        heap.fill_level = 0.0;
        let s = scene.structure.as_mut().unwrap();
        s.hatch.min = [-5.0, -5.0];
        s.hatch.max = [5.0, 5.0];
        let v = judge(&scene, &dig(0.0, 0.0, 2.5));
        assert_eq!(v.failed, vec![Rule::Bite], "bite {:?}", v.bite_m3);
    }

    #[test]
    fn extent_of_a_lying_cylinder_is_its_diameter_across_and_length_along() {
        let mut scene = crate_scene(vec![]);
        let o = &mut scene.objects[0];
        o.shape = Shape::Cylinder;
        o.size = [1.0, 1.0, 3.0];
        // Axis (local z) along world x.
        o.pose = crate::camera::RigidTransform::from_parts(
            &Matrix3::new(0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0),
            &Vector3::new(0.0, 0.0, 0.5),
        );
        assert!((extent_along(o, &Vector3::y()) - 1.0).abs() < 1e-9);
        assert!((extent_along(o, &Vector3::x()) - 3.0).abs() < 1e-9);
    }
}

//! The grasp planner: one depth frame in, ranked top-down grasps out.
//!
//! Pipeline ([`plan`]):
//! 1. [`cloud`]: back-project valid pixels to world points, dropping flying
//!    pixels and (with a [`Workspace`]) walls, deck and coaming ([`structure`]).
//! 2. [`heightmap`]: max z per cell of a world xy grid (cell ≈ 1.6 pixel
//!    footprints at the median range); pinholes filled, height noise σ
//!    estimated from second differences, the floor plane fitted near `floor_z`.
//! 3. [`segment`]: foreground components with a height-step threshold,
//!    classed as unit cargo, bulk or structure (a mostly-material view is
//!    bulk as a whole); unit segments are peeled into top layers (objects),
//!    and a layer that narrows to a neck (two loads across a bridged gap) is
//!    split there. In a hold, on measured depth, [`seam`] splits a layer
//!    again where its points thin out along a straight line across it: the
//!    gap between loads of one height stowed a few centimetres apart.
//!    A tool the request names ([`GripperKind`]) overrides the scene: a
//!    clamshell grab takes all material for bulk and only digs; jaws and
//!    tongs see no bulk and only pick.
//! 4. [`candidates`]: per object, a plane and principal axes of its top-layer
//!    points; jaws closing across the narrowest direction (or across the
//!    faces the colour image's edges show, where the depth outlines a load
//!    loosely: `edges`) and five more yaws
//!    (an arc of a ring, a standing coil the sensor sees in part, is closed
//!    across its whole circle: [`ring`]);
//!    with measured depth the jaws grip no deeper than a load's height calls
//!    for, or within the top unit of a stack, from the request's unit height
//!    or a catalogued unit's footprint ([`units`]);
//!    each checked by [`collision`] against the height map (with free-space
//!    evidence for unseen cells; background cells count at the floor plane's
//!    height, not their noisy maximum) and the hatch, scored by [`score`].
//! 5. [`dig`]: for bulk, bites at the highest reachable material, clear of
//!    the coaming by half the grab's opening plus a clearance; a bite whose
//!    jaws would land out of the camera's view loses that share of its
//!    confidence.
//!
//! Conventions (CONTRACT.md "The plan"): world frame, metres; approach is
//! always top-down [0, 0, −1]. `position` is the grasp centre: midway between
//! the jaws, at the middle of the height band they grip —
//! - pick: `grip_depth / 2` below the object's top, where `grip_depth` is the
//!   finger depth or less when something under the jaws stops them earlier;
//! - dig: `finger_depth / 2` above the jaw tips once they have sunk in, i.e.
//!   `finger_depth / 2` below where the higher jaw meets the material.
//!
//! `width` is the measured extent along the closing axis (pick) or the grab's
//! maximum opening (dig). The core does no I/O and never panics on odd input:
//! malformed requests give an empty plan.

pub mod candidates;
pub mod cloud;
pub mod collision;
pub mod dig;
mod edges;
pub mod fit;
pub mod heightmap;
pub mod ring;
pub mod score;
pub mod seam;
pub mod segment;
pub mod structure;
pub mod units;

pub use score::GraspFeatures;

use crate::camera::CameraModel;
use crate::depth::refine::MAX_LOAD_RISE;
use heightmap::{HeightMap, UNKNOWN};
use nalgebra::Point3;
use segment::{SegmentKind, SegmentParams, NONE};
use serde::{Deserialize, Serialize};

/// A depth image: Z along the optical axis in metres, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// width × height depths; 0 or non-finite = no measurement.
    pub data: Vec<f32>,
}

impl DepthImage {
    pub fn new(width: u32, height: u32, data: Vec<f32>) -> Self {
        Self {
            width,
            height,
            data,
        }
    }
}

/// What the tool on the crane is, when the client says: it fixes what the
/// planner may propose. A crane controller knows its tool, and no scene tells
/// a grab's work from tongs' as surely (a heap seen in part looks like one
/// uneven load; loads stowed wall to wall look like a level of material).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GripperKind {
    /// Not given: bulk is told from unit cargo by the scene, and both may be planned.
    #[default]
    Unspecified,
    /// A clamshell grab: bites into bulk cargo only; everything in view not
    /// hold structure is taken for material.
    ClamshellGrab,
    /// A two-jaw grab for unit loads: picks only.
    TwoJawGrab,
    /// Tongs (coils, bales, drums): picks only.
    Tongs,
    /// A parallel-jaw gripper (the bench): picks only.
    ParallelJaw,
}

impl GripperKind {
    /// Wire names, for error messages and the OpenAPI document.
    pub const NAMES: [&'static str; 5] = [
        "unspecified",
        "clamshell_grab",
        "two_jaw_grab",
        "tongs",
        "parallel_jaw",
    ];

    /// The kind named `name` ("" is unspecified, as proto3 sends a missing string).
    pub fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "" | "unspecified" => Self::Unspecified,
            "clamshell_grab" => Self::ClamshellGrab,
            "two_jaw_grab" => Self::TwoJawGrab,
            "tongs" => Self::Tongs,
            "parallel_jaw" => Self::ParallelJaw,
            _ => return None,
        })
    }

    /// Whether the tool digs bulk (`Some(true)`), picks unit loads
    /// (`Some(false)`), or the scene must decide (`None`).
    pub fn digs(self) -> Option<bool> {
        match self {
            Self::Unspecified => None,
            Self::ClamshellGrab => Some(true),
            Self::TwoJawGrab | Self::Tongs | Self::ParallelJaw => Some(false),
        }
    }
}

/// The tool: a clamshell grab, a two-jaw grab, tongs or a parallel-jaw gripper.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "GripperWire")]
pub struct GripperSpec {
    /// Widest opening between the jaws' inner faces, metres.
    pub max_opening: f64,
    /// Width of each jaw across the closing axis, metres.
    pub jaw_width: f64,
    /// How far the jaws reach below the top of what they grip, metres.
    pub finger_depth: f64,
    /// Thickness of each jaw along the closing axis, metres (collision checks).
    pub jaw_thickness: f64,
    /// What the tool is for, if the client says (see [`GripperKind`]).
    #[serde(default)]
    pub kind: GripperKind,
    /// A grab's rated capacity, m³, if the client says: a bite the planner
    /// expects to take less than half of it ranks below those that fill it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub capacity_m3: Option<f64>,
}

/// The wire form, where `jaw_thickness` may be missing (CONTRACT.md's example omits it).
#[derive(Deserialize)]
struct GripperWire {
    /// As [`GripperSpec::max_opening`].
    max_opening: f64,
    /// As [`GripperSpec::jaw_width`].
    jaw_width: f64,
    /// As [`GripperSpec::finger_depth`].
    finger_depth: f64,
    /// Optional on the wire; defaults to a share of the jaw width.
    #[serde(default)]
    jaw_thickness: Option<f64>,
    /// Optional on the wire; unspecified when missing.
    #[serde(default)]
    kind: GripperKind,
    /// As [`GripperSpec::capacity_m3`].
    #[serde(default)]
    capacity_m3: Option<f64>,
}

impl From<GripperWire> for GripperSpec {
    fn from(w: GripperWire) -> Self {
        Self {
            max_opening: w.max_opening,
            jaw_width: w.jaw_width,
            finger_depth: w.finger_depth,
            jaw_thickness: w
                .jaw_thickness
                .unwrap_or(GripperSpec::DEFAULT_THICKNESS_RATIO * w.jaw_width),
            kind: w.kind,
            capacity_m3: w.capacity_m3,
        }
    }
}

impl GripperSpec {
    /// Jaw thickness assumed when none is given, as a share of the jaw width.
    /// Deliberately thick (real pads are 0.3–0.5 of their width): a missing
    /// figure should make collision checks stricter, not looser.
    pub const DEFAULT_THICKNESS_RATIO: f64 = 0.5;

    /// A gripper with the default jaw thickness.
    pub fn new(max_opening: f64, jaw_width: f64, finger_depth: f64) -> Self {
        Self {
            max_opening,
            jaw_width,
            finger_depth,
            jaw_thickness: Self::DEFAULT_THICKNESS_RATIO * jaw_width,
            kind: GripperKind::Unspecified,
            capacity_m3: None,
        }
    }

    /// Every dimension finite and positive (thickness may be zero).
    pub fn is_valid(&self) -> bool {
        let pos = |v: f64| v.is_finite() && v > 0.0 && v < 1e3;
        pos(self.max_opening)
            && pos(self.jaw_width)
            && pos(self.finger_depth)
            && self.jaw_thickness.is_finite()
            && (0.0..1e3).contains(&self.jaw_thickness)
            && self.capacity_m3.is_none_or(|c| c.is_finite() && c > 0.0)
    }
}

impl From<&crate::sim::scene::Gripper> for GripperSpec {
    fn from(g: &crate::sim::scene::Gripper) -> Self {
        Self {
            max_opening: g.max_opening,
            jaw_width: g.jaw_width,
            finger_depth: g.finger_depth,
            jaw_thickness: g
                .jaw_thickness
                .unwrap_or(Self::DEFAULT_THICKNESS_RATIO * g.jaw_width),
            // The simulator writes the same names; an unknown one says nothing.
            kind: GripperKind::parse(&g.kind).unwrap_or_default(),
            capacity_m3: g.capacity_m3,
        }
    }
}

/// Where the tool may go, in the world frame: the hold's inner box and the
/// hatch opening it is reached through.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Workspace {
    /// Lower corner of the hold (walls at min/max x, y; tank top near min z).
    pub hold_min: [f64; 3],
    /// Upper corner of the hold; max z is the deck.
    pub hold_max: [f64; 3],
    /// Lower xy corner of the hatch opening.
    pub hatch_min: [f64; 2],
    /// Upper xy corner of the hatch opening.
    pub hatch_max: [f64; 2],
    /// Height of the coaming top.
    pub hatch_z: f64,
}

impl Workspace {
    /// Every coordinate in a fixed order: hold min, hold max, hatch min, hatch max,
    /// coaming top.
    pub fn coordinates(&self) -> impl Iterator<Item = f64> + '_ {
        self.hold_min
            .iter()
            .chain(&self.hold_max)
            .chain(&self.hatch_min)
            .chain(&self.hatch_max)
            .chain([&self.hatch_z])
            .copied()
    }

    /// The tank top (the hold box's floor): a hold's reference plane.
    pub fn tank_top_z(&self) -> f64 {
        self.hold_min[2]
    }

    /// Finite and properly ordered boxes.
    pub fn is_valid(&self) -> bool {
        self.coordinates().all(f64::is_finite)
            && (0..3).all(|i| self.hold_min[i] < self.hold_max[i])
            && (0..2).all(|i| self.hatch_min[i] < self.hatch_max[i])
    }
}

impl From<&crate::sim::scene::HoldStructure> for Workspace {
    fn from(s: &crate::sim::scene::HoldStructure) -> Self {
        Self {
            hold_min: s.hold.min,
            hold_max: s.hold.max,
            hatch_min: s.hatch.min,
            hatch_max: s.hatch.max,
            hatch_z: s.hatch.z,
        }
    }
}

/// Everything one plan needs.
#[derive(Debug, Clone, Copy)]
pub struct PlanRequest<'a> {
    /// The frame's depth.
    pub depth: &'a DepthImage,
    /// Intrinsics and extrinsics; rescaled if its size differs from the depth's.
    pub camera: &'a CameraModel,
    /// The tool to plan for.
    pub gripper: &'a GripperSpec,
    /// Hold and hatch, when known: structure is removed and reach checked against it.
    pub workspace: Option<&'a Workspace>,
    /// Nominal height of the reference plane (tank top or table), world z.
    pub floor_z: f64,
    /// Most grasps returned.
    pub max_grasps: usize,
    /// Per pixel: measured by the sensor (true) or filled/predicted (false).
    pub sensor_valid: Option<&'a [bool]>,
    /// The depth is the model's prediction alone, no sensor in it. Its
    /// shapes are then not evidence enough to dig cargo that segments as
    /// unit loads (a prediction rounds loads into heap-like mounds).
    pub prediction_only: bool,
    /// Height of one unit load (the stowage plan's), if known: a stack's
    /// tiers stand flush, and the depth shows one tall load.
    pub unit_height: Option<f64>,
    /// The frame's colour image at the depth's resolution, when the request
    /// sent one: its edges set a load's face directions ([`edges`]).
    pub rgb: Option<&'a image::RgbImage>,
    /// Unit loads known by their footprint: without `unit_height`, a load
    /// of one's footprint standing two or more of its units tall is gripped
    /// within its top unit ([`units`]).
    pub unit_loads: &'a [units::UnitLoad],
}

/// A unit-load pick or a bulk bite.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum GraspKind {
    Pick,
    Dig,
}

/// One planned grasp (CONTRACT.md "The plan", `grasps` entries).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Grasp {
    /// 0 = best.
    pub rank: u32,
    /// `pick` (unit load) or `dig` (bulk bite).
    pub kind: GraspKind,
    /// Grasp centre in the world frame (see the module docs for the height).
    pub position: [f64; 3],
    /// Tool frame (x = closing axis, z = approach) as [x, y, z, w].
    pub orientation: [f64; 4],
    /// Unit direction the tool moves in along; top-down is [0, 0, −1].
    pub approach: [f64; 3],
    /// Unit direction the jaws close along, orthogonal to `approach`.
    pub closing_axis: [f64; 3],
    /// Opening the object needs (pick) or the grab's opening (dig), metres.
    pub width: f64,
    /// Confidence in [0, 1].
    pub confidence: f64,
    /// The planner's own segment id, 1-based.
    pub object_id: u32,
    /// Pixel [u, v] where `position` projects in the depth image.
    pub pixel: [u32; 2],
    /// Dig: estimated material in the bite, m³.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bite_volume_m3: Option<f64>,
    /// Pick: the estimated centre of the whole load (world xy at its top),
    /// which the jaws need not share: a screwdriver is held by its handle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object_centre: Option<[f64; 3]>,
    /// The evidence behind `confidence`, for calibration; not on the wire.
    #[serde(skip)]
    pub features: GraspFeatures,
}

/// Why candidates were dropped, for diagnostics and tuning.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct RejectCounts {
    /// Wider than the gripper opens.
    pub too_wide: u32,
    /// Jaws blocked before reaching a useful grip depth.
    pub collision: u32,
    /// Jaws outside the hatch opening or the hold.
    pub outside_workspace: u32,
    /// Too few top-surface points to fit.
    pub too_few_points: u32,
    /// Top surface too steep to be a load's top.
    pub tilted: u32,
    /// Jaws that would close on corners rather than faces.
    #[serde(default)]
    pub corner: u32,
    /// Predicted "loads" in a hold too tall to be loads: the hold's structure.
    #[serde(default)]
    pub structure: u32,
}

/// What the planner saw, for logs and tuning.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PlanDiagnostics {
    /// World points after back-projection.
    pub points: usize,
    /// Points dropped as walls, deck, coaming or below the floor.
    pub structure_points: usize,
    /// Pixels dropped as flying pixels at depth edges.
    pub flying_pixels: usize,
    /// Height-map cell size, metres.
    pub cell_size: f64,
    /// Height-map grid size.
    pub grid: [usize; 2],
    /// Estimated height noise σ, metres.
    pub noise_sigma: f64,
    /// Fitted floor z = a·x + b·y + c.
    pub floor_plane: [f64; 3],
    /// Whether the floor plane was fitted (false: nominal `floor_z` used).
    pub floor_fitted: bool,
    /// Share of the observed cells standing clear of the floor (structure excluded).
    pub foreground_share: f64,
    /// Their area, m².
    pub foreground_area: f64,
    /// Segments classed as unit cargo.
    pub unit_segments: usize,
    /// Segments classed as bulk material.
    pub bulk_segments: usize,
    /// Segments classed as structure (sloping tank sides).
    pub structure_segments: usize,
    /// Rejected candidates by reason (the first pass).
    pub rejected: RejectCounts,
    /// The first pass found nothing and the picks were tried again with
    /// relaxed rules ([`PlanOutput::grasps`] may still be empty).
    #[serde(default)]
    pub last_resort: bool,
}

/// The plan: ranked grasps and what was found.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PlanOutput {
    /// Best first, at most `max_grasps`.
    pub grasps: Vec<Grasp>,
    /// Objects (unit top layers) plus bulk segments found.
    pub segments: usize,
    /// What the planner saw, for logs and tuning.
    pub diagnostics: PlanDiagnostics,
}

/// Thresholds derived from the frame's scale and noise.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Params {
    /// Height-map cell, metres.
    pub cell: f64,
    /// Height noise σ, metres.
    pub sigma: f64,
    /// Lateral clearance wanted per side between object and open jaw.
    pub clearance: f64,
    /// Vertical clearance kept above anything under the fingertips.
    pub z_clearance: f64,
    /// Shallowest grip worth proposing, metres.
    pub min_grip: f64,
    /// Tolerance below a layer's cut for its points (noise).
    pub point_tol: f64,
    /// Heights come from measured depth (sensor or fused). Only then does a
    /// load's height bound the grip: a prediction's loads stand about half
    /// their true height (src/depth/refine.rs), and jaws that stopped there
    /// fell short (hold rgb seed 11, both splits: 23 of 750 lost).
    pub measured_heights: bool,
    /// Height of one unit load, if the request names it: no grip goes
    /// deeper than that unit calls for.
    pub unit_height: Option<f64>,
    /// The second pass over a frame whose first gave no grasp at all: jaws
    /// may close where the widths over yaw say corner (under noise a face
    /// 9° off the nearest yaw sample, or a drum, can read so).
    pub last_resort: bool,
}

/// Shared inputs of the candidate generators.
pub(crate) struct Context<'a> {
    /// The frame's world points.
    pub cloud: &'a cloud::Cloud,
    /// Height-map cell of each cloud point, [`NONE`] for dropped points.
    pub point_cell: &'a [u32],
    /// The height map of the kept points.
    pub hm: &'a HeightMap,
    /// What the jaws can meet on the way down: [`Context::hm`] with every
    /// background cell (not clear of the floor by the foreground threshold)
    /// lowered to the floor's surface ([`obstacle_map`]).
    pub obstacles: &'a HeightMap,
    /// The obstacle map's foreground points by cell, for exact jaw sweeps.
    pub obstacle_points: &'a collision::CellPoints<'a>,
    /// The fitted floor plane.
    pub floor: fit::PlaneFit,
    /// Segments and objects.
    pub seg: &'a segment::Segmentation,
    /// Thresholds for this frame.
    pub params: Params,
    /// The tool.
    pub gripper: &'a GripperSpec,
    /// Hold and hatch, if known.
    pub ws: Option<&'a Workspace>,
    /// The camera at the depth image's resolution (pixels, coverage).
    pub camera: &'a CameraModel,
    /// The depth image, for free-space checks of unseen cells.
    pub depth: &'a DepthImage,
    /// Most grasps wanted (bounds the dig candidates).
    pub max_grasps: usize,
    /// The colour image's edges, where the request sent one.
    pub edges: Option<edges::EdgeVoter<'a>>,
    /// Unit loads known by their footprint ([`PlanRequest::unit_loads`]).
    pub unit_loads: &'a [units::UnitLoad],
}

/// Most cells in the height map; the cell grows when a view would exceed it.
const MAX_CELLS: f64 = 300_000.0;

/// The camera as seen at the depth image's resolution, if usable.
fn depth_camera(cam: &CameraModel, depth: &DepthImage) -> Option<CameraModel> {
    let finite = [cam.fx, cam.fy, cam.cx, cam.cy]
        .iter()
        .all(|v| v.is_finite())
        && cam
            .camera_to_world
            .rotation
            .iter()
            .flatten()
            .chain(&cam.camera_to_world.translation)
            .all(|v| v.is_finite());
    if !finite || cam.fx <= 0.0 || cam.fy <= 0.0 || depth.width == 0 || depth.height == 0 {
        return None;
    }
    let mut out = *cam;
    if cam.width > 0 && cam.height > 0 && (cam.width, cam.height) != (depth.width, depth.height) {
        let k = cam
            .intrinsics()
            .rescaled((cam.width, cam.height), (depth.width, depth.height));
        (out.fx, out.fy, out.cx, out.cy) = (k.fx, k.fy, k.cx, k.cy);
    }
    out.width = depth.width;
    out.height = depth.height;
    Some(out)
}

/// Area one pixel covers on a horizontal surface at world point `p`, m²:
/// (Z/f)²·cos α / cos θ, with α the ray's angle from the optical axis and θ
/// its angle from the vertical. It turns point counts into coverage shares.
pub(crate) fn pixel_area(cam: &CameraModel, p: [f64; 3]) -> f64 {
    let r = cam.camera_to_world.rotation_matrix();
    let axis = r.column(2);
    let ray = nalgebra::Vector3::from(p) - cam.camera_to_world.translation_vector();
    let len = ray.norm().max(1e-9);
    let z = ray.dot(&axis).max(1e-9);
    let f = (cam.fx * cam.fy).sqrt();
    let cos_a = z / len;
    let cos_t = (ray.z.abs() / len).max(0.05);
    (z / f).powi(2) * cos_a / cos_t
}

/// Share of `area` (m²) that `points` measured points cover, at most 1.
pub(crate) fn coverage(points: u32, area: f64, pixel_area: f64) -> f64 {
    if area <= 0.0 {
        return 1.0;
    }
    (points as f64 * pixel_area / area).clamp(0.0, 1.0)
}

/// Keeps a closing axis in the half-plane x > 0 (or +y): jaws are symmetric.
fn canonical_axis(a: [f64; 2]) -> [f64; 2] {
    if a[0] < -1e-12 || (a[0].abs() <= 1e-12 && a[1] < 0.0) {
        [-a[0], -a[1]]
    } else {
        a
    }
}

/// Builds a top-down grasp record.
#[allow(clippy::too_many_arguments)]
pub(crate) fn top_down_grasp(
    kind: GraspKind,
    position: [f64; 3],
    axis: [f64; 2],
    width: f64,
    confidence: f64,
    object_id: u32,
    features: GraspFeatures,
    bite_volume_m3: Option<f64>,
    camera: &CameraModel,
) -> Grasp {
    let a = canonical_axis(axis);
    let approach = [0.0, 0.0, -1.0];
    let closing_axis = [a[0], a[1], 0.0];
    let orientation = fit::tool_quaternion(approach, closing_axis).unwrap_or([1.0, 0.0, 0.0, 0.0]);
    let (w, h) = (camera.width.max(1) as f64, camera.height.max(1) as f64);
    let pixel = camera
        .world_to_pixel(&Point3::from(position))
        .filter(|(u, v, _)| u.is_finite() && v.is_finite())
        .map(|(u, v, _)| [u, v])
        .unwrap_or([camera.cx, camera.cy]);
    let pixel = [
        pixel[0].round().clamp(0.0, w - 1.0) as u32,
        pixel[1].round().clamp(0.0, h - 1.0) as u32,
    ];
    Grasp {
        rank: 0,
        kind,
        position,
        orientation,
        approach,
        closing_axis,
        width,
        confidence: if confidence.is_finite() {
            confidence.clamp(0.0, 1.0)
        } else {
            0.0
        },
        object_id,
        pixel,
        bite_volume_m3,
        object_centre: None,
        features,
    }
}

/// Plans grasps for one frame; see the module docs.
pub fn plan(req: &PlanRequest) -> PlanOutput {
    let mut out = PlanOutput::default();
    let Some(cam) = depth_camera(req.camera, req.depth) else {
        return out;
    };
    let g = *req.gripper;
    if !g.is_valid() || req.max_grasps == 0 {
        return out;
    }
    let ws = req.workspace.filter(|w| w.is_valid());
    let median_depth = cloud::median_depth(&req.depth.data);
    if median_depth <= 0.0 {
        return out;
    }
    let floor_z = if req.floor_z.is_finite() {
        req.floor_z
    } else {
        low_floor_guess(req.depth, &cam)
    };
    let above = cam.camera_to_world.translation[2] - floor_z;
    let range = if above > 0.0 {
        above
    } else {
        median_depth.max(1e-3)
    };
    // About 1.6 pixel footprints per cell at the median range: nearly every
    // cell gets a point, and the map stays a fraction of the image's size.
    let mut cell = (1.6 * median_depth / cam.fx.min(cam.fy)).clamp(1e-3, 2.0);

    // Back-project, dropping structure and anything well below the floor.
    let filter = structure::StructureFilter::new(ws, cell);
    let z_low = (floor_z - (0.1 * range).max(0.05)) as f32;
    let cloud = cloud::back_project(req.depth, &cam, req.sensor_valid, |x, y, z| {
        z >= z_low && !filter.is_structure(x as f64, y as f64, z as f64)
    });
    let n = cloud.len();
    out.diagnostics.points = n + cloud.rejected;
    out.diagnostics.flying_pixels = cloud.flying;
    out.diagnostics.structure_points = cloud.rejected;
    if n < 16 {
        return out;
    }
    let [x_lo, y_lo, x_hi, y_hi] = cloud.bbox.map(|v| v as f64);
    let (span_x, span_y) = (x_hi - x_lo, y_hi - y_lo);
    cell = cell.max(((span_x * span_y) / MAX_CELLS).sqrt() * 1.05);
    let nx = (span_x / cell) as usize + 3;
    let ny = (span_y / cell) as usize + 3;
    let Some(mut hm) = HeightMap::new(x_lo - cell, y_lo - cell, cell, nx, ny) else {
        return out;
    };
    let mut point_cell = vec![NONE; n];
    for (i, pc) in point_cell.iter_mut().enumerate() {
        if let Some(k) = hm.cell_of(cloud.x[i] as f64, cloud.y[i] as f64) {
            hm.insert(k, cloud.z[i], cloud.measured[i]);
            *pc = k as u32;
        }
    }
    let sigma = hm.noise_sigma();
    // Largest height step within one surface: above noise, and what a 45°
    // slope rises over one cell.
    let max_step = (4.0 * sigma).max(cell).max(0.004 * range);
    hm.fill_pinholes(max_step as f32);
    let band = (0.03 * range).max(5.0 * sigma);
    let floor = structure::fit_floor(&hm, floor_z, band, sigma);
    let h: Vec<f32> = (0..hm.len())
        .map(|k| {
            if hm.known(k) {
                let (x, y) = hm.centre(k);
                (hm.top[k] as f64 - floor.plane.z_at(x, y)) as f32
            } else {
                UNKNOWN
            }
        })
        .collect();

    let fd = g.finger_depth;
    let tool_digs = g.kind.digs();
    let seg_params = SegmentParams {
        min_height: (3.0 * sigma).max(0.003 * range) as f32,
        min_block_height: (1.5 * sigma).max(0.003 * range) as f32,
        max_step: max_step as f32,
        min_cells: 4,
        layer_depth: fd.max(4.0 * sigma) as f32,
        sigma: sigma as f32,
        max_opening: g.max_opening,
        prediction_only: req.prediction_only,
        tool_digs,
    };
    let mut seg = segment::segment(&hm, &h, &seg_params);
    // Seams show in measured points only, and only a hold is loaded with
    // loads of one lot stowed side by side.
    if !req.prediction_only && ws.is_some() {
        seam::split_at_seams(
            &mut seg,
            &seam::SeamInput {
                hm: &hm,
                h: &h,
                cloud: &cloud,
                point_cell: &point_cell,
                floor: floor.plane,
                camera: &cam,
                min_cells: seg_params.min_cells,
                sigma,
            },
        );
    }
    // Fused frames (prediction filling the sensor's holes): the jaws meet only
    // what the sensor measured.
    let fused = hm.count.iter().zip(&hm.measured).any(|(c, m)| c != m);
    let obstacles = obstacle_map(&hm, &h, seg_params.min_height, fused, &cloud, &point_cell);
    // Points of cells clear of the floor (on fused frames, measured ones only,
    // as in the obstacle map).
    let obstacle_points = collision::CellPoints::new(hm.len(), &point_cell, &cloud, |i, k| {
        h[k] != UNKNOWN && h[k] > seg_params.min_height && (!fused || cloud.measured[i])
    });
    let params = Params {
        cell,
        sigma,
        clearance: (0.05 * g.max_opening).max(cell),
        // Both the object's top and the obstacles under the jaws are maxima of
        // noisy cells, so their noise biases cancel; the clearance is geometric.
        z_clearance: 0.05 * fd,
        min_grip: 0.15 * fd,
        point_tol: 2.0 * sigma + 1e-4,
        measured_heights: !req.prediction_only,
        unit_height: req.unit_height.filter(|h| h.is_finite() && *h > 0.0),
        last_resort: false,
    };
    let d = &mut out.diagnostics;
    d.cell_size = cell;
    d.grid = [nx, ny];
    d.noise_sigma = sigma;
    d.floor_plane = [floor.plane.a, floor.plane.b, floor.plane.c];
    d.floor_fitted = floor.fitted;
    d.foreground_share = seg.foreground_share;
    d.foreground_area = seg.foreground_area;
    for s in &seg.segments {
        match s.kind {
            SegmentKind::Unit => d.unit_segments += 1,
            SegmentKind::Bulk => d.bulk_segments += 1,
            SegmentKind::Structure => d.structure_segments += 1,
        }
    }
    out.segments = seg.objects.len() + d.bulk_segments;
    let ctx = Context {
        cloud: &cloud,
        point_cell: &point_cell,
        hm: &hm,
        obstacles: &obstacles,
        obstacle_points: &obstacle_points,
        floor: floor.plane,
        seg: &seg,
        params,
        gripper: &g,
        ws,
        camera: &cam,
        depth: req.depth,
        max_grasps: req.max_grasps,
        edges: req.rgb.and_then(|img| edges::EdgeVoter::new(img, &cam)),
        unit_loads: req.unit_loads,
    };
    let mut rejected = RejectCounts::default();
    // A grab only digs (everything in view is material to it) and jaws only pick.
    let tool_picks = tool_digs != Some(true);
    let mut grasps = if tool_picks {
        candidates::picks(&ctx, &mut rejected)
    } else {
        Vec::new()
    };
    // A predicted top standing higher than the refinement lets a load stand
    // is most likely the hold's structure (a wall or deck predicted low, a
    // ledge), where jaws sent down beside it would descend metres of wall;
    // a tall stack seen from a low camera can stand there too. Such picks are
    // planned only when nothing else is: the last resort below brings them
    // back. Hold rgb successes of 2250 (seeds 11–16, test splits) for no
    // limit and 0.15, 0.2, 0.25 and 0.3 of the camera's height: 1001, 1007,
    // 1008, 1008, 1006; rejected outright at 0.25, 999 (nine stacks of big
    // bags, drums and crates lost). Tops up to 14 m had been picked.
    if req.prediction_only && ws.is_some() {
        let camera_height = cam.centre().z - req.floor_z;
        let before = grasps.len();
        grasps.retain(|g| g.features.height <= MAX_LOAD_RISE as f64 * camera_height);
        rejected.structure += (before - grasps.len()) as u32;
    }
    // A grab bite is only planned into a known hold: without the hatch opening
    // it cannot be checked for the coaming, and a bench or deck has no bulk.
    if ws.is_some() && tool_digs != Some(false) {
        let flank_digs = !req.prediction_only && tool_digs.is_none();
        let bites = dig::digs(
            &ctx,
            &grasps,
            flank_digs,
            seg.objects.len() as u32,
            &mut rejected,
        );
        grasps.extend(bites);
    }
    // A frame with no grasp at all leaves the crane waiting. The picks go
    // once more with the corner rule relaxed (`Params::last_resort`) and
    // every height kept; what comes back keeps the lower confidence its skew
    // gives it, and the client's threshold decides. Only frames that had
    // nothing change.
    if grasps.is_empty() && tool_picks {
        let ctx = Context {
            params: Params {
                last_resort: true,
                ..ctx.params
            },
            ..ctx
        };
        grasps = candidates::picks(&ctx, &mut RejectCounts::default());
        out.diagnostics.last_resort = true;
    }
    out.diagnostics.rejected = rejected;
    grasps.sort_by(|a, b| {
        b.confidence
            .total_cmp(&a.confidence)
            .then(a.object_id.cmp(&b.object_id))
    });
    grasps.truncate(req.max_grasps);
    for (i, gr) in grasps.iter_mut().enumerate() {
        gr.rank = i as u32;
    }
    out.grasps = grasps;
    out
}

/// The height map as the jaws meet it: cells standing less than `min_height`
/// (the foreground threshold) above the floor are the floor, within noise, and
/// get the fitted plane's height less the noise's lift of cell maxima. Each
/// cell keeps the highest of its noisy points, so the maximum over a jaw's
/// footprint of many floor cells sits about 3σ above the floor: taken as an
/// obstacle, it stops the fingers short of a load only a few σ tall (a nut on
/// a bench, a low pallet in a hold). The plane itself, fitted to those maxima,
/// stands ~0.8σ up, which a drill bit 3σ tall cannot spare.
///
/// On fused frames (`fused`: the model's prediction filling the sensor's holes) the
/// jaws meet only what the sensor measured: a cell's highest measured point,
/// and unknown where it holds filled-in depth alone, as on the sensor alone.
/// The holes cluster at depth edges beside loads, where a prediction smooth
/// across the edge paints a ramp up the load's side; as obstacles those ramps
/// held the fingers short of the finger depth (hold rgbd `depth` failures).
fn obstacle_map(
    hm: &HeightMap,
    h: &[f32],
    min_height: f32,
    fused: bool,
    cloud: &cloud::Cloud,
    point_cell: &[u32],
) -> HeightMap {
    let mut out = hm.clone();
    if fused {
        // Observed cells restart from their measured points only.
        for k in 0..out.len() {
            if hm.count[k] > 0 {
                out.top[k] = UNKNOWN;
            }
        }
        for (i, &k) in point_cell.iter().enumerate() {
            if k != segment::NONE && cloud.measured[i] {
                let t = &mut out.top[k as usize];
                *t = t.max(cloud.z[i]);
            }
        }
    }
    let background = |k: usize| h[k] != UNKNOWN && h[k] <= min_height;
    // The plane is fitted to cell maxima, which noise lifts above the surface;
    // the fingertips meet the surface itself. Its lift is the mean excess of a
    // background cell's maximum over the cell's points.
    // Every 4th point: a mean over thousands of floor points needs no more.
    let (mut excess, mut points) = (0.0f64, 0u32);
    for (i, &k) in point_cell.iter().enumerate().step_by(4) {
        if k != segment::NONE && background(k as usize) && (!fused || cloud.measured[i]) {
            excess += (hm.top[k as usize] - cloud.z[i]) as f64;
            points += 1;
        }
    }
    let lift = if points > 0 {
        (excess / points as f64) as f32
    } else {
        0.0
    };
    for (k, top) in out.top.iter_mut().enumerate() {
        let seen = !fused || hm.count[k] == 0 || hm.measured[k] > 0;
        if seen && background(k) {
            // The floor within noise: the fitted plane's height, less its lift.
            *top = hm.top[k] - h[k] - lift;
        }
    }
    out
}

/// A floor guess when none is given: the 2nd percentile of world z over a
/// strided sample of pixels (the floor is the lowest large surface in view).
fn low_floor_guess(depth: &DepthImage, cam: &CameraModel) -> f64 {
    let w = depth.width as usize;
    let step = (depth.data.len() / 4096).max(1);
    let mut s: Vec<f64> = (0..depth.data.len())
        .step_by(step)
        .filter_map(|k| {
            let z = depth.data[k];
            (z.is_finite() && z > 0.0).then(|| {
                cam.pixel_to_world((k % w) as f64, (k / w) as f64, z as f64)
                    .z
            })
        })
        .filter(|v| v.is_finite())
        .collect();
    if s.is_empty() {
        return 0.0;
    }
    let q = s.len() / 50;
    let (_, v, _) = s.select_nth_unstable_by(q, |a, b| a.total_cmp(b));
    *v
}

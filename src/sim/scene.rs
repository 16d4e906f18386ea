//! The scene description that `scene.json` carries (CONTRACT.md "Simulator output").
//!
//! It is the ground truth every later stage is judged against, so it holds
//! everything needed to re-render or re-judge a frame: camera, structure,
//! objects with exact poses and sizes, the gripper, lights and sensor model.

use crate::camera::{CameraModel, RigidTransform};
use serde::{Deserialize, Serialize};

/// Which world the simulator renders.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Scenario {
    /// A ship's hold seen from a crane-mounted camera.
    Hold,
    /// The reference paper's nine objects on a table.
    Bench,
}

impl Scenario {
    pub fn name(self) -> &'static str {
        match self {
            Scenario::Hold => "hold",
            Scenario::Bench => "bench",
        }
    }
}

/// One simulated frame's ground truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// `hold` or `bench`.
    pub scenario: Scenario,
    /// The seed of the run; with `index` it reproduces this frame exactly.
    pub seed: u64,
    /// The frame's index within the run.
    pub index: u64,
    /// Intrinsics and extrinsics of the rendering camera.
    pub camera: CameraModel,
    /// The hold's walls, tank top and hatch (hold only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub structure: Option<HoldStructure>,
    /// Height of the table top (bench only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table_z: Option<f64>,
    /// How the unit cargo is arranged, for per-arrangement evaluation.
    pub arrangement: Arrangement,
    /// Every object placed, visible or not. Mask ids equal `id`.
    pub objects: Vec<SceneObject>,
    /// The gripper the planner must use for this scene.
    pub gripper: Gripper,
    /// Light sources, for shading and for re-rendering.
    pub lights: Vec<Light>,
    /// The image-formation effects applied to rgb.png.
    pub imaging: Imaging,
    /// The model behind sensor_depth.png (present with `--sensor-depth`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor: Option<SensorModel>,
}

/// The hold's fixed structure in the world (crane) frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HoldStructure {
    /// Height of the tank top (the hold's floor).
    pub floor_z: f64,
    /// The hold's inner box: walls at min/max x and y, deck at max z.
    pub hold: Aabb3,
    /// The hatch opening in the deck; `z` is the top of the coaming.
    pub hatch: Hatch,
    /// Height of the coaming above the deck.
    pub coaming_height: f64,
    /// Hopper side tanks along the ±y walls: their slope rises from the tank top's edge.
    pub hopper: Hopper,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Aabb3 {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Hatch {
    /// x, y of the opening's lower corner.
    pub min: [f64; 2],
    /// x, y of the opening's upper corner.
    pub max: [f64; 2],
    /// Height of the coaming top.
    pub z: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Hopper {
    /// Half-width of the flat tank top in y; the slopes start here.
    pub tank_top_half_width: f64,
    /// Slope angle from horizontal, in radians.
    pub angle: f64,
}

/// How a scene's unit cargo is laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Arrangement {
    Alone,
    SideBySide,
    Stacked,
    /// Bulk cargo: heaps, ridges and grab craters.
    Bulk,
    /// A mix of groups in different arrangements.
    Mixed,
}

/// The analytic shape of an object, in its local frame (origin at the geometric centre).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    /// A box of full extents `size`.
    Box,
    /// A solid cylinder with its axis along local z; size = [d, d, length].
    Cylinder,
    /// A hollow cylinder (coil, tape, nut hole) with its axis along local z.
    Tube,
    /// A hexagonal prism with a bore (hex nut); size = [across corners, across flats, thickness].
    HexPrism,
    /// A spur gear: a toothed disk with a bore, axis along local z.
    Gear,
    /// Pipes laid along local x, packed in a hexagonal bundle inside `size`.
    Bundle,
    /// Several parts, e.g. a screwdriver's handle and shaft along local x.
    Compound,
    /// Bulk material as a height field (see `heap`).
    Heap,
}

/// One object of ground truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneObject {
    /// Instance id, equal to its value in mask.png (1..).
    pub id: u16,
    /// Cargo or bench class, e.g. `steel_coil`, `hex_nut`.
    pub class: String,
    pub shape: Shape,
    /// Local frame (centre, axes along extents) to world.
    pub pose: RigidTransform,
    /// Full extent along local x, y, z.
    pub size: [f64; 3],
    /// 0 on the floor or table, 1 on top of one object, …
    pub stack_level: u32,
    /// The id of the object this one rests on, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub supported_by: Option<u16>,
    /// Further objects this one rests on besides `supported_by`: a coil in
    /// the valley of two lies on both. A separate key keeps `supported_by`
    /// as CONTRACT.md has it, and scene files without this key mean none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub also_supported_by: Vec<u16>,
    /// Surface material, which drives texture, specularity and sensor holes.
    pub material: Material,
    /// Bore diameter for tubes, nuts and gears.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inner_diameter: Option<f64>,
    /// A class's variant, e.g. `lying` or `standing` for coils.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variant: Option<String>,
    /// Index of the group (arrangement) the object belongs to.
    pub group: u32,
    /// The height field, for bulk cargo.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heap: Option<Heap>,
}

/// Bulk material surface: z(x, y) = max(fill, cones, ridges) − craters, inside the tank top.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Heap {
    /// Level of the flat, partly emptied base layer above the floor.
    pub fill_level: f64,
    /// Angle of repose, radians: every slope of the heap.
    pub repose_angle: f64,
    /// Cones: apex [x, y, z].
    pub cones: Vec<[f64; 3]>,
    /// Ridges: segment endpoints [x0, y0, x1, y1] and crest height.
    pub ridges: Vec<[f64; 5]>,
    /// Grab craters: centre [x, y], radius and depth.
    pub craters: Vec<[f64; 4]>,
    /// x, y bounds the material fills (the tank top and hoppers).
    pub bounds_min: [f64; 2],
    pub bounds_max: [f64; 2],
}

/// Surface materials. They choose the texture and how a depth sensor sees them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Material {
    Rust,
    Paint,
    Steel,
    Wood,
    Fabric,
    Cardboard,
    Plastic,
    Rubber,
    Paper,
    Ore,
    Coal,
    Grain,
    Sand,
    Brass,
}

impl SceneObject {
    /// Whether this object rests on object `id`.
    pub fn rests_on(&self, id: u16) -> bool {
        self.supported_by == Some(id) || self.also_supported_by.contains(&id)
    }
}

impl Scene {
    /// Whether another object rests on `o`: lifting `o` would drop or drag it.
    pub fn carries_load(&self, o: &SceneObject) -> bool {
        self.objects.iter().any(|q| q.rests_on(o.id))
    }
}

impl Material {
    /// Shiny metals give specular highlights and sensor drop-outs.
    pub fn is_metallic(self) -> bool {
        matches!(self, Material::Steel | Material::Brass)
    }
}

/// The gripper the scene is planned with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gripper {
    /// `two_jaw_grab`, `tongs` or `parallel_jaw`.
    #[serde(default = "default_gripper_kind")]
    pub kind: String,
    /// Widest opening between the jaws, metres.
    pub max_opening: f64,
    /// Width of each jaw across the closing axis, metres.
    pub jaw_width: f64,
    /// How far the jaws reach below the top surface, metres.
    pub finger_depth: f64,
    /// Jaw thickness along the closing axis, for collision checks.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jaw_thickness: Option<f64>,
    /// Bulk grab capacity in cubic metres (holds only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub capacity_m3: Option<f64>,
}

fn default_gripper_kind() -> String {
    "parallel_jaw".to_string()
}

/// A light source.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Light {
    /// The sun or sky: a direction towards the light and an intensity.
    Directional { direction: [f64; 3], intensity: f64 },
    /// A floodlight with inverse-square falloff.
    Point { position: [f64; 3], intensity: f64 },
    /// Uniform ambient light.
    Ambient { intensity: f64 },
}

/// Image-formation effects of the RGB camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Imaging {
    /// Exposure multiplier before tone mapping.
    pub exposure: f64,
    /// Haze/dust extinction per metre.
    pub haze_density: f64,
    /// Haze colour (linear RGB).
    pub haze_color: [f64; 3],
    /// Standard deviation of additive sensor noise, in 8-bit levels.
    pub noise_sigma: f64,
    /// JPEG quality used to add compression artefacts (None: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jpeg_quality: Option<u8>,
}

/// The depth sensor behind sensor_depth.png.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorModel {
    /// Noise σ(Z) = sigma0 + sigma_quadratic · Z², metres.
    pub sigma0: f64,
    pub sigma_quadratic: f64,
    /// No return beyond this range, metres.
    pub max_range: f64,
    /// Surfaces seen more obliquely than this (cos of incidence) give no return.
    pub grazing_cos: f64,
    /// Albedo luminance below which a surface returns nothing.
    pub dark_albedo: f64,
    /// Random drop-out probability per pixel.
    pub dropout: f64,
}

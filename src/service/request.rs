//! The protocol-neutral plan request and its validation: every check names the
//! field it rejects, so a PLC engineer can fix the gateway without reading code.

use super::Decoded;
use crate::camera::{CameraModel, RigidTransform};
use crate::error::ServiceError;
use crate::frame::{decode_depth, decode_rgb, DecodeLimits, EncodedImage};
use crate::grasp::{GripperKind, GripperSpec, Workspace};

/// Camera as requests carry it; sizes come from the images.
#[derive(Debug, Clone, Default)]
pub struct RawCamera {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// Row-major, 9 values.
    pub rotation: Vec<f64>,
    /// 3 values.
    pub translation: Vec<f64>,
}

impl From<&CameraModel> for RawCamera {
    fn from(c: &CameraModel) -> Self {
        Self {
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
            rotation: c
                .camera_to_world
                .rotation
                .iter()
                .flatten()
                .copied()
                .collect(),
            translation: c.camera_to_world.translation.to_vec(),
        }
    }
}

/// A plan request from any protocol, before validation.
#[derive(Debug, Clone, Default)]
pub struct RawPlanRequest {
    pub frame_id: String,
    pub rgb: Option<EncodedImage>,
    pub depth: Option<EncodedImage>,
    pub camera: Option<RawCamera>,
    pub gripper: Option<GripperSpec>,
    pub workspace: Option<Workspace>,
    /// Reference plane height; default the workspace floor, else 0.
    pub floor_z: Option<f64>,
    /// 0 or None: the server default.
    pub max_grasps: Option<u32>,
    /// Height of one unit load of the cargo in view, metres, as the stowage
    /// plan gives it (bags, bales, crates in tiers): the jaws then grip within
    /// the top unit of a stack whose tiers the depth cannot tell apart.
    pub unit_height_m: Option<f64>,
}

/// Tallest unit load a stowage plan may name, metres (a 40 ft flat rack
/// stands 2.6 m; a hold is at most about 25 m deep).
pub const MAX_UNIT_HEIGHT_M: f64 = 25.0;

/// Most grasps one reply may carry.
pub const MAX_GRASPS_LIMIT: u32 = 100;

fn finite(field: &str, v: f64) -> Result<f64, ServiceError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(ServiceError::invalid(
            field,
            format!("must be a finite number, got {v}"),
        ))
    }
}

fn positive(field: &str, v: f64) -> Result<f64, ServiceError> {
    if finite(field, v)? > 0.0 {
        Ok(v)
    } else {
        Err(ServiceError::invalid(
            field,
            format!("must be > 0, got {v}"),
        ))
    }
}

fn camera_model(raw: &RawCamera, width: u32, height: u32) -> Result<CameraModel, ServiceError> {
    let fx = positive("camera.fx", raw.fx)?;
    let fy = positive("camera.fy", raw.fy)?;
    let (w, h) = (width as f64, height as f64);
    // A principal point far outside the image means swapped or mis-scaled intrinsics.
    if !(finite("camera.cx", raw.cx)? >= -0.5 * w && raw.cx <= 1.5 * w) {
        return Err(ServiceError::invalid(
            "camera.cx",
            format!("{} is far outside the {width}-pixel-wide image", raw.cx),
        ));
    }
    if !(finite("camera.cy", raw.cy)? >= -0.5 * h && raw.cy <= 1.5 * h) {
        return Err(ServiceError::invalid(
            "camera.cy",
            format!("{} is far outside the {height}-pixel-high image", raw.cy),
        ));
    }
    let rf = "camera.camera_to_world.rotation";
    if raw.rotation.len() != 9 {
        return Err(ServiceError::invalid(
            rf,
            format!("needs 9 values (row-major 3x3), got {}", raw.rotation.len()),
        ));
    }
    let tf = "camera.camera_to_world.translation";
    if raw.translation.len() != 3 {
        return Err(ServiceError::invalid(
            tf,
            format!("needs 3 values, got {}", raw.translation.len()),
        ));
    }
    for &v in raw.rotation.iter() {
        finite(rf, v)?;
    }
    for &v in raw.translation.iter() {
        finite(tf, v)?;
    }
    let r = &raw.rotation;
    let t = RigidTransform {
        rotation: [[r[0], r[1], r[2]], [r[3], r[4], r[5]], [r[6], r[7], r[8]]],
        translation: [raw.translation[0], raw.translation[1], raw.translation[2]],
    };
    let err = t.orthonormality_error();
    if err > 1e-3 {
        return Err(ServiceError::invalid(
            rf,
            format!("is not a rotation (R^T R - I or det R - 1 off by {err:.3})"),
        ));
    }
    Ok(CameraModel {
        width,
        height,
        fx,
        fy,
        cx: raw.cx,
        cy: raw.cy,
        camera_to_world: t,
    })
}

fn gripper(g: &GripperSpec) -> Result<GripperSpec, ServiceError> {
    positive("gripper.max_opening", g.max_opening)?;
    positive("gripper.jaw_width", g.jaw_width)?;
    positive("gripper.finger_depth", g.finger_depth)?;
    if !(g.jaw_thickness.is_finite() && g.jaw_thickness >= 0.0) {
        return Err(ServiceError::invalid(
            "gripper.jaw_thickness",
            format!("must be >= 0, got {}", g.jaw_thickness),
        ));
    }
    if let Some(c) = g.capacity_m3 {
        positive("gripper.capacity_m3", c)?;
    }
    Ok(*g)
}

fn workspace(w: &Workspace) -> Result<Workspace, ServiceError> {
    let fields: [(&str, &[f64]); 5] = [
        ("workspace.hold_min", &w.hold_min),
        ("workspace.hold_max", &w.hold_max),
        ("workspace.hatch_min", &w.hatch_min),
        ("workspace.hatch_max", &w.hatch_max),
        ("workspace.hatch_z", std::slice::from_ref(&w.hatch_z)),
    ];
    for (field, values) in fields {
        if let Some(v) = values.iter().find(|v| !v.is_finite()) {
            return Err(ServiceError::invalid(
                field,
                format!("must be finite, got {v}"),
            ));
        }
    }
    if (0..3).any(|i| w.hold_min[i] >= w.hold_max[i]) {
        return Err(ServiceError::invalid(
            "workspace.hold_min",
            "must be below hold_max on every axis",
        ));
    }
    if (0..2).any(|i| w.hatch_min[i] >= w.hatch_max[i]) {
        return Err(ServiceError::invalid(
            "workspace.hatch_min",
            "must be below hatch_max on both axes",
        ));
    }
    Ok(*w)
}

/// Decodes and checks everything; CPU work, run it off the async threads.
pub fn validate(
    raw: RawPlanRequest,
    limits: &DecodeLimits,
    default_max_grasps: usize,
) -> Result<Decoded, ServiceError> {
    if raw.rgb.is_none() && raw.depth.is_none() {
        return Err(ServiceError::invalid(
            "rgb",
            "the request has neither rgb nor depth",
        ));
    }
    let rgb = raw
        .rgb
        .as_ref()
        .map(|i| decode_rgb(i, limits))
        .transpose()?;
    let sensor = raw
        .depth
        .as_ref()
        .map(|i| decode_depth(i, limits))
        .transpose()?;
    let (w, h) = match (&rgb, &sensor) {
        (Some(r), _) => (r.width(), r.height()),
        (None, Some(d)) => (d.width, d.height),
        (None, None) => unreachable!("checked above"),
    };
    if let (Some(r), Some(d)) = (&rgb, &sensor) {
        if (r.width(), r.height()) != (d.width, d.height) {
            return Err(ServiceError::invalid(
                "depth.width",
                format!(
                    "depth is {}x{} but rgb is {}x{}",
                    d.width,
                    d.height,
                    r.width(),
                    r.height()
                ),
            ));
        }
    }
    let raw_cam = raw
        .camera
        .as_ref()
        .ok_or_else(|| ServiceError::invalid("camera", "is required"))?;
    let camera = camera_model(raw_cam, w, h)?;
    let gripper = gripper(
        raw.gripper
            .as_ref()
            .ok_or_else(|| ServiceError::invalid("gripper", "is required"))?,
    )?;
    let workspace = raw.workspace.as_ref().map(workspace).transpose()?;
    if gripper.kind == GripperKind::ClamshellGrab && workspace.is_none() {
        // A bite is only planned into a known hold (checked against the
        // coaming); without one the grab would get an empty plan, silently.
        return Err(ServiceError::invalid(
            "workspace",
            "is required with gripper.kind clamshell_grab (bites are checked against the hatch)",
        ));
    }
    let floor_z = finite(
        "floor_z",
        raw.floor_z
            .or(workspace.as_ref().map(Workspace::tank_top_z))
            .unwrap_or(0.0),
    )?;
    if camera.camera_to_world.translation[2] <= floor_z {
        return Err(ServiceError::invalid(
            "camera.camera_to_world.translation",
            format!(
                "the camera (z = {}) must be above the floor (z = {floor_z})",
                camera.camera_to_world.translation[2]
            ),
        ));
    }
    let max_grasps = match raw.max_grasps.unwrap_or(0) {
        0 => default_max_grasps,
        n if n > MAX_GRASPS_LIMIT => {
            return Err(ServiceError::invalid(
                "max_grasps",
                format!("must be at most {MAX_GRASPS_LIMIT}, got {n}"),
            ))
        }
        n => n as usize,
    };
    let unit_height = raw
        .unit_height_m
        .map(|h| {
            let h = positive("unit_height_m", h)?;
            if h > MAX_UNIT_HEIGHT_M {
                return Err(ServiceError::invalid(
                    "unit_height_m",
                    format!("must be at most {MAX_UNIT_HEIGHT_M} m, got {h}"),
                ));
            }
            Ok(h)
        })
        .transpose()?;
    Ok(Decoded {
        frame_id: raw.frame_id,
        rgb,
        sensor,
        camera,
        gripper,
        workspace,
        floor_z,
        max_grasps,
        unit_height,
        unit_loads: crate::grasp::units::default_unit_loads(),
    })
}

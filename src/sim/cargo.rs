//! Object classes, their real-world sizes (../shared/CARGO.md) and how
//! groups of them are laid out: alone, side by side with gaps, or stacked.

use super::placement::{lie_along_x, pose, rot_z};
use super::scene::{Arrangement, Material, SceneObject, Shape};
use crate::rng::Rng;
use crate::sim::geometry::fast_hypot;
use nalgebra::{Matrix3, Vector3};

/// The unit-cargo classes of the `hold` scenario.
pub const HOLD_CLASSES: [&str; 8] = [
    "crate",
    "big_bag",
    "sack",
    "steel_coil",
    "drum",
    "pipe_bundle",
    "timber_pack",
    "bale",
];

/// The reference paper's nine bench objects.
pub const BENCH_CLASSES: [&str; 9] = [
    "wooden_block",
    "water_bottle",
    "screwdriver",
    "box",
    "drill_bit",
    "hex_nut",
    "gear",
    "tape_roll",
    "weight",
];

/// One object before it is placed: shape, size, look and resting orientation.
#[derive(Debug, Clone)]
pub struct Template {
    pub class: &'static str,
    pub shape: Shape,
    pub size: [f64; 3],
    pub material: Material,
    pub inner_diameter: Option<f64>,
    pub variant: Option<&'static str>,
    /// Local frame → group frame, before the group's yaw.
    pub rest: Matrix3<f64>,
    /// Half extents in the group frame (x, y) and full height.
    pub half_x: f64,
    pub half_y: f64,
    pub height: f64,
    /// Lying cylinders: radius, so stacks settle into the gap between two below.
    pub lying_radius: Option<f64>,
}

fn boxy(class: &'static str, size: [f64; 3], material: Material) -> Template {
    Template {
        class,
        shape: Shape::Box,
        size,
        material,
        inner_diameter: None,
        variant: None,
        rest: Matrix3::identity(),
        half_x: size[0] / 2.0,
        half_y: size[1] / 2.0,
        height: size[2],
        lying_radius: None,
    }
}

/// A solid of revolution standing on its end (axis vertical).
fn standing(class: &'static str, shape: Shape, d: f64, len: f64, material: Material) -> Template {
    Template {
        class,
        shape,
        size: [d, d, len],
        material,
        inner_diameter: None,
        variant: None,
        rest: Matrix3::identity(),
        half_x: d / 2.0,
        half_y: d / 2.0,
        height: len,
        lying_radius: None,
    }
}

/// A solid of revolution lying on its side, axis along the group's x.
fn lying(class: &'static str, shape: Shape, d: f64, len: f64, material: Material) -> Template {
    Template {
        rest: lie_along_x(),
        half_x: len / 2.0,
        half_y: d / 2.0,
        height: d,
        lying_radius: Some(d / 2.0),
        ..standing(class, shape, d, len, material)
    }
}

/// Draws one object of `class` with realistic dimensions.
pub fn template(class: &str, rng: &mut Rng) -> Template {
    match class {
        "crate" => {
            let m = if rng.chance(0.6) {
                Material::Wood
            } else {
                Material::Paint
            };
            boxy(
                "crate",
                [
                    rng.range(0.9, 2.4),
                    rng.range(0.8, 1.5),
                    rng.range(0.6, 1.4),
                ],
                m,
            )
        }
        "big_bag" => {
            let side = rng.range(0.9, 1.1);
            boxy(
                "big_bag",
                [side, side * rng.range(0.95, 1.05), rng.range(1.0, 1.8)],
                Material::Fabric,
            )
        }
        "sack" => boxy(
            "sack",
            [
                rng.range(0.95, 1.1),
                rng.range(0.6, 0.65),
                rng.range(0.15, 0.25),
            ],
            Material::Fabric,
        ),
        "steel_coil" => {
            let od = rng.range(1.0, 2.0);
            let id = rng.range(0.508, 0.76);
            let m = if rng.chance(0.7) {
                Material::Steel
            } else {
                Material::Rust
            };
            let mut t = if rng.chance(0.65) {
                let mut t = lying("steel_coil", Shape::Tube, od, rng.range(0.8, 1.8), m);
                t.variant = Some("lying");
                t
            } else {
                // Eye to sky only for narrow coils (width < diameter).
                let mut t = standing("steel_coil", Shape::Tube, od, od * rng.range(0.3, 0.8), m);
                t.variant = Some("standing");
                t
            };
            t.inner_diameter = Some(id);
            t
        }
        "drum" => standing(
            "drum",
            Shape::Cylinder,
            rng.range(0.585, 0.61),
            0.88,
            Material::Paint,
        ),
        "pipe_bundle" => {
            let d = rng.range(0.11, 0.33);
            let m = if rng.chance(0.5) {
                Material::Steel
            } else {
                Material::Rust
            };
            let mut t = boxy(
                "pipe_bundle",
                [rng.range(6.0, 12.0), 3.0 * d, d * (1.0 + 3f64.sqrt())],
                m,
            );
            t.shape = Shape::Bundle;
            t.variant = Some("3-2-3");
            t
        }
        "timber_pack" => boxy(
            "timber_pack",
            [
                0.3 * rng.int(6, 18) as f64,
                rng.range(1.0, 1.2),
                rng.range(0.5, 1.0),
            ],
            Material::Wood,
        ),
        "bale" => {
            if rng.chance(0.5) {
                let mut t = boxy(
                    "bale",
                    [
                        rng.range(1.37, 1.40),
                        rng.range(0.51, 0.53),
                        rng.range(0.7, 0.84),
                    ],
                    Material::Fabric,
                );
                t.variant = Some("cotton");
                t
            } else {
                let mut t = boxy(
                    "bale",
                    [
                        rng.range(1.2, 1.6),
                        rng.range(0.8, 1.2),
                        rng.range(0.8, 1.0),
                    ],
                    Material::Paper,
                );
                t.variant = Some("pulp_unit");
                t
            }
        }
        "wooden_block" => boxy(
            "wooden_block",
            [
                rng.range(0.05, 0.2),
                rng.range(0.04, 0.075),
                rng.range(0.03, 0.08),
            ],
            Material::Wood,
        ),
        "water_bottle" => lying(
            "water_bottle",
            Shape::Cylinder,
            rng.range(0.065, 0.075),
            rng.range(0.2, 0.24),
            Material::Plastic,
        ),
        "screwdriver" => {
            let d = rng.range(0.025, 0.035);
            let mut t = boxy(
                "screwdriver",
                [rng.range(0.15, 0.25), d, d],
                Material::Plastic,
            );
            t.shape = Shape::Compound;
            t
        }
        "box" => boxy(
            "box",
            [
                rng.range(0.1, 0.18),
                rng.range(0.05, 0.08),
                rng.range(0.04, 0.08),
            ],
            Material::Cardboard,
        ),
        "drill_bit" => lying(
            "drill_bit",
            Shape::Cylinder,
            rng.range(0.006, 0.013),
            rng.range(0.1, 0.16),
            Material::Steel,
        ),
        "hex_nut" => {
            let (e, m) = *rng.pick(&[(0.01777, 0.0084), (0.02003, 0.0108), (0.02675, 0.0148)]);
            let mut t = standing("hex_nut", Shape::HexPrism, e, m, Material::Steel);
            t.size = [e, e * 3f64.sqrt() / 2.0, m];
            t.half_y = e * 3f64.sqrt() / 4.0;
            t.inner_diameter = Some(e * 0.5);
            t
        }
        "gear" => {
            let d = rng.range(0.03, 0.07);
            let m = if rng.chance(0.5) {
                Material::Brass
            } else {
                Material::Steel
            };
            let mut t = standing("gear", Shape::Gear, d, rng.range(0.008, 0.02), m);
            t.inner_diameter = Some(d * 0.25);
            t
        }
        "tape_roll" => {
            let od = rng.range(0.06, 0.08);
            let mut t = standing(
                "tape_roll",
                Shape::Tube,
                od,
                rng.range(0.02, 0.05),
                Material::Plastic,
            );
            t.inner_diameter = Some(od * 0.72);
            t
        }
        _ => {
            let mut t = standing("weight", Shape::Compound, 0.048, 0.07, Material::Steel);
            t.class = "weight";
            t
        }
    }
}

/// An object of a group in the group's frame, before the group is placed.
struct Member {
    t: Template,
    /// Centre in the group frame.
    centre: Vector3<f64>,
    level: u32,
    /// Index in the group of the member this one rests on.
    support: Option<usize>,
    /// A second member it rests on (the valley of two coils).
    second_support: Option<usize>,
    yaw: f64,
}

/// Lays out a group of `class` in `arrangement` and places it at (x, y, floor_z) with `yaw`.
/// Returns the objects (ids from `next_id`) and the group's footprint radius.
#[allow(clippy::too_many_arguments)]
pub fn lay_out_group(
    rng: &mut Rng,
    class: &str,
    arrangement: Arrangement,
    group: u32,
    next_id: &mut u16,
) -> (Vec<SceneObject>, f64) {
    let base = template(class, rng);
    let mut members: Vec<Member> = Vec::new();
    let on_floor = |t: Template, x: f64, y: f64| Member {
        centre: Vector3::new(x, y, t.height / 2.0),
        level: 0,
        support: None,
        second_support: None,
        yaw: 0.0,
        t,
    };
    match arrangement {
        Arrangement::SideBySide => {
            let n = rng.int(2, 4) as usize;
            let mut y = 0.0;
            for i in 0..n {
                let t = if i == 0 {
                    base.clone()
                } else {
                    template(class, rng)
                };
                if i > 0 {
                    y += members[i - 1].t.half_y + rng.range(0.0, 1.0) + t.half_y;
                }
                members.push(on_floor(t, 0.0, y));
            }
            let mid = y / 2.0;
            members.iter_mut().for_each(|m| m.centre.y -= mid);
        }
        Arrangement::Stacked if base.lying_radius.is_some() => {
            // Coils and lying cylinders: the second tier sits in the gap of two below.
            let r = base.lying_radius.unwrap();
            let gap = rng.range(0.05, 0.6) * r;
            let half_s = r + gap / 2.0;
            members.push(on_floor(base.clone(), 0.0, -half_s));
            members.push(on_floor(base.clone(), 0.0, half_s));
            let rise = ((2.0 * r).powi(2) - half_s * half_s).sqrt();
            members.push(Member {
                centre: Vector3::new(0.0, 0.0, r + rise),
                level: 1,
                support: Some(0),
                second_support: Some(1),
                yaw: 0.0,
                t: base,
            });
        }
        Arrangement::Stacked => {
            let levels = rng.int(2, 3) as usize;
            let mut z = 0.0;
            for i in 0..levels {
                let t = base.clone();
                let jitter = 0.04 * t.half_x.min(t.half_y);
                let (x, y) = if i == 0 {
                    (0.0, 0.0)
                } else {
                    (rng.range(-jitter, jitter), rng.range(-jitter, jitter))
                };
                let yaw = if i == 0 {
                    0.0
                } else {
                    rng.range(-2.0, 2.0).to_radians()
                };
                members.push(Member {
                    centre: Vector3::new(x, y, z + t.height / 2.0),
                    level: i as u32,
                    support: i.checked_sub(1),
                    second_support: None,
                    yaw,
                    t: t.clone(),
                });
                z += t.height;
            }
        }
        _ => members.push(on_floor(base, 0.0, 0.0)),
    }
    let radius = members
        .iter()
        .map(|m| m.centre.x.abs().max(m.centre.y.abs()) + fast_hypot(m.t.half_x, m.t.half_y))
        .fold(0.0, f64::max);
    let first_id = *next_id;
    let objects = members
        .iter()
        .map(|m| {
            let id = *next_id;
            *next_id += 1;
            SceneObject {
                id,
                class: m.t.class.to_string(),
                shape: m.t.shape,
                pose: pose(rot_z(m.yaw) * m.t.rest, m.centre),
                size: m.t.size,
                stack_level: m.level,
                supported_by: m.support.map(|s| first_id + s as u16),
                also_supported_by: m
                    .second_support
                    .map(|s| first_id + s as u16)
                    .into_iter()
                    .collect(),
                material: m.t.material,
                inner_diameter: m.t.inner_diameter,
                variant: m.t.variant.map(str::to_string),
                group,
                heap: None,
            }
        })
        .collect();
    (objects, radius)
}

/// Moves group-frame objects to the world: rotate by `yaw` about z, then shift.
pub fn place_group(objects: &mut [SceneObject], x: f64, y: f64, z: f64, yaw: f64) {
    let r = rot_z(yaw);
    for o in objects {
        let rot = r * o.pose.rotation_matrix();
        let t = r * o.pose.translation_vector() + Vector3::new(x, y, z);
        o.pose = pose(rot, t);
    }
}

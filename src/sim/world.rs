//! The renderable world built from a [`Scene`]: every object and structure
//! element as placed solids, plus the bulk height field, with ray queries.
//! Building it from scene.json alone keeps a frame re-renderable from its files.

use super::geometry::{Placed, Ray, Solid, V3};
use super::heap::HeapField;
use super::scene::{HoldStructure, Material, Scene, SceneObject, Shape};
use crate::rng::{hash2, hash_unit};
use nalgebra::{Matrix3, Point3};

/// A placed solid with what the renderer needs to shade it.
#[derive(Debug, Clone)]
pub struct Part {
    pub placed: Placed,
    /// Mask id: the scene object's id, 0 for structure.
    pub id: u16,
    pub material: Material,
    /// Base colour (linear RGB) the texture modulates.
    pub tint: [f64; 3],
    /// Seeds the texture so neighbours look different.
    pub texture_seed: u64,
    /// Structure that cannot cast shadows onto anything (the floor slab).
    pub casts_shadow: bool,
}

/// Bulk material in the world.
#[derive(Debug, Clone)]
pub struct HeapPart {
    pub field: HeapField,
    pub id: u16,
    pub material: Material,
    pub tint: [f64; 3],
    pub texture_seed: u64,
}

/// What a ray hit.
#[derive(Debug, Clone, Copy)]
pub struct Hit {
    pub t: f64,
    pub point: Point3<f64>,
    /// World normal, turned to face the ray.
    pub normal: V3,
    pub id: u16,
    pub material: Material,
    pub tint: [f64; 3],
    pub texture_seed: u64,
    /// Texture coordinates: the hit in the part's local frame.
    pub local: V3,
}

#[derive(Debug, Clone)]
pub struct World {
    pub parts: Vec<Part>,
    pub heap: Option<HeapPart>,
}

/// Colour palettes (linear RGB) per material, for per-object variation.
fn palette(material: Material) -> &'static [[f64; 3]] {
    match material {
        Material::Rust => &[[0.30, 0.17, 0.10], [0.22, 0.14, 0.10], [0.35, 0.22, 0.14]],
        Material::Paint => &[
            [0.50, 0.10, 0.06],
            [0.08, 0.18, 0.40],
            [0.55, 0.45, 0.08],
            [0.30, 0.32, 0.33],
            [0.10, 0.30, 0.12],
            [0.60, 0.60, 0.58],
        ],
        Material::Steel => &[[0.45, 0.46, 0.48], [0.36, 0.37, 0.40], [0.55, 0.55, 0.56]],
        Material::Brass => &[[0.55, 0.42, 0.15]],
        Material::Wood => &[[0.55, 0.38, 0.20], [0.65, 0.50, 0.30], [0.45, 0.30, 0.16]],
        Material::Fabric => &[
            [0.75, 0.73, 0.68],
            [0.60, 0.58, 0.50],
            [0.15, 0.25, 0.55],
            [0.70, 0.62, 0.40],
        ],
        Material::Cardboard => &[[0.55, 0.40, 0.24], [0.62, 0.48, 0.30]],
        Material::Paper => &[[0.80, 0.80, 0.78], [0.70, 0.68, 0.62]],
        Material::Plastic => &[
            [0.70, 0.08, 0.06],
            [0.10, 0.35, 0.65],
            [0.80, 0.65, 0.05],
            [0.40, 0.60, 0.75],
        ],
        Material::Rubber => &[[0.05, 0.05, 0.05], [0.12, 0.12, 0.12]],
        Material::Ore => &[[0.30, 0.14, 0.09], [0.22, 0.20, 0.20], [0.36, 0.20, 0.12]],
        Material::Coal => &[[0.035, 0.035, 0.04], [0.05, 0.048, 0.045]],
        Material::Grain => &[[0.62, 0.48, 0.22], [0.70, 0.58, 0.30]],
        Material::Sand => &[[0.58, 0.50, 0.36], [0.50, 0.44, 0.34], [0.65, 0.65, 0.63]],
    }
}

/// A per-object colour: a palette entry varied by ±15 %.
pub fn object_tint(material: Material, seed: u64, key: u64) -> [f64; 3] {
    let p = palette(material);
    let base = p[(hash2(seed, key) % p.len() as u64) as usize];
    let v = 0.85 + 0.3 * hash_unit(seed, key, 1);
    [base[0] * v, base[1] * v, base[2] * v]
}

/// Rotation whose columns are the local x, y, z axes in world coordinates.
fn from_axes(x: V3, y: V3, z: V3) -> Matrix3<f64> {
    Matrix3::from_columns(&[x, y, z])
}

/// Rotation taking local z onto local x (a solid of revolution lying along x).
fn z_to_x() -> Matrix3<f64> {
    from_axes(
        V3::new(0.0, 0.0, -1.0),
        V3::new(0.0, 1.0, 0.0),
        V3::new(1.0, 0.0, 0.0),
    )
}

/// The object's solids in its local frame (rotation, offset).
pub fn object_solids(obj: &SceneObject) -> Vec<(Solid, Matrix3<f64>, V3)> {
    let [sx, sy, sz] = obj.size;
    let id = Matrix3::identity();
    let o = V3::zeros();
    let bore = obj.inner_diameter.unwrap_or(0.0) / 2.0;
    match obj.shape {
        Shape::Box => vec![(
            Solid::Box {
                half: V3::new(sx, sy, sz) / 2.0,
            },
            id,
            o,
        )],
        Shape::Cylinder => vec![(
            Solid::Tube {
                r_out: sx / 2.0,
                r_in: 0.0,
                half_len: sz / 2.0,
            },
            id,
            o,
        )],
        Shape::Tube => vec![(
            Solid::Tube {
                r_out: sx / 2.0,
                r_in: bore,
                half_len: sz / 2.0,
            },
            id,
            o,
        )],
        Shape::HexPrism => vec![(
            Solid::HexPrism {
                r_corner: sx / 2.0,
                r_in: bore,
                half_len: sz / 2.0,
            },
            id,
            o,
        )],
        Shape::Gear => {
            const TEETH: usize = 18;
            let r_tip = sx / 2.0;
            let r_root = r_tip * 0.86;
            let mut parts = vec![(
                Solid::Tube {
                    r_out: r_root,
                    r_in: bore,
                    half_len: sz / 2.0,
                },
                id,
                o,
            )];
            let tooth_w = std::f64::consts::PI * r_root / TEETH as f64;
            for k in 0..TEETH {
                let a = k as f64 * std::f64::consts::TAU / TEETH as f64;
                let (c, s) = (a.cos(), a.sin());
                let rot = from_axes(V3::new(c, s, 0.0), V3::new(-s, c, 0.0), V3::z());
                let r_mid = 0.5 * (r_root * 0.97 + r_tip);
                let half = V3::new(0.5 * (r_tip - r_root * 0.97), tooth_w / 2.0, sz / 2.0);
                parts.push((Solid::Box { half }, rot, V3::new(c * r_mid, s * r_mid, 0.0)));
            }
            parts
        }
        Shape::Bundle => {
            // Pipes along local x in a 3-2-3 hexagonal pack filling the width.
            let d = sy / 3.0;
            let r = d / 2.0;
            let row_dz = d * 3f64.sqrt() / 2.0;
            let mut parts = Vec::new();
            for (row, count) in [(-1.0, 3), (0.0, 2), (1.0, 3)] {
                for i in 0..count {
                    let y = (i as f64 - (count as f64 - 1.0) / 2.0) * d;
                    let tube = Solid::Tube {
                        r_out: r,
                        r_in: r * 0.82,
                        half_len: sx / 2.0,
                    };
                    parts.push((tube, z_to_x(), V3::new(0.0, y, row * row_dz)));
                }
            }
            parts
        }
        Shape::Compound => compound_parts(obj),
        Shape::Heap => Vec::new(),
    }
}

/// The object's centre of mass in the world frame, for one density throughout (the
/// simulator gives an object one material): the volume-weighted centre of its solids.
/// It is the pose origin for symmetric shapes, but not for compound ones: a
/// screwdriver's lies in its handle, not on its shaft at the middle of its length.
pub fn centre_of_mass(obj: &SceneObject) -> V3 {
    let (mut sum, mut volume) = (V3::zeros(), 0.0);
    for (solid, _, offset) in object_solids(obj) {
        let v = match solid {
            Solid::Box { half } => 8.0 * half.x * half.y * half.z,
            Solid::Tube {
                r_out,
                r_in,
                half_len,
            } => std::f64::consts::PI * (r_out * r_out - r_in * r_in) * 2.0 * half_len,
            Solid::HexPrism {
                r_corner,
                r_in,
                half_len,
            } => {
                (1.5 * 3f64.sqrt() * r_corner * r_corner - std::f64::consts::PI * r_in * r_in)
                    * 2.0
                    * half_len
            }
        };
        // Every solid is symmetric about its own centre, its offset.
        sum += offset * v;
        volume += v;
    }
    let local = if volume > 0.0 {
        sum / volume
    } else {
        V3::zeros()
    };
    obj.pose.rotation_matrix() * local + obj.pose.translation_vector()
}

/// Multi-part bench objects, each along local x (screwdriver) or z (weight).
fn compound_parts(obj: &SceneObject) -> Vec<(Solid, Matrix3<f64>, V3)> {
    let [sx, sy, sz] = obj.size;
    match obj.class.as_str() {
        "screwdriver" => {
            let handle_len = 0.42 * sx;
            let shaft_len = sx - handle_len;
            let r_handle = sy.min(sz) / 2.0;
            let r_shaft = r_handle * 0.26;
            vec![
                (
                    Solid::Tube {
                        r_out: r_handle,
                        r_in: 0.0,
                        half_len: handle_len / 2.0,
                    },
                    z_to_x(),
                    V3::new(-sx / 2.0 + handle_len / 2.0, 0.0, 0.0),
                ),
                (
                    Solid::Tube {
                        r_out: r_shaft,
                        r_in: 0.0,
                        half_len: shaft_len / 2.0,
                    },
                    z_to_x(),
                    V3::new(sx / 2.0 - shaft_len / 2.0, 0.0, r_shaft - r_handle),
                ),
            ]
        }
        _ => {
            // A calibration weight: body, neck and knob stacked along z.
            let r = sx / 2.0;
            let body = 0.72 * sz;
            let neck = 0.1 * sz;
            let knob = sz - body - neck;
            let z0 = -sz / 2.0;
            let id = Matrix3::identity();
            vec![
                (
                    Solid::Tube {
                        r_out: r,
                        r_in: 0.0,
                        half_len: body / 2.0,
                    },
                    id,
                    V3::new(0.0, 0.0, z0 + body / 2.0),
                ),
                (
                    Solid::Tube {
                        r_out: r * 0.45,
                        r_in: 0.0,
                        half_len: neck / 2.0,
                    },
                    id,
                    V3::new(0.0, 0.0, z0 + body + neck / 2.0),
                ),
                (
                    Solid::Tube {
                        r_out: r * 0.62,
                        r_in: 0.0,
                        half_len: knob / 2.0,
                    },
                    id,
                    V3::new(0.0, 0.0, z0 + body + neck + knob / 2.0),
                ),
            ]
        }
    }
}

/// The object's solids placed in the world.
pub fn placed_solids(obj: &SceneObject) -> Vec<Placed> {
    let r = obj.pose.rotation_matrix();
    let t = obj.pose.translation_vector();
    object_solids(obj)
        .into_iter()
        .map(|(solid, lr, lt)| Placed::new(solid, r * lr, r * lt + t))
        .collect()
}

/// Signed distance to an object (the minimum over its parts).
pub fn object_sdf(obj: &SceneObject, p: &Point3<f64>) -> f64 {
    placed_solids(obj)
        .iter()
        .map(|s| s.sdf(p))
        .fold(f64::INFINITY, f64::min)
}

fn aabb_box(lo: V3, hi: V3) -> Placed {
    Placed::new(
        Solid::Box {
            half: (hi - lo) / 2.0,
        },
        Matrix3::identity(),
        (hi + lo) / 2.0,
    )
}

/// The fixed structure (hold, deck, coaming, or the bench table) as parts, without cargo.
/// The depth model's structure prior traces exactly these, so training and serving agree.
pub fn structure_parts(
    structure_of_hold: Option<&HoldStructure>,
    table_z: Option<f64>,
    key: u64,
) -> Vec<Part> {
    let mut parts = Vec::new();
    let mut structure = |placed: Placed, material: Material, salt: u64, casts_shadow: bool| {
        parts.push(Part {
            placed,
            id: 0,
            material,
            tint: object_tint(material, key, 1000 + salt),
            texture_seed: hash2(key, 1000 + salt),
            casts_shadow,
        });
    };
    if let Some(s) = structure_of_hold {
        let (lo, hi) = (V3::from(s.hold.min), V3::from(s.hold.max));
        let f = s.floor_z;
        let deck = hi.z;
        structure(
            aabb_box(
                V3::new(lo.x - 1.0, lo.y - 1.0, f - 1.0),
                V3::new(hi.x + 1.0, hi.y + 1.0, f),
            ),
            Material::Rust,
            0,
            false,
        );
        // Walls, from below the floor to the deck.
        structure(
            aabb_box(
                V3::new(lo.x - 1.0, lo.y - 1.0, f - 1.0),
                V3::new(lo.x, hi.y + 1.0, deck),
            ),
            Material::Paint,
            1,
            true,
        );
        structure(
            aabb_box(
                V3::new(hi.x, lo.y - 1.0, f - 1.0),
                V3::new(hi.x + 1.0, hi.y + 1.0, deck),
            ),
            Material::Paint,
            1,
            true,
        );
        structure(
            aabb_box(
                V3::new(lo.x - 1.0, lo.y - 1.0, f - 1.0),
                V3::new(hi.x + 1.0, lo.y, deck),
            ),
            Material::Paint,
            2,
            true,
        );
        structure(
            aabb_box(
                V3::new(lo.x - 1.0, hi.y, f - 1.0),
                V3::new(hi.x + 1.0, hi.y + 1.0, deck),
            ),
            Material::Paint,
            2,
            true,
        );
        // Hopper slopes rising from the tank top's edges to the side walls.
        let a = s.hopper.angle;
        let w = s.hopper.tank_top_half_width;
        let run = hi.y - w;
        if run > 0.05 {
            let thick = 2.0;
            let len = run / a.cos() + 2.0;
            for side in [-1.0f64, 1.0] {
                let up = V3::new(0.0, side * a.cos(), a.sin());
                let normal = V3::new(0.0, -side * a.sin(), a.cos());
                let mid = V3::new(
                    0.5 * (lo.x + hi.x),
                    side * (w + run / 2.0),
                    f + run * a.tan() / 2.0,
                );
                // x = up × normal = side·x̂ keeps the frame right-handed.
                let rot = from_axes(V3::x() * side, up, normal);
                let centre = mid - normal * (thick / 2.0);
                let half = V3::new((hi.x - lo.x) / 2.0, len / 2.0, thick / 2.0);
                structure(
                    Placed::new(Solid::Box { half }, rot, centre),
                    Material::Rust,
                    3,
                    true,
                );
            }
        }
        // Deck around the hatch opening, then the coaming on its edge.
        let (h0, h1) = (s.hatch.min, s.hatch.max);
        let d0 = deck - 0.4;
        // The deck runs 12 m past the hold on every side: far enough to fill the view from 30 m.
        let (bx0, by0, bx1, by1) = (lo.x - 12.0, lo.y - 12.0, hi.x + 12.0, hi.y + 12.0);
        structure(
            aabb_box(V3::new(bx0, by0, d0), V3::new(h0[0], by1, deck)),
            Material::Paint,
            4,
            true,
        );
        structure(
            aabb_box(V3::new(h1[0], by0, d0), V3::new(bx1, by1, deck)),
            Material::Paint,
            4,
            true,
        );
        structure(
            aabb_box(V3::new(h0[0], by0, d0), V3::new(h1[0], h0[1], deck)),
            Material::Paint,
            4,
            true,
        );
        structure(
            aabb_box(V3::new(h0[0], h1[1], d0), V3::new(h1[0], by1, deck)),
            Material::Paint,
            4,
            true,
        );
        let c = 0.3;
        let top = s.hatch.z;
        structure(
            aabb_box(
                V3::new(h0[0] - c, h0[1] - c, deck),
                V3::new(h0[0], h1[1] + c, top),
            ),
            Material::Paint,
            5,
            true,
        );
        structure(
            aabb_box(
                V3::new(h1[0], h0[1] - c, deck),
                V3::new(h1[0] + c, h1[1] + c, top),
            ),
            Material::Paint,
            5,
            true,
        );
        structure(
            aabb_box(V3::new(h0[0], h0[1] - c, deck), V3::new(h1[0], h0[1], top)),
            Material::Paint,
            5,
            true,
        );
        structure(
            aabb_box(V3::new(h0[0], h1[1], deck), V3::new(h1[0], h1[1] + c, top)),
            Material::Paint,
            5,
            true,
        );
    }
    if let Some(z) = table_z {
        let material = if hash2(key, 77) % 2 == 0 {
            Material::Wood
        } else {
            Material::Plastic
        };
        structure(
            aabb_box(V3::new(-3.0, -3.0, z - 0.05), V3::new(3.0, 3.0, z)),
            material,
            6,
            false,
        );
    }
    parts
}

impl World {
    pub fn from_scene(scene: &Scene) -> Self {
        let key = hash2(scene.seed, scene.index);
        let mut parts = structure_parts(scene.structure.as_ref(), scene.table_z, key);
        let floor_z = scene.structure.as_ref().map(|s| s.floor_z).unwrap_or(0.0);
        let mut heap = None;
        for obj in &scene.objects {
            let tint = object_tint(obj.material, key, obj.id as u64);
            let texture_seed = hash2(key, obj.id as u64);
            if let Some(h) = &obj.heap {
                heap = Some(HeapPart {
                    field: HeapField::new(h, floor_z),
                    id: obj.id,
                    material: obj.material,
                    tint,
                    texture_seed,
                });
                continue;
            }
            for placed in placed_solids(obj) {
                parts.push(Part {
                    placed,
                    id: obj.id,
                    material: obj.material,
                    tint,
                    texture_seed,
                    casts_shadow: true,
                });
            }
        }
        Self { parts, heap }
    }

    /// Nearest hit among the candidate parts (all parts when `candidates` is None).
    pub fn trace(&self, ray: &Ray, t_max: f64, candidates: Option<&[u32]>) -> Option<Hit> {
        let mut best_t = t_max;
        let mut best: Option<(usize, V3)> = None;
        let mut consider = |i: usize| {
            if let Some((t, n)) = self.parts[i].placed.intersect(ray, 1e-6, best_t) {
                best_t = t;
                best = Some((i, n));
            }
        };
        match candidates {
            Some(list) => list.iter().for_each(|&i| consider(i as usize)),
            None => (0..self.parts.len()).for_each(consider),
        }
        let mut hit = best.map(|(i, n)| {
            let part = &self.parts[i];
            let point = ray.origin + ray.dir * best_t;
            Hit {
                t: best_t,
                point,
                normal: if n.dot(&ray.dir) > 0.0 { -n } else { n },
                id: part.id,
                material: part.material,
                tint: part.tint,
                texture_seed: part.texture_seed,
                local: part.placed.to_local(&point).coords,
            }
        });
        if let Some(h) = &self.heap {
            if let Some(t) = h.field.intersect(ray, 1e-6, best_t) {
                let point = ray.origin + ray.dir * t;
                hit = Some(Hit {
                    t,
                    point,
                    normal: h.field.normal(point.x, point.y),
                    id: h.id,
                    material: h.material,
                    tint: h.tint,
                    texture_seed: h.texture_seed,
                    local: point.coords,
                });
            }
        }
        hit
    }

    /// Whether anything among `candidates` (shadow casters) blocks the ray before `t_max`.
    pub fn occluded(&self, ray: &Ray, t_max: f64, candidates: &[u32]) -> bool {
        candidates.iter().any(|&i| {
            self.parts[i as usize]
                .placed
                .intersect(ray, 1e-6, t_max)
                .is_some()
        }) || self
            .heap
            .as_ref()
            .is_some_and(|h| h.field.blocks(ray, t_max))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{generate_scene, Scenario, SceneSpec};

    fn bench_object(class: &str) -> SceneObject {
        let spec = SceneSpec {
            class: Some(class.to_string()),
            ..Default::default()
        };
        generate_scene(Scenario::Bench, 5, 0, 320, 240, &spec)
            .objects
            .into_iter()
            .find(|o| o.class == class)
            .expect("the scene holds the class asked for")
    }

    #[test]
    fn a_screwdrivers_centre_of_mass_lies_in_its_handle() {
        let s = bench_object("screwdriver");
        let along = s.pose.rotation_matrix().column(0).into_owned();
        let offset = (centre_of_mass(&s) - s.pose.translation_vector()).dot(&along);
        // Handle: 42 % of the length from the −x end; the shaft's radius is 0.26 of the
        // handle's, so it weighs 9 % as much: the centre sits 0.25 lengths toward the handle.
        let length = s.size[0];
        assert!(
            (offset / length + 0.2475).abs() < 0.005,
            "offset {offset} of length {length}"
        );
    }

    #[test]
    fn symmetric_objects_have_their_centre_of_mass_at_the_pose() {
        for class in ["box", "tape_roll", "hex_nut", "water_bottle"] {
            let o = bench_object(class);
            let d = centre_of_mass(&o) - o.pose.translation_vector();
            assert!(d.norm() < 1e-9, "{class}: {d:?}");
        }
    }
}

//! Scenario `hold`: a ship's hold under a crane-mounted camera, with unit cargo
//! or bulk heaps. Ranges follow ../shared/CARGO.md.

use super::cargo::{lay_out_group, place_group, HOLD_CLASSES};
use super::placement::{downward_camera, seen_point_on_plane};
use super::scene::*;
use super::{lighting, SceneSpec};
use crate::camera::RigidTransform;
use crate::rng::Rng;
use crate::sim::geometry::fast_hypot;
use nalgebra::Point3;

const BULK_MATERIALS: [(&str, Material); 6] = [
    ("iron_ore", Material::Ore),
    ("coal", Material::Coal),
    ("bauxite", Material::Ore),
    ("sand", Material::Sand),
    ("cement_clinker", Material::Sand),
    ("grain", Material::Grain),
];

pub fn generate(
    rng: &mut Rng,
    seed: u64,
    index: u64,
    width: u32,
    height: u32,
    spec: &SceneSpec,
) -> Scene {
    // The hold: Handysize to Panamax proportions.
    let half_len = rng.range(10.0, 14.0);
    let half_breadth = rng.range(7.5, 16.0);
    let deck_z = rng.range(11.0, 20.0);
    let hatch_hx = half_len * rng.range(0.57, 0.72);
    let hatch_hy = half_breadth * rng.range(0.5, 0.7);
    let coaming_height = rng.range(0.6, 2.0);
    let structure = HoldStructure {
        floor_z: 0.0,
        hold: Aabb3 {
            min: [-half_len, -half_breadth, 0.0],
            max: [half_len, half_breadth, deck_z],
        },
        hatch: Hatch {
            min: [-hatch_hx, -hatch_hy],
            max: [hatch_hx, hatch_hy],
            z: deck_z + coaming_height,
        },
        coaming_height,
        hopper: Hopper {
            tank_top_half_width: half_breadth * rng.range(0.6, 0.8),
            angle: rng.range(40.0, 50.0).to_radians(),
        },
    };
    // The camera: 8–30 m above the tank top; below the deck it hangs inside the hatch.
    let cam_z = rng.range(8.0, 30.0);
    let inset = if cam_z < deck_z { 0.8 } else { 0.6 };
    let position = Point3::new(
        rng.range(-inset, inset) * hatch_hx,
        rng.range(-inset, inset) * hatch_hy,
        cam_z,
    );
    let camera = downward_camera(rng, width, height, position, 25.0, (50.0, 80.0));

    let bulk = spec
        .bulk
        .unwrap_or_else(|| spec.class.is_none() && rng.chance(0.3));
    let mut objects = Vec::new();
    let arrangement;
    let tank_top = structure.hopper.tank_top_half_width;
    if bulk {
        arrangement = Arrangement::Bulk;
        objects.push(bulk_heap(rng, &structure));
    } else {
        let groups = spec.groups.unwrap_or_else(|| rng.int(1, 5) as u32);
        let mut next_id = 1u16;
        let mut footprints: Vec<(f64, f64, f64)> = Vec::new();
        let mut kinds = Vec::new();
        for g in 0..groups {
            let class = match (g, spec.class.as_deref()) {
                (0, Some(c)) => c.to_string(),
                _ => rng.pick(&HOLD_CLASSES).to_string(),
            };
            let arr = match (g, spec.arrangement) {
                (0, Some(a)) => a,
                _ => *rng.pick(&[
                    Arrangement::Alone,
                    Arrangement::SideBySide,
                    Arrangement::Stacked,
                ]),
            };
            let (mut group, radius) = lay_out_group(rng, &class, arr, g, &mut next_id);
            let mut placed = false;
            for _ in 0..40 {
                let Some((x, y)) =
                    seen_point_on_plane(rng, &camera, 0.0, if g == 0 { 0.5 } else { 0.9 })
                else {
                    continue;
                };
                let fits_floor =
                    x.abs() + radius < half_len - 0.3 && y.abs() + radius < tank_top - 0.2;
                let clear = footprints
                    .iter()
                    .all(|&(fx, fy, fr)| fast_hypot(fx - x, fy - y) > fr + radius + 0.3);
                if fits_floor && clear {
                    let yaw = rng.range(0.0, std::f64::consts::TAU);
                    place_group(&mut group, x, y, structure.floor_z, yaw);
                    footprints.push((x, y, radius));
                    placed = true;
                    break;
                }
            }
            if placed {
                kinds.push(arr);
                objects.extend(group);
            } else {
                next_id -= group.len() as u16;
            }
        }
        arrangement = match kinds.as_slice() {
            [] => Arrangement::Alone,
            [a, rest @ ..] if rest.iter().all(|b| b == a) => *a,
            _ => Arrangement::Mixed,
        };
    }
    // Unit loads: tongs or a two-jaw grab. Bulk: a clamshell grab, sized as
    // CARGO.md's 10–15 m³ grabs (open span 5–6 m, shells 2.5–3 m wide, bite
    // 0.5–1.5 m). The same number of draws either way keeps the rest of the
    // scene's random stream unchanged.
    let two_jaw = rng.chance(0.5);
    let (opening, jaw_width, finger_depth) = (rng.f64(), rng.f64(), rng.f64());
    let capacity = rng.range(8.0, 16.0);
    let lerp = |t: f64, lo: f64, hi: f64| lo + (hi - lo) * t;
    let gripper = if bulk {
        Gripper {
            kind: "clamshell_grab".to_string(),
            max_opening: lerp(opening, 5.0, 6.0),
            jaw_width: lerp(jaw_width, 2.5, 3.0),
            finger_depth: lerp(finger_depth, 0.5, 1.5),
            jaw_thickness: Some(0.3),
            capacity_m3: Some(capacity),
        }
    } else {
        Gripper {
            kind: if two_jaw { "two_jaw_grab" } else { "tongs" }.to_string(),
            max_opening: lerp(opening, 2.2, 3.0),
            jaw_width: lerp(jaw_width, 0.25, 0.5),
            finger_depth: lerp(finger_depth, 0.3, 0.6),
            jaw_thickness: Some(0.15),
            capacity_m3: Some(capacity),
        }
    };
    let (lights, imaging) = lighting::hold(rng, &structure);
    Scene {
        scenario: Scenario::Hold,
        seed,
        index,
        camera,
        structure: Some(structure),
        table_z: None,
        arrangement,
        objects,
        gripper,
        lights,
        imaging,
        sensor: spec.sensor.then_some(SensorModel {
            sigma0: 0.01,
            sigma_quadratic: 1e-4,
            max_range: 60.0,
            grazing_cos: 0.1,
            dark_albedo: 0.04,
            dropout: 0.01,
        }),
    }
}

/// A bulk cargo: a partly emptied fill with cones, ridges and grab craters.
fn bulk_heap(rng: &mut Rng, s: &HoldStructure) -> SceneObject {
    let (name, material) = *rng.pick(&BULK_MATERIALS);
    let angle = rng.range(28.0, 40.0).to_radians();
    let fill_level = rng.range(0.0, 3.0);
    let (hx, hy) = (s.hold.max[0], s.hopper.tank_top_half_width);
    let mut cones = Vec::new();
    for _ in 0..rng.int(1, 3) {
        cones.push([
            rng.range(-0.7, 0.7) * hx,
            rng.range(-0.6, 0.6) * hy,
            fill_level + rng.range(1.5, 6.0),
        ]);
    }
    let mut ridges = Vec::new();
    for _ in 0..rng.int(0, 2) {
        let (x, y) = (rng.range(-0.6, 0.6) * hx, rng.range(-0.5, 0.5) * hy);
        let (a, l) = (rng.range(0.0, std::f64::consts::PI), rng.range(3.0, 10.0));
        ridges.push([
            x - a.cos() * l / 2.0,
            y - a.sin() * l / 2.0,
            x + a.cos() * l / 2.0,
            y + a.sin() * l / 2.0,
            fill_level + rng.range(1.0, 4.0),
        ]);
    }
    let mut craters = Vec::new();
    for _ in 0..rng.int(0, 4) {
        let r = rng.range(1.5, 3.0);
        // Bounded depth keeps the crater walls no steeper than the angle of repose.
        craters.push([
            rng.range(-0.7, 0.7) * hx,
            rng.range(-0.6, 0.6) * hy,
            r,
            rng.range(0.3, 0.5) * r * angle.tan(),
        ]);
    }
    let top = cones
        .iter()
        .map(|c| c[2])
        .chain(ridges.iter().map(|r| r[4]))
        .fold(fill_level, f64::max);
    SceneObject {
        id: 1,
        class: "bulk".to_string(),
        shape: Shape::Heap,
        pose: RigidTransform::from_parts(
            &nalgebra::Matrix3::identity(),
            &nalgebra::Vector3::new(0.0, 0.0, top / 2.0),
        ),
        size: [2.0 * hx, 2.0 * s.hold.max[1], top],
        stack_level: 0,
        supported_by: None,
        also_supported_by: Vec::new(),
        material,
        inner_diameter: None,
        variant: Some(name.to_string()),
        group: 0,
        heap: Some(Heap {
            fill_level,
            repose_angle: angle,
            cones,
            ridges,
            craters,
            bounds_min: [s.hold.min[0], s.hold.min[1]],
            bounds_max: [s.hold.max[0], s.hold.max[1]],
        }),
    }
}

//! Judging a plan against the simulator's ground truth, shared by the planner's
//! own acceptance test and the service's placement test.
#![allow(dead_code)]

use nalgebra::{Matrix3, Vector3};
use quaygrasp::grasp::{Grasp, GraspKind};
use quaygrasp::sim;
use quaygrasp::sim::scene::{Scene, Shape};

/// Whether world point `p` is inside the object's box grown by `margin`.
pub fn in_box(o: &quaygrasp::sim::scene::SceneObject, p: [f64; 3], margin: f64) -> bool {
    let r: Matrix3<f64> = o.pose.rotation_matrix();
    let local = r.transpose() * (Vector3::from(p) - o.pose.translation_vector());
    (0..3).all(|i| local[i].abs() <= o.size[i] / 2.0 + margin)
}

/// The object a pick lies on: the highest whose grown box holds the position.
pub fn picked_object<'a>(
    scene: &'a Scene,
    g: &Grasp,
    margin: f64,
) -> Option<&'a quaygrasp::sim::scene::SceneObject> {
    scene
        .objects
        .iter()
        .filter(|o| o.shape != Shape::Heap && in_box(o, g.position, margin))
        .max_by(|a, b| a.pose.translation[2].total_cmp(&b.pose.translation[2]))
}

/// The bulk surface as rendered: the highest ground-truth point of the heap
/// (mask id) per 0.25 m cell. The simulator's analytic heap and its ray
/// marcher disagree in places, so the rendered surface is the truth the
/// planner's input shows.
pub struct Surface {
    x0: f64,
    y0: f64,
    n: usize,
    z: Vec<f64>,
}

impl Surface {
    const CELL: f64 = 0.25;

    fn of(frame: &sim::Frame) -> Option<Surface> {
        let heap_id = frame.scene.objects.iter().find(|o| o.heap.is_some())?.id;
        let cam = &frame.scene.camera;
        let st = frame.scene.structure.as_ref()?;
        let (x0, y0) = (st.hold.min[0], st.hold.min[1]);
        let n = (((st.hold.max[0] - x0).max(st.hold.max[1] - y0)) / Self::CELL) as usize + 1;
        let mut z = vec![f64::NAN; n * n];
        let w = frame.images.width as usize;
        for (k, &d) in frame.images.depth.iter().enumerate() {
            if d <= 0.0 || frame.images.mask[k] != heap_id {
                continue;
            }
            let p = cam.pixel_to_world((k % w) as f64, (k / w) as f64, d as f64);
            let (i, j) = (
                ((p.x - x0) / Self::CELL) as usize,
                ((p.y - y0) / Self::CELL) as usize,
            );
            if i < n && j < n {
                let c = &mut z[j * n + i];
                if !(c.is_finite() && *c >= p.z) {
                    *c = p.z;
                }
            }
        }
        Some(Surface { x0, y0, n, z })
    }

    /// Highest rendered material within one cell of (x, y).
    fn at(&self, x: f64, y: f64) -> Option<f64> {
        let (fi, fj) = ((x - self.x0) / Self::CELL, (y - self.y0) / Self::CELL);
        let mut best: Option<f64> = None;
        for dj in -1i64..=1 {
            for di in -1i64..=1 {
                let (i, j) = (fi as i64 + di, fj as i64 + dj);
                if i >= 0 && j >= 0 && (i as usize) < self.n && (j as usize) < self.n {
                    let v = self.z[j as usize * self.n + i as usize];
                    if v.is_finite() {
                        best = Some(best.map_or(v, |b| b.max(v)));
                    }
                }
            }
        }
        best
    }
}

/// The acceptance criterion (see the file's docs).
pub fn on_real_object(frame: &sim::Frame, g: &Grasp, margin: f64) -> bool {
    let scene = &frame.scene;
    let fd = scene.gripper.finger_depth;
    let floor_z = scene.structure.as_ref().map(|s| s.floor_z).unwrap_or(0.0);
    match g.kind {
        GraspKind::Pick => picked_object(scene, g, margin).is_some(),
        GraspKind::Dig => Surface::of(frame).is_some_and(|surf| {
            let (x, y, z) = (g.position[0], g.position[1], g.position[2]);
            let (ax, ay) = (
                g.closing_axis[0] * g.width / 2.0,
                g.closing_axis[1] * g.width / 2.0,
            );
            let Some(here) = surf.at(x, y) else {
                return false;
            };
            let jaws = [surf.at(x + ax, y + ay), surf.at(x - ax, y - ay)]
                .into_iter()
                .flatten()
                .fold(f64::MIN, f64::max);
            // Over material, jaw tips not above the surface at the centre
            // and not below the tank top, jaws reaching into the material.
            here > floor_z + 0.1
                && z - fd / 2.0 <= here + 0.3
                && z - fd / 2.0 >= floor_z - 0.05
                && z + fd / 2.0 >= jaws - fd - 0.3
        }),
    }
}

/// Ground-truth width along the closing axis, where it is well defined:
/// boxes (sum of projected extents) and upright cylinders (the diameter).
pub fn true_width(o: &quaygrasp::sim::scene::SceneObject, axis: [f64; 3]) -> Option<f64> {
    let r = o.pose.rotation_matrix();
    let upright = r[(2, 2)].abs() > 0.99;
    match o.shape {
        Shape::Box if upright => {
            let a = Vector3::from(axis);
            Some((0..2).map(|i| r.column(i).dot(&a).abs() * o.size[i]).sum())
        }
        Shape::Cylinder | Shape::Tube if upright => Some(o.size[0]),
        _ => None,
    }
}

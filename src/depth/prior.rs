//! The depth model's second input, the *prior*: for each pixel, the depth (over h) of
//! what the camera would see if the scene were empty.
//!
//! - With a known hold ([`Workspace`]: hold box, hatch opening, coaming), the prior is
//!   the empty hold traced by the simulator's own ray caster: tank top, walls, deck and
//!   coaming. Cargo can only stand in front of it, so the network predicts a fraction
//!   of the prior and never has to guess the hold's depth or the deck's height.
//! - Without one (or for a model trained before the structure prior), it is the
//!   reference plane alone ([`fill_plane_prior`](super::preprocess::fill_plane_prior)).
//!
//! Training computes the same prior with `quaygrasp prior`, so the two cannot drift.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use nalgebra::Point3;
use rayon::prelude::*;

use super::preprocess::{plane_prior_at, PRIOR_MAX};
use crate::camera::{Intrinsics, RigidTransform};
use crate::grasp::Workspace;
use crate::sim::geometry::Ray;
use crate::sim::scene::{Aabb3, Hatch, HoldStructure, Hopper};
use crate::sim::world::{structure_parts, Part};

/// The empty hold a [`Workspace`] describes, as the ray caster's parts.
///
/// The workspace does not describe hopper side tanks, so the prior has none: the
/// network learns the slopes from the image, as it learns the cargo.
#[derive(Debug, Clone)]
pub struct StructurePrior {
    /// Tank top, walls, deck and coaming.
    parts: Vec<Part>,
    /// The reference plane (tank top) the prior is normalised by.
    floor_z: f64,
}

impl StructurePrior {
    /// The prior geometry of `workspace`; its tank top is `hold_min.z`.
    pub fn new(workspace: &Workspace) -> Self {
        let hold = HoldStructure {
            floor_z: workspace.tank_top_z(),
            hold: Aabb3 {
                min: workspace.hold_min,
                max: workspace.hold_max,
            },
            hatch: Hatch {
                min: workspace.hatch_min,
                max: workspace.hatch_max,
                z: workspace.hatch_z,
            },
            coaming_height: workspace.hatch_z - workspace.hold_max[2],
            // A flat tank top out to the walls: no hopper slope.
            hopper: Hopper {
                tank_top_half_width: workspace.hold_max[1],
                angle: 0.0,
            },
        };
        Self {
            parts: structure_parts(Some(&hold), None, 0),
            floor_z: hold.floor_z,
        }
    }

    /// Height of the reference plane (the tank top).
    pub fn floor_z(&self) -> f64 {
        self.floor_z
    }

    /// Writes the prior for one frame at `size` (row-major) into `out`: Z/h of the first
    /// structure hit, clamped like the plane prior, or the plane prior where a ray
    /// misses everything. `k` must already be at `size`.
    pub fn fill(
        &self,
        k: &Intrinsics,
        camera_to_world: &RigidTransform,
        size: (u32, u32),
        out: &mut [f32],
    ) {
        let rotation = camera_to_world.rotation_matrix();
        let origin = Point3::from(camera_to_world.translation_vector());
        let h = origin.z - self.floor_z;
        let r2 = camera_to_world.rotation[2];
        let width = size.0 as usize;
        out.par_chunks_mut(width).enumerate().for_each(|(v, row)| {
            for (u, value) in row.iter_mut().enumerate() {
                let (uf, vf) = (u as f64, v as f64);
                let ray = Ray {
                    origin,
                    dir: rotation * k.ray_direction(uf, vf),
                };
                *value = match self.first_hit(&ray) {
                    // t is Z: the direction's camera-frame z is 1.
                    Some(t) => (t / h).min(PRIOR_MAX),
                    None => plane_prior_at(k, r2, uf, vf),
                } as f32;
            }
        });
    }

    fn first_hit(&self, ray: &Ray) -> Option<f64> {
        let mut best: Option<f64> = None;
        for part in &self.parts {
            let limit = best.unwrap_or(1e4);
            if let Some((t, _)) = part.placed.intersect(ray, 1e-6, limit) {
                best = Some(t);
            }
        }
        best
    }
}

/// Recently traced priors, keyed by everything the trace depends on, so a camera that
/// holds still (a fixed hatch camera, a crane waiting over a hold) pays the ray casting
/// (about 5 ms a 320×240 frame on two cores) once instead of on every frame.
///
/// The key is exact (the bits of every input), so a moved camera or a different hold
/// is a miss and never gets a stale prior.
#[derive(Debug)]
pub struct PriorCache {
    /// Most entries kept; the least recently used goes first.
    capacity: usize,
    /// Most recently used last.
    entries: Mutex<VecDeque<(PriorKey, Arc<[f32]>)>>,
}

/// The bits of the workspace, intrinsics, pose and size a prior was traced for.
#[derive(Debug, Clone, PartialEq, Eq)]
struct PriorKey(Vec<u64>);

impl PriorKey {
    fn new(
        workspace: &Workspace,
        k: &Intrinsics,
        camera_to_world: &RigidTransform,
        size: (u32, u32),
    ) -> Self {
        let camera = camera_to_world
            .rotation
            .iter()
            .flatten()
            .chain(&camera_to_world.translation)
            .chain([&k.fx, &k.fy, &k.cx, &k.cy])
            .copied();
        let bits = workspace
            .coordinates()
            .chain(camera)
            .map(f64::to_bits)
            .chain([u64::from(size.0), u64::from(size.1)])
            .collect();
        Self(bits)
    }
}

/// Whether [`PriorCache::get_or_trace`] found the prior or traced it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CacheOutcome {
    Hit,
    Miss,
}

impl PriorCache {
    /// A cache of at most `capacity` priors (each 4 bytes a model pixel: 300 KiB at
    /// 320×240); 0 disables it.
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity,
            entries: Mutex::new(VecDeque::with_capacity(capacity)),
        }
    }

    /// The prior of `workspace` for a camera with intrinsics `k` (already at `size`)
    /// at `camera_to_world`, from the cache or traced now (outside the lock, so
    /// concurrent misses trace in parallel).
    pub fn get_or_trace(
        &self,
        workspace: &Workspace,
        k: &Intrinsics,
        camera_to_world: &RigidTransform,
        size: (u32, u32),
    ) -> (Arc<[f32]>, CacheOutcome) {
        let key = PriorKey::new(workspace, k, camera_to_world, size);
        {
            let mut entries = self.lock();
            if let Some(i) = entries.iter().position(|(k, _)| *k == key) {
                let entry = entries.remove(i).expect("index from position");
                let map = entry.1.clone();
                entries.push_back(entry);
                return (map, CacheOutcome::Hit);
            }
        }
        let mut map = vec![0f32; size.0 as usize * size.1 as usize];
        StructurePrior::new(workspace).fill(k, camera_to_world, size, &mut map);
        let map: Arc<[f32]> = map.into();
        if self.capacity > 0 {
            let mut entries = self.lock();
            if !entries.iter().any(|(k, _)| *k == key) {
                if entries.len() >= self.capacity {
                    entries.pop_front();
                }
                entries.push_back((key, map.clone()));
            }
        }
        (map, CacheOutcome::Miss)
    }

    /// Priors held now.
    pub fn len(&self) -> usize {
        self.lock().len()
    }

    /// True when nothing is cached.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, VecDeque<(PriorKey, Arc<[f32]>)>> {
        // The entries stay consistent even if a holder panicked: every update is one call.
        self.entries.lock().unwrap_or_else(|e| e.into_inner())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::depth::preprocess::fill_plane_prior;

    fn workspace() -> Workspace {
        Workspace {
            hold_min: [-12.0, -9.0, 0.0],
            hold_max: [12.0, 9.0, 15.0],
            hatch_min: [-8.0, -5.0],
            hatch_max: [8.0, 5.0],
            hatch_z: 16.0,
        }
    }

    fn looking_down(z: f64) -> RigidTransform {
        // Camera x = world x, camera y = −world y, optical axis = −world z.
        RigidTransform {
            rotation: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
            translation: [0.0, 0.0, z],
        }
    }

    fn k() -> Intrinsics {
        Intrinsics {
            fx: 200.0,
            fy: 200.0,
            cx: 159.5,
            cy: 119.5,
        }
    }

    #[test]
    fn centre_sees_the_tank_top_and_edges_see_the_deck() {
        let prior = StructurePrior::new(&workspace());
        let size = (320, 240);
        let mut out = vec![0f32; 320 * 240];
        prior.fill(&k(), &looking_down(25.0), size, &mut out);
        // Straight down through the hatch: the tank top, Z = h.
        let centre = out[120 * 320 + 160];
        assert!((centre - 1.0).abs() < 1e-3, "centre {centre}");
        // The corner ray leaves the hatch opening: it lands on the deck 15 m up (Z/h = 10/25)
        // or on the coaming, never on the tank top.
        let corner = out[0];
        assert!(corner < 0.45 && corner > 0.35, "corner {corner}");
        // Nothing is further than the plane prior: the structure only occludes the floor.
        let mut plane = vec![0f32; 320 * 240];
        fill_plane_prior(&k(), &looking_down(25.0), size, &mut plane);
        assert!(out.iter().zip(&plane).all(|(s, p)| *s <= *p + 1e-5));
    }

    #[test]
    fn camera_inside_the_hatch_sees_the_walls_below_the_deck() {
        let prior = StructurePrior::new(&workspace());
        // 8 m above the tank top, 7 m below the deck: wide rays hit the hold walls.
        let wide = Intrinsics {
            fx: 60.0,
            fy: 60.0,
            cx: 159.5,
            cy: 119.5,
        };
        let mut out = vec![0f32; 320 * 240];
        prior.fill(&wide, &looking_down(8.0), (320, 240), &mut out);
        let edge = out[120 * 320];
        assert!(
            edge < 0.999,
            "the ±x walls end the rays before the floor ({edge})"
        );
    }
    #[test]
    fn cache_returns_the_traced_prior_and_misses_when_anything_moves() {
        let cache = PriorCache::new(2);
        let (ws, size) = (workspace(), (80, 60));
        let k = k().rescaled((320, 240), size);
        let pose = looking_down(25.0);
        let (first, outcome) = cache.get_or_trace(&ws, &k, &pose, size);
        assert_eq!(outcome, CacheOutcome::Miss);
        let mut traced = vec![0f32; 80 * 60];
        StructurePrior::new(&ws).fill(&k, &pose, size, &mut traced);
        assert_eq!(&first[..], &traced[..]);
        let (again, outcome) = cache.get_or_trace(&ws, &k, &pose, size);
        assert_eq!(outcome, CacheOutcome::Hit);
        assert!(Arc::ptr_eq(&first, &again));
        // A camera 1 mm higher, another hatch, other intrinsics: all misses.
        let moved = looking_down(25.001);
        assert_eq!(
            cache.get_or_trace(&ws, &k, &moved, size).1,
            CacheOutcome::Miss
        );
        let mut other = ws;
        other.hatch_max[0] = 7.5;
        assert_eq!(
            cache.get_or_trace(&other, &k, &pose, size).1,
            CacheOutcome::Miss
        );
        // Capacity 2: the first entry (least recently used) is gone now.
        assert_eq!(cache.len(), 2);
        assert_eq!(
            cache.get_or_trace(&ws, &k, &pose, size).1,
            CacheOutcome::Miss
        );
        let k2 = Intrinsics {
            fx: k.fx * 1.01,
            ..k
        };
        assert_eq!(
            cache.get_or_trace(&ws, &k2, &pose, size).1,
            CacheOutcome::Miss
        );
        assert_eq!(
            PriorCache::new(0).get_or_trace(&ws, &k, &pose, size).1,
            CacheOutcome::Miss
        );
    }
}

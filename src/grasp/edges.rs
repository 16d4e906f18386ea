//! A load's face directions from the colour image's edges.
//!
//! Under sensor noise of several centimetres a load's top layer outlines it
//! loosely: a 0.2 m sack under σ 7 cm measures nearly the same width at every
//! yaw, and its convex hull can lie 20–40° off its faces. The colour image,
//! where the request sends one, outlines the same load to a pixel. The edges
//! of a box-shaped load's top run along two perpendicular directions, so
//! every edge pixel votes for its direction modulo 90° (the angle taken four
//! times, as a unit vector, weighted by the edge's strength), and a load whose
//! votes agree has its faces there.
//!
//! An edge's direction in the image is carried onto the world's horizontal
//! plane through the camera: rays through a horizontal line at any height
//! meet another horizontal plane in a parallel line, so the top's edges and
//! its side faces' lower edges vote alike. Only vertical edges (a side face's
//! corners) and texture vote astray.

use image::RgbImage;
use nalgebra::{Point3, Vector3};

use crate::camera::CameraModel;

/// Votes for one load's face direction: Σ w·(cos 4φ, sin 4φ) and Σ w.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct FaceVotes {
    sum: [f64; 2],
    weight: f64,
}

impl FaceVotes {
    /// The faces' direction (radians, in [0, π/2)) when the votes agree by
    /// at least `min_coherence`: the length of their mean unit vector.
    pub fn direction(&self, min_coherence: f64) -> Option<f64> {
        if self.weight <= 0.0 {
            return None;
        }
        let coherence = self.sum[0].hypot(self.sum[1]) / self.weight;
        (coherence >= min_coherence)
            .then(|| (self.sum[1].atan2(self.sum[0]) / 4.0).rem_euclid(std::f64::consts::FRAC_PI_2))
    }
}

/// Each edge votes with its strength to this power: a load's outline
/// contrasts more with the floor than the floor's texture with itself, and
/// the cube lets the outline outvote it (a sack on a rusty tank top, hold
/// seed 14 attempt 181: coherence 0.28 with the strength, 0.40 with its cube).
const STRENGTH_POWER: f64 = 3.0;

/// Maps image edges onto the world's horizontal plane.
pub(crate) struct EdgeVoter<'a> {
    /// The frame's colour at the depth's resolution.
    image: &'a RgbImage,
    /// The camera at that resolution.
    camera: &'a CameraModel,
    /// Camera centre and rotation, hoisted out of the per-pixel work.
    centre: Point3<f64>,
    rotation: nalgebra::Matrix3<f64>,
}

impl<'a> EdgeVoter<'a> {
    /// None where the image's size differs from the camera's.
    pub fn new(image: &'a RgbImage, camera: &'a CameraModel) -> Option<Self> {
        (image.width() == camera.width && image.height() == camera.height).then(|| Self {
            image,
            camera,
            centre: camera.centre(),
            rotation: camera.camera_to_world.rotation_matrix(),
        })
    }

    /// Adds pixel (u, v)'s edge to `votes`; `z` is a world height near the
    /// pixel's (the direction barely depends on it).
    pub fn vote(&self, u: u32, v: u32, z: f64, votes: &mut FaceVotes) {
        let Some((tangent, strength)) = edge_at(self.image, u, v) else {
            return;
        };
        let (u, v) = (u as f64, v as f64);
        let (Some(a), Some(b)) = (
            self.on_plane(u - 0.5 * tangent[0], v - 0.5 * tangent[1], z),
            self.on_plane(u + 0.5 * tangent[0], v + 0.5 * tangent[1], z),
        ) else {
            return;
        };
        let d = b - a;
        if d.x == 0.0 && d.y == 0.0 {
            return;
        }
        let phi = 4.0 * d.y.atan2(d.x);
        let strength = strength.powf(STRENGTH_POWER);
        votes.sum[0] += strength * phi.cos();
        votes.sum[1] += strength * phi.sin();
        votes.weight += strength;
    }

    /// Where the ray through pixel (u, v) meets the plane at height `z`.
    fn on_plane(&self, u: f64, v: f64, z: f64) -> Option<Point3<f64>> {
        let d: Vector3<f64> = self.rotation * self.camera.intrinsics().ray_direction(u, v);
        if d.z.abs() < 1e-9 {
            return None;
        }
        let t = (z - self.centre.z) / d.z;
        (t > 0.0).then(|| self.centre + t * d)
    }
}

/// The edge at pixel (u, v): its unit tangent in the image and its strength
/// (the structure tensor's anisotropy over the three channels' Sobel
/// gradients, in 8-bit units). None on the border and on flat colour.
fn edge_at(img: &RgbImage, u: u32, v: u32) -> Option<([f64; 2], f64)> {
    let (w, h) = img.dimensions();
    if u == 0 || v == 0 || u + 1 >= w || v + 1 >= h {
        return None;
    }
    let px = |du: i32, dv: i32, c: usize| -> f64 {
        img.get_pixel((u as i32 + du) as u32, (v as i32 + dv) as u32)[c] as f64
    };
    let (mut jxx, mut jxy, mut jyy) = (0.0, 0.0, 0.0);
    for c in 0..3 {
        let gx = (px(1, -1, c) + 2.0 * px(1, 0, c) + px(1, 1, c))
            - (px(-1, -1, c) + 2.0 * px(-1, 0, c) + px(-1, 1, c));
        let gy = (px(-1, 1, c) + 2.0 * px(0, 1, c) + px(1, 1, c))
            - (px(-1, -1, c) + 2.0 * px(0, -1, c) + px(1, -1, c));
        jxx += gx * gx;
        jxy += gx * gy;
        jyy += gy * gy;
    }
    let anisotropy = ((jxx - jyy).powi(2) + 4.0 * jxy * jxy).sqrt();
    if anisotropy <= 0.0 {
        return None;
    }
    // The dominant gradient's angle; the edge runs across it.
    let g = 0.5 * (2.0 * jxy).atan2(jxx - jyy);
    Some(([-g.sin(), g.cos()], anisotropy.sqrt() / 8.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::RigidTransform;
    use nalgebra::Matrix3;

    /// A camera 10 m above the floor looking straight down.
    fn camera(w: u32, h: u32) -> CameraModel {
        let flip = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        CameraModel {
            width: w,
            height: h,
            fx: 200.0,
            fy: 200.0,
            cx: w as f64 / 2.0,
            cy: h as f64 / 2.0,
            camera_to_world: RigidTransform::from_parts(&flip, &Vector3::new(0.0, 0.0, 10.0)),
        }
    }

    /// A bright square turned by `deg` on a dark ground, and the votes of
    /// every pixel within it.
    fn square_votes(deg: f64) -> FaceVotes {
        let (w, h) = (120, 120);
        let a = deg.to_radians();
        let img = RgbImage::from_fn(w, h, |u, v| {
            let (x, y) = (u as f64 - 60.0, v as f64 - 60.0);
            let (s, t) = (x * a.cos() + y * a.sin(), -x * a.sin() + y * a.cos());
            if s.abs() < 25.0 && t.abs() < 25.0 {
                image::Rgb([200, 180, 150])
            } else {
                image::Rgb([40, 40, 40])
            }
        });
        let cam = camera(w, h);
        let voter = EdgeVoter::new(&img, &cam).unwrap();
        let mut votes = FaceVotes::default();
        for v in 20..100 {
            for u in 20..100 {
                voter.vote(u, v, 0.5, &mut votes);
            }
        }
        votes
    }

    #[test]
    fn a_turned_squares_edges_give_its_faces_direction() {
        for deg in [0.0, 17.0, 33.0, 61.0] {
            let dir = square_votes(deg).direction(0.5).unwrap().to_degrees();
            // Image v runs down, world y up: the world's angle is the image's
            // negated, modulo 90°.
            let want = (-deg).rem_euclid(90.0);
            let diff = (dir - want).rem_euclid(90.0);
            assert!(diff.min(90.0 - diff) < 2.0, "{deg}: {dir} vs {want}");
        }
    }

    #[test]
    fn flat_colour_casts_no_vote_and_disagreeing_votes_give_no_direction() {
        let img = RgbImage::from_pixel(40, 40, image::Rgb([90, 90, 90]));
        let cam = camera(40, 40);
        let voter = EdgeVoter::new(&img, &cam).unwrap();
        let mut votes = FaceVotes::default();
        voter.vote(20, 20, 0.0, &mut votes);
        assert_eq!(votes.direction(0.0), None);
        // Two edges 45° apart cancel modulo 90°.
        let mut mixed = FaceVotes::default();
        for phi in [0.0f64, std::f64::consts::FRAC_PI_4] {
            mixed.sum[0] += (4.0 * phi).cos();
            mixed.sum[1] += (4.0 * phi).sin();
            mixed.weight += 1.0;
        }
        assert_eq!(mixed.direction(0.1), None);
        // An image of another size than the camera's is not used.
        assert!(EdgeVoter::new(&img, &camera(80, 40)).is_none());
    }
}

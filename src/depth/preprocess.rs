//! Frames to model tensors and model output back to metric depth.
//!
//! The convention is fixed (the Python training code does the same):
//! - the frame is resampled to the model resolution when it differs (8-bit RGB,
//!   `image`'s triangle filter: bilinear, widened to average when shrinking, like
//!   PIL's `BILINEAR`), and the intrinsics follow with [`Intrinsics::rescaled`];
//! - `rgb[n, c, y, x]` = channel c of pixel (x, y) / 255, channels in RGB order;
//! - `plane_prior[n, 0, v, u]` = −1 / min(dz, −0.25), where dz is the world-z
//!   component of the ray d_c = ((u − cx)/fx, (v − cy)/fy, 1) rotated by
//!   camera_to_world: dz = R₂₀ d_c.x + R₂₁ d_c.y + R₂₂. That is the depth Z/h at
//!   which the ray meets a horizontal plane h below the camera; the clamp keeps rays
//!   near or above the horizon finite. Computed in f64, stored as f32;
//! - the output `depth_norm` times h = camera z − plane z is metric Z, resampled
//!   bilinearly back to the frame's resolution.

use image::RgbImage;
use ndarray::{Array4, ArrayView4};

use super::prior::StructurePrior;
use super::{DepthError, DepthMap};
use crate::camera::{CameraModel, Intrinsics, RigidTransform};

/// The prior's clamp on the ray's world-z component: rays flatter than this (about
/// 14° below the horizon for a unit-z ray) are treated as meeting the plane at Z = 4h.
pub const PRIOR_DZ_MAX: f64 = -0.25;
/// The largest prior value, −1 / PRIOR_DZ_MAX: rays near the horizon see nothing closer.
pub const PRIOR_MAX: f64 = 4.0;

/// Tolerance on `camera_to_world` being a rotation: JSON written with a few decimals
/// is fine, a scaled or sheared matrix is not.
const ROTATION_TOLERANCE: f64 = 1e-2;

/// One frame to predict depth for.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    /// The 8-bit RGB image at its own resolution.
    pub rgb: &'a RgbImage,
    /// Intrinsics at the RGB's resolution.
    pub intrinsics: Intrinsics,
    /// Camera pose in the world: its rotation shapes the plane prior, its height sets the scale.
    pub camera_to_world: RigidTransform,
    /// World z of the reference plane (hold floor / tank top, or bench table top).
    pub plane_z: f64,
    /// Where the model's prior comes from.
    pub prior: PriorInput<'a>,
}

/// The model's prior for one frame.
#[derive(Debug, Clone, Copy)]
pub enum PriorInput<'a> {
    /// The reference plane alone (no workspace, or a model without a structure prior).
    Plane,
    /// The empty hold, traced while preprocessing.
    Structure(&'a StructurePrior),
    /// The empty hold, already traced at the model's resolution (row-major), e.g. by a
    /// [`super::PriorCache`].
    Traced(&'a [f32]),
}

impl<'a> Frame<'a> {
    /// A frame from a calibrated camera; the camera's size must be the image's.
    pub fn new(rgb: &'a RgbImage, camera: &CameraModel, plane_z: f64) -> Result<Self, DepthError> {
        if (camera.width, camera.height) != rgb.dimensions() {
            return Err(DepthError::InvalidFrame {
                index: 0,
                reason: format!(
                    "camera is calibrated for {}x{} but the RGB is {}x{}",
                    camera.width,
                    camera.height,
                    rgb.width(),
                    rgb.height()
                ),
            });
        }
        Ok(Self {
            rgb,
            intrinsics: camera.intrinsics(),
            camera_to_world: camera.camera_to_world,
            plane_z,
            prior: PriorInput::Plane,
        })
    }

    /// The same frame with the structure prior of a known hold; its tank top becomes
    /// the reference plane.
    pub fn with_structure(mut self, structure: &'a StructurePrior) -> Self {
        self.plane_z = structure.floor_z();
        self.prior = PriorInput::Structure(structure);
        self
    }

    /// The same frame with a structure prior traced beforehand at the model's
    /// resolution for a hold whose tank top is at `floor_z`.
    pub fn with_traced_prior(mut self, floor_z: f64, traced: &'a [f32]) -> Self {
        self.plane_z = floor_z;
        self.prior = PriorInput::Traced(traced);
        self
    }

    /// The camera's height above the reference plane, h > 0.
    pub fn height_above_plane(&self, index: usize) -> Result<f64, DepthError> {
        let camera_z = self.camera_to_world.translation[2];
        let h = camera_z - self.plane_z;
        if !h.is_finite() {
            return Err(DepthError::InvalidFrame {
                index,
                reason: format!(
                    "camera z {camera_z} or plane z {} is not finite",
                    self.plane_z
                ),
            });
        }
        if h <= 0.0 {
            return Err(DepthError::CameraBelowPlane {
                index,
                h,
                camera_z,
                plane_z: self.plane_z,
            });
        }
        Ok(h)
    }

    fn validate(&self, index: usize) -> Result<f64, DepthError> {
        let invalid = |reason: String| DepthError::InvalidFrame { index, reason };
        let (w, h) = self.rgb.dimensions();
        if w == 0 || h == 0 {
            return Err(invalid(format!("RGB is {w}x{h}")));
        }
        let k = &self.intrinsics;
        if !(k.fx.is_finite() && k.fy.is_finite() && k.fx > 0.0 && k.fy > 0.0) {
            return Err(invalid(format!(
                "fx {} and fy {} must be positive",
                k.fx, k.fy
            )));
        }
        if !(k.cx.is_finite() && k.cy.is_finite()) {
            return Err(invalid(format!("cx {} or cy {} is not finite", k.cx, k.cy)));
        }
        let t = &self.camera_to_world;
        if t.rotation
            .iter()
            .flatten()
            .chain(&t.translation)
            .any(|x| !x.is_finite())
        {
            return Err(invalid("camera_to_world has a non-finite entry".into()));
        }
        let err = t.orthonormality_error();
        if err > ROTATION_TOLERANCE {
            return Err(invalid(format!(
                "camera_to_world rotation is not a rotation (R^T R or det R off by {err:.3})"
            )));
        }
        self.height_above_plane(index)
    }
}

/// What postprocessing needs to know about each frame of a batch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameMeta {
    /// The frame's own width, which the depth map is resampled back to.
    pub width: u32,
    /// The frame's own height.
    pub height: u32,
    /// Camera height above the reference plane: metric Z = depth_norm · h.
    pub h: f64,
}

/// A preprocessed batch, laid out as the model takes it.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelInput {
    /// `rgb`: `[N,3,H,W]`, u8/255 in RGB order; standard layout so ort can borrow it.
    pub rgb: Array4<f32>,
    /// `plane_prior`: `[N,1,H,W]`.
    pub plane_prior: Array4<f32>,
    /// Per frame, in batch order.
    pub frames: Vec<FrameMeta>,
}

impl ModelInput {
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// True for a batch without frames (preprocess never returns one).
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Model resolution (width, height).
    pub fn size(&self) -> (u32, u32) {
        let d = self.rgb.dim();
        (d.3 as u32, d.2 as u32)
    }
}

/// Builds the model's inputs for `frames` at `input_size` (width, height).
pub fn preprocess(frames: &[Frame<'_>], input_size: (u32, u32)) -> Result<ModelInput, DepthError> {
    if frames.is_empty() {
        return Err(DepthError::EmptyBatch);
    }
    let (mw, mh) = input_size;
    let plane = (mw as usize) * (mh as usize);
    let mut rgb = Array4::<f32>::zeros((frames.len(), 3, mh as usize, mw as usize));
    let mut prior = Array4::<f32>::zeros((frames.len(), 1, mh as usize, mw as usize));
    let mut metas = Vec::with_capacity(frames.len());
    {
        // Freshly allocated arrays are in standard (C) layout, so these never fail.
        let rgb_data = rgb.as_slice_mut().expect("standard layout");
        let prior_data = prior.as_slice_mut().expect("standard layout");
        for (n, frame) in frames.iter().enumerate() {
            let h = frame.validate(n)?;
            let own = frame.rgb.dimensions();
            let planes = &mut rgb_data[n * 3 * plane..(n + 1) * 3 * plane];
            if own == input_size {
                fill_rgb_nchw(frame.rgb, planes);
            } else {
                // Straight into the tensor: no resized 8-bit image in between.
                resample_rgb_nchw(frame.rgb, input_size, planes);
            }
            let k = frame.intrinsics.rescaled(own, input_size);
            let out = &mut prior_data[n * plane..(n + 1) * plane];
            match frame.prior {
                PriorInput::Structure(structure) => {
                    structure.fill(&k, &frame.camera_to_world, input_size, out)
                }
                PriorInput::Traced(traced) if traced.len() == out.len() => {
                    out.copy_from_slice(traced)
                }
                PriorInput::Traced(traced) => {
                    return Err(DepthError::InvalidFrame {
                        index: n,
                        reason: format!(
                            "traced prior has {} values, the model takes {mw}x{mh}",
                            traced.len()
                        ),
                    })
                }
                PriorInput::Plane => fill_plane_prior(&k, &frame.camera_to_world, input_size, out),
            }
            metas.push(FrameMeta {
                width: own.0,
                height: own.1,
                h,
            });
        }
    }
    Ok(ModelInput {
        rgb,
        plane_prior: prior,
        frames: metas,
    })
}

/// Writes one image as planar CHW floats into `out` (3·W·H values).
fn fill_rgb_nchw(img: &RgbImage, out: &mut [f32]) {
    let plane = (img.width() * img.height()) as usize;
    let (r, rest) = out.split_at_mut(plane);
    let (g, b) = rest.split_at_mut(plane);
    for (i, px) in img.as_raw().chunks_exact(3).enumerate() {
        r[i] = f32::from(px[0]) / 255.0;
        g[i] = f32::from(px[1]) / 255.0;
        b[i] = f32::from(px[2]) / 255.0;
    }
}

/// The taps of one resampling axis, padded to the same count for every output sample
/// so the inner loops have a fixed length.
struct Taps {
    /// Taps per output sample.
    n: usize,
    /// First source index of each output sample.
    starts: Vec<usize>,
    /// `n` weights per output sample, zero where padded.
    weights: Vec<f32>,
}

/// The taps of `image`'s triangle filter (`imageops::resize` with `FilterType::Triangle`,
/// the convention above) from `src_len` samples to `dst_len`: output centre at
/// (i + ½)·ratio, support widened by the ratio when shrinking, weights normalised, and
/// scaled by `gain`.
fn triangle_taps(src_len: u32, dst_len: u32, gain: f32) -> Taps {
    let ratio = src_len as f32 / dst_len as f32;
    let sratio = ratio.max(1.0);
    let support = sratio;
    let spans: Vec<(usize, Vec<f32>)> = (0..dst_len)
        .map(|i| {
            let centre = (i as f32 + 0.5) * ratio;
            let left = ((centre - support).floor() as i64).clamp(0, i64::from(src_len) - 1);
            let right = ((centre + support).ceil() as i64).clamp(left + 1, i64::from(src_len));
            let mut weights: Vec<f32> = (left..right)
                .map(|x| (1.0 - ((x as f32 - (centre - 0.5)) / sratio).abs()).max(0.0))
                .collect();
            let sum: f32 = weights.iter().sum();
            weights.iter_mut().for_each(|w| *w *= gain / sum);
            (left as usize, weights)
        })
        .collect();
    let n = spans.iter().map(|(_, w)| w.len()).max().unwrap_or(1);
    let mut taps = Taps {
        n,
        starts: Vec::with_capacity(spans.len()),
        weights: Vec::with_capacity(spans.len() * n),
    };
    for (left, w) in spans {
        // Pad at the end, or, where that would run past the source, at the front.
        let start = left.min(src_len as usize - n.min(src_len as usize));
        let lead = left - start;
        taps.starts.push(start);
        taps.weights.extend((0..lead).map(|_| 0.0));
        taps.weights.extend_from_slice(&w);
        taps.weights.extend((lead + w.len()..n).map(|_| 0.0));
    }
    taps
}

/// Resamples `img` to `size` with the triangle filter and writes planar CHW floats
/// (value / 255) into `out`, in one pass and without an intermediate image: per
/// output row, a vertical pass over whole source rows (contiguous, vectorised) into
/// one f32 row, then the horizontal taps from that row into the three planes.
/// Equals `imageops::resize` + [`fill_rgb_nchw`] up to that function's rounding to
/// 8 bits (≤ ½ / 255).
fn resample_rgb_nchw(img: &RgbImage, size: (u32, u32), out: &mut [f32]) {
    let (sw, sh) = img.dimensions();
    let rows = triangle_taps(sh, size.1, 1.0 / 255.0);
    let cols = triangle_taps(sw, size.0, 1.0);
    // The common tap counts get fixed-length loops (2:1 shrinking has 4 taps).
    match (rows.n, cols.n) {
        (4, 4) => resample::<4, 4>(img, &rows, &cols, size, out),
        (2, 2) => resample::<2, 2>(img, &rows, &cols, size, out),
        (3, 3) => resample::<3, 3>(img, &rows, &cols, size, out),
        (5, 5) => resample::<5, 5>(img, &rows, &cols, size, out),
        (6, 6) => resample::<6, 6>(img, &rows, &cols, size, out),
        _ => resample::<0, 0>(img, &rows, &cols, size, out),
    }
}

/// [`resample_rgb_nchw`] with `R` row and `C` column taps known at compile time
/// (0: use the run-time counts).
fn resample<const R: usize, const C: usize>(
    img: &RgbImage,
    rows: &Taps,
    cols: &Taps,
    size: (u32, u32),
    out: &mut [f32],
) {
    let nr = if R == 0 { rows.n } else { R };
    let nc = if C == 0 { cols.n } else { C };
    let (dw, dh) = (size.0 as usize, size.1 as usize);
    let plane = dw * dh;
    let src = img.as_raw();
    let stride = img.width() as usize * 3;
    let mut row = vec![0f32; stride];
    let (r_plane, rest) = out.split_at_mut(plane);
    let (g_plane, b_plane) = rest.split_at_mut(plane);
    for y in 0..dh {
        let first = rows.starts[y];
        let weights = &rows.weights[y * nr..(y + 1) * nr];
        let lines = &src[first * stride..(first + nr) * stride];
        for (j, acc) in row.iter_mut().enumerate() {
            let mut sum = 0.0;
            for (k, &w) in weights.iter().enumerate() {
                sum += w * f32::from(lines[k * stride + j]);
            }
            *acc = sum;
        }
        let base = y * dw;
        for x in 0..dw {
            let first = cols.starts[x] * 3;
            let weights = &cols.weights[x * nc..(x + 1) * nc];
            let px = &row[first..first + nc * 3];
            let (mut r, mut g, mut b) = (0f32, 0f32, 0f32);
            for (k, &w) in weights.iter().enumerate() {
                r += w * px[3 * k];
                g += w * px[3 * k + 1];
                b += w * px[3 * k + 2];
            }
            r_plane[base + x] = r;
            g_plane[base + x] = g;
            b_plane[base + x] = b;
        }
    }
}

/// The plane prior for one frame at model resolution, row-major into `out`.
pub fn fill_plane_prior(
    k: &Intrinsics,
    camera_to_world: &RigidTransform,
    size: (u32, u32),
    out: &mut [f32],
) {
    let r2 = camera_to_world.rotation[2];
    // Row by row: no index division per pixel, and the inner loop vectorises.
    for (v, row) in out.chunks_exact_mut(size.0 as usize).enumerate() {
        for (u, value) in row.iter_mut().enumerate() {
            *value = plane_prior_at(k, r2, u as f64, v as f64) as f32;
        }
    }
}

/// −1 / min(dz, −0.25) for pixel (u, v); `r2` is the third row of camera_to_world's R.
pub fn plane_prior_at(k: &Intrinsics, r2: [f64; 3], u: f64, v: f64) -> f64 {
    -1.0 / ray_dz(k, r2, u, v).min(PRIOR_DZ_MAX)
}

/// World z of the ray through pixel (u, v) per metre of depth Z: a plane
/// `h` below the camera is met at Z = h / −dz.
pub fn ray_dz(k: &Intrinsics, r2: [f64; 3], u: f64, v: f64) -> f64 {
    let dx = (u - k.cx) / k.fx;
    let dy = (v - k.cy) / k.fy;
    r2[0] * dx + r2[1] * dy + r2[2]
}

/// Metric depth maps at each frame's own resolution from the model's `depth_norm`.
pub fn postprocess(
    batch: &ModelInput,
    depth_norm: ArrayView4<'_, f32>,
) -> Result<Vec<DepthMap>, DepthError> {
    let (mw, mh) = batch.size();
    let expected = [batch.len(), 1, mh as usize, mw as usize];
    if depth_norm.shape() != expected {
        return Err(DepthError::OutputShape {
            got: depth_norm.shape().to_vec(),
            expected: expected.to_vec(),
        });
    }
    batch
        .frames
        .iter()
        .enumerate()
        .map(|(n, meta)| {
            let norm = depth_norm.index_axis(ndarray::Axis(0), n);
            let metric: Vec<f32> = norm
                .iter()
                .map(|&d| {
                    let z = (f64::from(d) * meta.h) as f32;
                    if z.is_finite() && z > 0.0 {
                        z
                    } else {
                        0.0
                    }
                })
                .collect();
            let data = if (meta.width, meta.height) == (mw, mh) {
                metric
            } else {
                resize_depth(&metric, (mw, mh), (meta.width, meta.height))
            };
            Ok(DepthMap {
                width: meta.width,
                height: meta.height,
                data,
            })
        })
        .collect()
}

/// Bilinear resampling of a depth map with pixel centres mapped as u' = (u + 0.5)·s − 0.5
/// (the convention of [`Intrinsics::rescaled`]) and edges clamped. A pixel is invalid
/// (0.0) when any source sample it draws weight from is invalid, so holes never blend
/// into made-up depths.
pub fn resize_depth(src: &[f32], from: (u32, u32), to: (u32, u32)) -> Vec<f32> {
    let (sw, sh) = (from.0 as usize, from.1 as usize);
    let (dw, dh) = (to.0 as usize, to.1 as usize);
    let taps = |d: usize, s_len: usize, d_len: usize| -> (usize, usize, f32) {
        let x =
            ((d as f64 + 0.5) * s_len as f64 / d_len as f64 - 0.5).clamp(0.0, (s_len - 1) as f64);
        let x0 = x.floor() as usize;
        let x1 = (x0 + 1).min(s_len - 1);
        (x0, x1, (x - x0 as f64) as f32)
    };
    let cols: Vec<_> = (0..dw).map(|u| taps(u, sw, dw)).collect();
    let mut out = Vec::with_capacity(dw * dh);
    for v in 0..dh {
        let (y0, y1, fy) = taps(v, sh, dh);
        for &(x0, x1, fx) in &cols {
            let samples = [
                (src[y0 * sw + x0], (1.0 - fx) * (1.0 - fy)),
                (src[y0 * sw + x1], fx * (1.0 - fy)),
                (src[y1 * sw + x0], (1.0 - fx) * fy),
                (src[y1 * sw + x1], fx * fy),
            ];
            let invalid = samples
                .iter()
                .any(|&(d, w)| w > 0.0 && !(d.is_finite() && d > 0.0));
            out.push(if invalid {
                0.0
            } else {
                samples.iter().map(|&(d, w)| d * w).sum()
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Rgb;

    fn camera(width: u32, height: u32) -> CameraModel {
        CameraModel {
            width,
            height,
            fx: 260.0,
            fy: 250.0,
            cx: 159.5,
            cy: 119.5,
            camera_to_world: RigidTransform {
                rotation: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
                translation: [0.0, 0.0, 18.0],
            },
        }
    }

    /// A camera pitched by `angle` about its x axis away from straight down.
    fn tilted(angle: f64) -> RigidTransform {
        let (s, c) = angle.sin_cos();
        // Straight down (diag(1, -1, -1)) then a rotation about the camera's x axis.
        let down = nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        let rx = nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c);
        RigidTransform::from_parts(&(down * rx), &nalgebra::Vector3::new(0.0, 0.0, 10.0))
    }

    #[test]
    fn fused_resample_matches_image_resize_then_normalise() {
        // Shrinking by 2 (the 640x480 case), by a non-integer ratio, by 4 and 2.25,
        // and enlarging: within image's own rounding of its 8-bit output.
        for (from, to) in [
            ((640, 480), (320, 240)),
            ((500, 375), (320, 240)),
            ((1280, 960), (320, 240)),
            ((720, 540), (320, 240)),
            ((200, 150), (320, 240)),
            ((7, 3), (4, 5)),
        ] {
            let img = RgbImage::from_fn(from.0, from.1, |x, y| {
                Rgb([
                    (x * 37 + y * 11) as u8,
                    (x ^ y) as u8,
                    ((x * y) % 251) as u8,
                ])
            });
            let plane = (to.0 * to.1) as usize;
            let mut fused = vec![0f32; 3 * plane];
            resample_rgb_nchw(&img, to, &mut fused);
            let reference =
                image::imageops::resize(&img, to.0, to.1, image::imageops::FilterType::Triangle);
            let mut expected = vec![0f32; 3 * plane];
            fill_rgb_nchw(&reference, &mut expected);
            let worst = fused
                .iter()
                .zip(&expected)
                .map(|(a, b)| (a - b).abs())
                .fold(0f32, f32::max);
            assert!(
                worst <= 0.51 / 255.0,
                "{from:?} -> {to:?}: max diff {worst}"
            );
        }
    }

    #[test]
    fn prior_is_one_straight_down_at_the_principal_point() {
        let cam = camera(320, 240);
        let r2 = cam.camera_to_world.rotation[2];
        let k = cam.intrinsics();
        assert!((plane_prior_at(&k, r2, 159.5, 119.5) - 1.0).abs() < 1e-15);
        // Off-centre the ray is still z = 1 in the camera, and dz = −1 for a downward camera.
        assert!((plane_prior_at(&k, r2, 0.0, 0.0) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn prior_matches_the_plane_intersection_for_a_tilted_camera() {
        let t = tilted(0.3);
        let k = camera(320, 240).intrinsics();
        let cam = CameraModel {
            camera_to_world: t,
            ..camera(320, 240)
        };
        let h = t.translation[2];
        for &(u, v) in &[(10.0, 5.0), (159.5, 119.5), (300.0, 230.0)] {
            let prior = plane_prior_at(&k, t.rotation[2], u, v);
            // The world point at depth Z = prior·h must lie on the plane z = 0.
            let p = cam.pixel_to_world(u, v, prior * h);
            assert!(p.z.abs() < 1e-9, "({u}, {v}) -> {p:?}");
        }
    }

    #[test]
    fn prior_clamps_near_the_horizon() {
        // Camera looking horizontally (optical axis along world +x, image down = world −z): dz = −d_c.y.
        let rotation = [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]];
        let k = camera(320, 240).intrinsics();
        // Top row looks above the horizon: dz > 0, prior = 4.
        assert_eq!(plane_prior_at(&k, rotation[2], 100.0, 0.0), 4.0);
        // Bottom row: dy = 119.5/250, dz = −dy, prior = 250/119.5.
        let p = plane_prior_at(&k, rotation[2], 100.0, 239.0);
        assert!((p - 250.0 / 119.5).abs() < 1e-12);
    }

    #[test]
    fn nchw_layout_and_prior_plane() {
        let mut img = RgbImage::new(4, 3);
        for (x, y, px) in img.enumerate_pixels_mut() {
            *px = Rgb([(10 * x + y) as u8, 100 + x as u8, 200 + y as u8]);
        }
        let mut cam = camera(4, 3);
        cam.fx = 2.0;
        cam.fy = 2.0;
        cam.cx = 1.5;
        cam.cy = 1.0;
        cam.camera_to_world = tilted(0.2);
        let frame = Frame::new(&img, &cam, 1.0).unwrap();
        let batch = preprocess(&[frame, frame], (4, 3)).unwrap();
        assert_eq!(batch.rgb.shape(), &[2, 3, 3, 4]);
        assert_eq!(batch.plane_prior.shape(), &[2, 1, 3, 4]);
        for n in 0..2 {
            for y in 0..3 {
                for x in 0..4 {
                    let px = img.get_pixel(x as u32, y as u32);
                    for c in 0..3 {
                        assert_eq!(batch.rgb[[n, c, y, x]], f32::from(px[c]) / 255.0);
                    }
                    let expect = plane_prior_at(
                        &cam.intrinsics(),
                        cam.camera_to_world.rotation[2],
                        x as f64,
                        y as f64,
                    );
                    assert_eq!(batch.plane_prior[[n, 0, y, x]], expect as f32);
                }
            }
        }
        assert_eq!(
            batch.frames[0],
            FrameMeta {
                width: 4,
                height: 3,
                h: 9.0
            }
        );
    }

    #[test]
    fn resized_frames_use_rescaled_intrinsics() {
        let img = RgbImage::from_pixel(640, 480, Rgb([255, 0, 51]));
        let mut cam = camera(640, 480);
        cam.fx = 520.0;
        cam.fy = 500.0;
        cam.cx = 319.5;
        cam.cy = 239.5;
        cam.camera_to_world = tilted(0.4);
        let batch = preprocess(&[Frame::new(&img, &cam, 0.0).unwrap()], (320, 240)).unwrap();
        let k = cam.intrinsics().rescaled((640, 480), (320, 240));
        assert_eq!((k.fx, k.fy, k.cx, k.cy), (260.0, 250.0, 159.5, 119.5));
        for &(u, v) in &[(0usize, 0usize), (100, 50), (319, 239)] {
            let expect =
                plane_prior_at(&k, cam.camera_to_world.rotation[2], u as f64, v as f64) as f32;
            assert_eq!(batch.plane_prior[[0, 0, v, u]], expect);
            // The model-resolution pixel sees the same ray as the full-resolution block it covers.
            let full = plane_prior_at(
                &cam.intrinsics(),
                cam.camera_to_world.rotation[2],
                2.0 * u as f64 + 0.5,
                2.0 * v as f64 + 0.5,
            );
            assert!((f64::from(expect) - full).abs() < 1e-6);
        }
        // A uniform image stays uniform through the resize.
        for (c, value) in [(0, 1.0), (1, 0.0), (2, 0.2)] {
            assert!((batch.rgb[[0, c, 7, 9]] - value).abs() < 1e-6);
        }
        assert_eq!(batch.frames[0].width, 640);
    }

    #[test]
    fn bad_frames_are_errors_not_panics() {
        let img = RgbImage::new(320, 240);
        let cam = camera(320, 240);
        assert!(matches!(
            preprocess(&[], (320, 240)),
            Err(DepthError::EmptyBatch)
        ));
        let frame = Frame::new(&img, &cam, 18.0).unwrap();
        assert!(matches!(
            preprocess(&[frame], (320, 240)),
            Err(DepthError::CameraBelowPlane { .. })
        ));
        assert!(Frame::new(&img, &camera(640, 480), 0.0).is_err());
        let mut bad = Frame::new(&img, &cam, 0.0).unwrap();
        bad.intrinsics.fx = 0.0;
        assert!(preprocess(&[bad], (320, 240)).is_err());
        let mut bad = Frame::new(&img, &cam, 0.0).unwrap();
        bad.camera_to_world.rotation[0][0] = 2.0;
        assert!(preprocess(&[bad], (320, 240)).is_err());
        let mut bad = Frame::new(&img, &cam, 0.0).unwrap();
        bad.plane_z = f64::NAN;
        assert!(preprocess(&[bad], (320, 240)).is_err());
    }

    #[test]
    fn postprocess_scales_and_resamples() {
        let img = RgbImage::new(8, 6);
        let mut cam = camera(8, 6);
        cam.cx = 3.5;
        cam.cy = 2.5;
        let batch = preprocess(&[Frame::new(&img, &cam, 2.0).unwrap()], (4, 3)).unwrap();
        // depth_norm = 0.5 everywhere except one invalid pixel.
        let mut norm = Array4::<f32>::from_elem((1, 1, 3, 4), 0.5);
        norm[[0, 0, 0, 0]] = f32::NAN;
        let maps = postprocess(&batch, norm.view()).unwrap();
        assert_eq!((maps[0].width, maps[0].height), (8, 6));
        assert_eq!(maps[0].get(7, 5), Some(8.0)); // 0.5 · (18 − 2)
        assert_eq!(maps[0].get(0, 0), None);
        assert_eq!(maps[0].get(4, 3), Some(8.0));
        let wrong = Array4::<f32>::zeros((2, 1, 3, 4));
        assert!(matches!(
            postprocess(&batch, wrong.view()),
            Err(DepthError::OutputShape { .. })
        ));
    }

    #[test]
    fn resize_depth_is_bilinear_with_half_pixel_centres() {
        // Upsampling 2x1 -> 4x1: centres at source x = -0.25, 0.25, 0.75, 1.25.
        let out = resize_depth(&[1.0, 3.0], (2, 1), (4, 1));
        assert_eq!(out, vec![1.0, 1.5, 2.5, 3.0]);
        // Identity size is exact.
        let src = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(resize_depth(&src, (2, 2), (2, 2)), src.to_vec());
    }
}

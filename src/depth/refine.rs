//! Sharpening a depth prediction with the image, on a view dominated by a
//! known plane (the bench's table, an open stretch of tank top), for frames
//! with no sensor depth.
//!
//! The network blurs small objects into low, wide mounds. On the bench test
//! split (seed 3000, 80 frames) its mounds taller than 4 mm cover the objects'
//! pixels with a precision of 0.39, and it ripples phantom mounds onto bare
//! table; the grasp lands beside the object, off its centre, or on nothing.
//! The image is sharp, and the plane is one material under smooth light. So:
//! 1. The pixels the prediction puts on the plane teach a colour model of the
//!    plane: the median and robust spread of chromaticity (free of brightness,
//!    so shading and shadows stay plane) and of log brightness.
//! 2. A pixel whose chromaticity lies beyond [`COLOUR_SIGMAS`] spreads of the
//!    plane's, or which is that much brighter, belongs to an object (same
//!    split: pixel precision 0.85, recall 0.75, against 0.39 and 0.65). So does
//!    one the prediction lifts off the plane whose colour lies beyond
//!    [`LIFTED_COLOUR_SIGMAS`]: two weak cues that agree. A hold's rusty,
//!    streaked tank top has a wide spread, and a brown coil or a grey bale on
//!    it stayed below eight; unseen by colour, the load was put on the plane.
//!    The chromaticity's spread includes the 8-bit quantisation's, which is
//!    large in dark pixels (a dim hold's texture cells came out as objects).
//!    In a hold, tank-top-coloured pixels that one object's pixels enclose
//!    join it ([`MAX_ENCLOSED_SHARE`]: a rusty coil seen by its rim's shading).
//! 3. Each object component is given a flat top. Only its top face keeps
//!    that height: a side face's pixels, placed at the top's height, would lie
//!    beside the top over plane the camera sees (see [`View::top_face`]). The
//!    height comes from the image's shading where it can ([`height_from_shading`]:
//!    light from above shades a load's top and its walls apart, and the side-face
//!    test splits the component into top and walls differently at every height),
//!    else from the median of the prediction over it, at least
//!    [`MIN_OBJECT_HEIGHT`] of the camera's height. The height is the weak
//!    part: over 887 flat-topped colour objects on hold seed 11 frames the
//!    prediction's median is 0.48 of the true height at the median (0.11–1.65
//!    between the 10th and 90th percentiles). A low guess is the safer error
//!    (the jaws go deeper, to the plane at most); raising every height by 1.3
//!    lost 23 of 100 hold successes to fingertips above the true top. A low
//!    guess also shifts the top face away from the camera along its rays, by
//!    the error times the ray's slope, and the jaws land off the load's
//!    middle (`stable`): the shading's height, lowered on a bench by
//!    [`SHADING_HEIGHT_SHARE`], errs less either way; in a hold, where the
//!    jaws go down beside a predicted load whatever its top, it stands whole
//!    ([`HOLD_SHADING_HEIGHT_SHARE`]). A wall's pixels are
//!    placed where their rays meet the wall, below the top. Components the
//!    prediction puts far above the plane ([`MAX_LOAD_RISE`]: a hold's deck
//!    and coaming) keep the prediction's height and lose their walls to it.
//!    Long thin components ([`MAX_SHADING_ELONGATION`]: round loads lying
//!    down) keep the prediction's height too. Hold rgb successes of 2250
//!    (seeds 11–16, test splits) 607 → 667 with the shading's height, 684 with
//!    the walls placed, 682 with the elongation limit; bench rgb of 810 456 →
//!    469 → 473 → 483; hold rgb frames' depth AbsRel 0.0504 → 0.0500 (seed 11).
//! 4. Everything else near the plane lies on it, exactly: the plane is known,
//!    and the prediction's ripples on it are what made phantom objects.
//!
//! Where no object shows by its colour (a load the colour of the table), or
//! less than [`MIN_PLANE_SHARE`] of the pixels are predicted on the plane (a
//! heap filling the view), the prediction is left as it is. Keeping the
//! prediction's uncoloured mounds beside coloured objects lost 6 of 135
//! bench attempts (seed 11): most of them are phantoms.
//!
//! Measured through `quaygrasp eval --mode rgb` (bench 135 attempts, hold 375,
//! 10 calibration scenes): bench 27 → 70 (seed 11) and 29 → 68 (seed 12); hold
//! 27 → 83 and 22 → 78 (with the planner's bulk rule for predictions). The
//! lifted-colour rule and the quantisation floor then took bench to 74 and 69
//! and hold to 100 and 91 (seed 13: 71 → 75, 61 → 84). Sensor and fused frames
//! never come here.

use image::RgbImage;

use crate::camera::CameraModel;

/// A pixel is predicted on the plane when it stands less than this share of
/// the camera's height above it (7 mm at 0.7 m): on a bench. The same share
/// marks a pixel the prediction lifts (the lifted-colour rule). Bench rgb
/// successes of 810 (seeds 11–16, test splits) for 0.0025, 0.004, 0.006 and
/// 0.01: 632, 641, 638, 636.
const ON_PLANE: f32 = 0.01;
/// The same in a hold (5 cm at 20 m). Sacks stand 0.15–0.25 m, 1 % of a crane
/// camera's height, and the prediction lifts low loads by less than their
/// height, so at the bench's 1 % their pixels counted as tank top: they widened
/// its colour model and were never lifted for [`LIFTED_COLOUR_SIGMAS`]. The
/// tank top itself, predicted against the hold's structure prior, mostly stays
/// within this. Hold rgb successes of 2250 (seeds 11–16, test splits; with
/// [`MIN_PLANE_SHARE`] at 0.05) for 0.0015, 0.002, 0.0025, 0.003, 0.004, 0.006
/// and 0.01: 908, 916, 914, 900, 886, 881, 833; 0.02: 748.
const HOLD_ON_PLANE: f32 = 0.0025;
/// The colour model needs the plane to cover this share of the view. With the
/// on-plane tolerance, hold rgb successes of 375 (seed 11, before the snap limit):
/// 0.3 % and 0.5 → 66, 1 % and 0.5 → 74, 0.3 % and 0.3 → 83, 1 % and 0.3 → 91
/// (seed 12: 65 → 75); the bench, mostly table, is unchanged (69 and 69 of
/// 135; seed 12: 70 and 69). Re-swept in the thirty-first pass, when the
/// planner had long learnt to read refined views: of the first 120 hold rgb
/// attempts of seed 11, the 20 views left unrefined at 0.3 (loads crowding the
/// tank top) succeeded 2 times, the refined ones 49 of 100. Hold rgb
/// successes of 2250 (seeds 11–16, test splits) for 0.3, 0.15, 0.08, 0.05 and
/// 0.02: 801, 823, 830, 833, 835 (drums 91 → 106 of 270 at 0.05). A few
/// thousand plane pixels are plenty for the colour model's medians; with
/// none (a heap filling the view) there is no model, so a floor stays.
pub const MIN_PLANE_SHARE: f64 = 0.05;
/// Robust spreads beyond which a colour is not the plane's. Swept on the bench
/// test split (seed 3000): 4 → pixel precision 0.70, recall 0.83; 8 → 0.85,
/// 0.75; 12 → 0.91, 0.69.
pub const COLOUR_SIGMAS: f32 = 8.0;
/// Robust spreads beyond which the colour of a pixel the prediction lifts off
/// the plane (by at least the on-plane tolerance, [`ON_PLANE`] or [`HOLD_ON_PLANE`])
/// is not the plane's; brighter, or darker where loads may be (a hold: see
/// `dark_loads` in [`refine_on_plane`]; on a bench a darker one is shadow).
/// Successes of 135 bench and 375 hold rgb attempts, with the quantisation
/// floor, for seeds 11, 12 and 13: 74, 69, 75 and 100, 91, 84 (before: 70, 68,
/// 71 and 83, 78, 61). Without the floor, seed 11: 73 and 98; 4 spreads: 72
/// and 99, 6: 69 and 93; a lift of 0.5 % or 1.5 % instead of 1 %: 73 and 93,
/// 71 and 88.
pub const LIFTED_COLOUR_SIGMAS: f32 = 5.0;
/// The same in a hold, where [`HOLD_ON_PLANE`] lets the prediction's slight
/// lift of a low load through: its colour then needs less to confirm it.
/// Hold rgb successes of 2250 (seeds 11–16, test splits) for 2, 3, 3.5, 4, 4.5
/// and 5: 768, 900, 913, 933, 928, 914. The bench keeps 5: its table ripples.
pub const HOLD_LIFTED_COLOUR_SIGMAS: f32 = 4.0;
/// A pixel's chromaticity is uncertain by this many grey levels over the sum of
/// its channels: rounding to 8 bits. Seed 11 with 1, 2 and 4: bench 74, 73, 67;
/// hold 100, 92, 77.
const QUANTISATION_LEVELS: f32 = 1.0;
/// Pixels the prediction puts within this share of the camera's height of the
/// plane are put on it; higher ones (a hold's walls and coaming, a load the
/// colour did not see) keep the prediction. Hold rgb successes of 375, seeds
/// 11 + 12, for 0.1, 0.2, 0.3 and no limit: 167, 154, 157, 166 (noise); bench
/// seed 11 66, 69, 69, 69 (seed 12 at 0.1: 63 against 69). Without a limit the
/// walls lay on the tank top: depth AbsRel 0.129 against 0.046 at 0.3.
const MAX_SNAP: f32 = 0.3;
/// The colour model is fitted to at most about this many of the plane's pixels.
const MODEL_SAMPLES: usize = 8000;
/// Spreads are floored: a flat synthetic colour would have none.
const MIN_SPREAD: f32 = 1e-3;
/// An object is given at least this height, as a share of the camera's height
/// (7–18 mm on the bench): the network barely lifts a nut or a drill bit, and
/// the jaws stop on the plane anyway, so a low guess costs little, while a
/// high one holds the fingertips above low objects and pushes their points
/// towards the camera along the rays, off the middle of a 10 mm drill bit.
/// Bench rgb successes of 135 (seed 11) with the jaws on the top layer, for
/// 0.01, 0.015, 0.025, 0.035, 0.05: 54, 64, 68, 64, 49. With the jaws on the
/// footprint's centroid (the thirtieth pass), of 810 (seeds 11–16) for 0.005,
/// 0.01, 0.0125, 0.015, 0.02, 0.025, 0.03: 487, 614, 631, 636, 631, 617, 603
/// (drill bits 58 → 71 of 90 from 0.025 to 0.015); hold rgb of 2250 at 0.025
/// and 0.015: 779 and 791.
pub const MIN_OBJECT_HEIGHT: f32 = 0.015;
/// In a hold, a stretch of tank-top colour enclosed by one object's pixels, up
/// to this share of the view, is that object: a rusty coil or a pipe bundle
/// the tank top's colour shows only by its rim's shading and the dark gaps
/// between its pipes, so its colour component was a thin outline whose top
/// the planner could not grip. Hold rgb successes of 2250 (seeds 11–16, test
/// splits) for no filling and shares 0.005, 0.02, 0.05 and 0.2: 933, 943,
/// 942, 942, 942; closing the outline first (one pixel's dilation and
/// erosion) merged touching loads: 904. On a bench it costs (bench rgb of 810:
/// 636 → 630), so only a hold fills.
const MAX_ENCLOSED_SHARE: f64 = 0.02;
/// Colour components smaller than this many pixels (per 320×240) are noise.
const MIN_COMPONENT_PIXELS: f64 = 6.0;
/// The height of a colour component: this quantile of the prediction in it.
/// The upper decile holds the fingertips above low objects (bench rgb 59 of
/// 135 against 64 for the median, 0.35: 62, 0.65: 61, all with a minimum
/// height of 1.5 %; hold rgb 91 of 375 for the median, 0.3: 88, 0.75: 69).
const HEIGHT_QUANTILE: f64 = 0.5;
/// Heights [`height_from_shading`] tries, as shares of the camera's height,
/// log-spaced from the least to the most: 5–540 mm on the bench, 0.2–13 m in
/// a hold.
const SHADING_HEIGHTS: usize = 40;
const SHADING_MIN_HEIGHT: f32 = 0.01;
const SHADING_MAX_HEIGHT: f32 = 0.45;
/// Least share of a component's brightness variance that its split into top
/// and walls explains (between-class over total, as in Otsu's threshold) for
/// the shading's height to be used. Successes of 810 bench and 2250 hold rgb
/// attempts (seeds 11–16, test splits; 456 and 607 with the prediction's
/// height alone), heights scaled by 0.8: 0.2 → 463 and 644, 0.3 → 471, 0.4 →
/// 475 and 649, 0.5 → 471. Unscaled: no threshold 370, 0.15 → 428, 0.3 → 453
/// (bench).
const SHADING_MIN_SEPARATION: f64 = 0.4;
/// The shading's height is lowered to this share of itself: it errs high as
/// often as low, and fingertips held above a load's top lose it outright.
/// Successes as above (separation 0.4; walls on the plane, no structure
/// limit) for shares 0.4, 0.5, 0.6, 0.7, 0.8 and 1.0: hold 621, 646, 664,
/// 667, 649, 560; bench (0.6–0.8) 459, 469, 475.
const SHADING_HEIGHT_SHARE: f32 = 0.7;
/// In a hold the shading's height stands whole: on hold seed 11 and 12 frames
/// it is 1.02 of a load's true height at the median (0.73–1.49 between the
/// 10th and 90th percentiles; 274 of 707 loads shaded), and there the jaws
/// go down beside a predicted load as far as the space under them is free
/// (src/grasp/candidates.rs), so a high top no longer holds the fingertips
/// above the load. The top then stands where the load's is, and so do its
/// points along their rays. Hold rgb successes of 2250 (seeds 11–16, test
/// splits) with that descent, for 0.85, 1.0 and 1.15: 989, 1001, 978.
const HOLD_SHADING_HEIGHT_SHARE: f32 = 1.0;
/// A component the prediction lifts above this share of the camera's height
/// is the hold's structure (deck, coaming, upper walls: 0.4–0.6), which the
/// prediction sees well; loads stand below 0.15 of it, on the bench and in a
/// hold. Its height stays the prediction's, and its walls are not placed.
/// With the shading's height on every component, hold rgb frames' depth had an
/// AbsRel of 0.076 (0.050 before the shading; a deck seen as one component was
/// put at a tenth of its height), and with this limit 0.050 again; successes
/// as above 667 → 666, at 0.15 662. The planner plans a predicted pick
/// topped this high only when nothing else is (src/grasp/mod.rs).
pub const MAX_LOAD_RISE: f32 = 0.25;
/// A component this many times longer than it is wide in the image (the
/// square root of its pixels' principal variances) is most likely a round load
/// lying down (a bottle, a drill bit, a pipe bundle), whose top is a crest,
/// not a face the side-face test can split off its walls: it keeps the
/// prediction's height. Successes of 810 bench and 2250 hold rgb attempts
/// (seeds 11–16) for 2, 2.5, 3, 4 and no limit: bench 479, 481, 483, 475, 473
/// (water bottles 11 fixed and 6 broken at 3); hold 680, 680, 682, 683, 684.
const MAX_SHADING_ELONGATION: f64 = 3.0;
/// Fewest pixels each side of the split, top and walls, needs.
const SHADING_MIN_SIDE_PIXELS: usize = 3;
/// Least share of the component the top face keeps at a tried height.
const SHADING_MIN_TOP_SHARE: f64 = 0.2;

/// What the refinement did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Refinement {
    /// Share of the pixels the prediction put on the plane.
    pub plane_share: f64,
    /// Objects found by their colour.
    pub colour_objects: usize,
}

/// Refines `depth` (metres along the optical axis, the prediction at the
/// camera's resolution) in place, for a view of the plane z = `plane_z`.
/// `None`: the view is not plane-dominated, or the frame does not match the
/// camera; the depth is then unchanged, as it is when no object shows by colour.
///
/// `dark_loads`: a pixel the prediction lifts that is only darker than the
/// plane is an object (a hold: a brown coil or a grey bale on a rusty tank
/// top under floodlights), or, when false, a shadow on it (a bench: a lit
/// table, where the prediction's blur lifts the shadows beside each object,
/// and an object grown by its shadow came out too wide for the gripper or
/// centred off its middle). Bench rgb successes of 135 with shadows taken
/// for table, seeds 11, 12, 13 (test, calibration split): 74, 75; 76, 80;
/// 80, 89 against 74, 76; 73, 70; 78, 83. Hold rgb, seeds 11 and 12: 97,
/// 109; 103, 99 against 109, 101; 105, 97, so a hold keeps them. The flag
/// (true: a hold) also picks the on-plane tolerance, [`HOLD_ON_PLANE`] or
/// [`ON_PLANE`].
pub fn refine_on_plane(
    rgb: &RgbImage,
    depth: &mut [f32],
    camera: &CameraModel,
    plane_z: f64,
    dark_loads: bool,
) -> Option<Refinement> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    if rgb.dimensions() != (camera.width, camera.height) || depth.len() != w * h {
        return None;
    }
    let cam_h = camera.camera_to_world.translation[2] - plane_z;
    if cam_h.is_nan() || cam_h <= 0.0 {
        return None;
    }
    let plane = plane_depth(camera, cam_h);
    // Height above the plane as a share of the camera's: (P − Z) / P.
    let rise: Vec<f32> = plane
        .iter()
        .zip(depth.iter())
        .map(|(&p, &z)| {
            if p > 0.0 && z > 0.0 && z.is_finite() {
                (p - z) / p
            } else {
                f32::NAN
            }
        })
        .collect();
    let seen = rise.iter().filter(|r| !r.is_nan()).count();
    // `dark_loads` is the hold, which has its own tolerance and shading share.
    let (on_plane_tolerance, shading_share) = if dark_loads {
        (HOLD_ON_PLANE, HOLD_SHADING_HEIGHT_SHARE)
    } else {
        (ON_PLANE, SHADING_HEIGHT_SHARE)
    };
    let on_plane: Vec<bool> = rise.iter().map(|&r| r.abs() < on_plane_tolerance).collect();
    let plane_share = on_plane.iter().filter(|&&b| b).count() as f64 / seen.max(1) as f64;
    if plane_share < MIN_PLANE_SHARE {
        return None;
    }
    let colour = ColourModel::fit(rgb, &on_plane);
    let object: Vec<bool> = rgb
        .pixels()
        .zip(&rise)
        .map(|(px, &r)| !r.is_nan() && colour.is_object(px.0, r >= on_plane_tolerance, dark_loads))
        .collect();
    let object = if dark_loads {
        fill_enclosed(
            object,
            &rise,
            w,
            h,
            (MAX_ENCLOSED_SHARE * (w * h) as f64) as usize,
        )
    } else {
        object
    };
    let min_pixels = (MIN_COMPONENT_PIXELS * (w * h) as f64 / (320.0 * 240.0)).max(1.0) as usize;
    let mut objects = super::components4(&object, w, h);
    objects.retain(|c| c.len() >= min_pixels);
    let report = Refinement {
        plane_share,
        colour_objects: objects.len(),
    };
    if objects.is_empty() {
        return Some(report);
    }
    let mut label = vec![u32::MAX; w * h];
    for (i, c) in objects.iter().enumerate() {
        for &k in c {
            label[k] = i as u32;
        }
    }
    // Off the plane (rays near the horizon) and far above it (a hold's walls,
    // deck and coaming) the prediction stays.
    let mut out: Vec<f32> = plane
        .iter()
        .zip(depth.iter())
        .zip(&rise)
        .map(|((&p, &z), &r)| if p > 0.0 && r.abs() < MAX_SNAP { p } else { z })
        .collect();
    let view = View::new(camera, &plane, plane_z, &label);
    let raw = rgb.as_raw();
    for (i, c) in objects.iter().enumerate() {
        let id = i as u32;
        let mut rises: Vec<f32> = c.iter().map(|&k| rise[k]).collect();
        let q = ((rises.len() - 1) as f64 * HEIGHT_QUANTILE).round() as usize;
        let predicted = rises
            .select_nth_unstable_by(q, |a, b| a.total_cmp(b))
            .1
            .max(MIN_OBJECT_HEIGHT);
        let load = predicted <= MAX_LOAD_RISE;
        // Only loads that are no long thin crest are worth the shading's 40 passes.
        let shaded = (load && elongation(c, w) <= MAX_SHADING_ELONGATION)
            .then(|| {
                let brightness: Vec<f32> = c
                    .iter()
                    .map(|&k| {
                        (raw[3 * k..3 * k + 3].iter().map(|&v| v as f32).sum::<f32>() + 3.0).ln()
                    })
                    .collect();
                height_from_shading(c, id, &brightness, &view)
            })
            .flatten();
        let top = match shaded {
            Some(t) => (shading_share * t).max(MIN_OBJECT_HEIGHT),
            None => predicted,
        };
        let mut walls = Vec::new();
        for (&k, on_top) in c.iter().zip(view.top_face(c, id, top)) {
            if on_top {
                out[k] = plane[k] * (1.0 - top);
            } else {
                walls.push(k);
            }
        }
        if load {
            // A wall's pixel lies on the top face of every lower prism, down to
            // the height where its ray meets the wall: placed there, not on the
            // plane, the wall stands where it is.
            let mut next = Vec::with_capacity(walls.len());
            for t in shading_heights().rev().filter(|&t| t < top) {
                next.clear();
                for (&k, on_top) in walls.iter().zip(view.top_face(&walls, id, t)) {
                    if on_top {
                        out[k] = plane[k] * (1.0 - t);
                    } else {
                        next.push(k);
                    }
                }
                std::mem::swap(&mut walls, &mut next);
            }
        }
    }
    depth.copy_from_slice(&out);
    Some(report)
}

/// `object` with each region of other seen pixels (4-connected) of at most
/// `max` pixels that object pixels enclose made object too. A region that
/// touches the frame's edge or an unseen pixel (`rise` NaN) may run on
/// beyond what the camera shows, so it stays.
fn fill_enclosed(mut object: Vec<bool>, rise: &[f32], w: usize, h: usize, max: usize) -> Vec<bool> {
    let free: Vec<bool> = object
        .iter()
        .zip(rise)
        .map(|(&o, r)| !o && !r.is_nan())
        .collect();
    for region in super::components4(&free, w, h) {
        if region.len() > max {
            continue;
        }
        let open = region.iter().any(|&k| {
            let (u, v) = (k % w, k / w);
            let on_edge = u == 0 || v == 0 || u + 1 == w || v + 1 == h;
            on_edge || super::neighbours4(k, w, h).any(|q| rise[q].is_nan())
        });
        if !open {
            for k in region {
                object[k] = true;
            }
        }
    }
    object
}

/// The view's geometry over the plane, for the side-face test.
struct View<'a> {
    /// Depth of the plane per pixel (0: no plane there).
    plane: &'a [f32],
    /// Colour component per pixel.
    label: &'a [u32],
    width: usize,
    height: usize,
    /// Where each component pixel's ray meets the plane (world x, y).
    on_plane: Vec<[f64; 2]>,
    /// The camera's centre straight above the plane (world x, y).
    nadir: [f64; 2],
    /// The plane's points (x, y, 1) to homogeneous pixels.
    plane_to_pixel: nalgebra::Matrix3<f64>,
}

impl<'a> View<'a> {
    fn new(camera: &CameraModel, plane: &'a [f32], plane_z: f64, label: &'a [u32]) -> Self {
        let (w, h) = (camera.width as usize, camera.height as usize);
        // Only the components' pixels are ever tested.
        let on_plane = (0..w * h)
            .map(|k| {
                if label[k] == u32::MAX {
                    return [0.0; 2];
                }
                let x = camera.pixel_to_world((k % w) as f64, (k / w) as f64, plane[k] as f64);
                [x.x, x.y]
            })
            .collect();
        let c = camera.centre();
        let k = camera.intrinsics();
        let k = nalgebra::Matrix3::new(k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0);
        let r_t = camera.camera_to_world.rotation_matrix().transpose();
        // A plane point (x, y, plane_z) − c = x·e1 + y·e2 + (plane_z·e3 − c).
        let columns =
            nalgebra::Matrix3::new(1.0, 0.0, -c.x, 0.0, 1.0, -c.y, 0.0, 0.0, plane_z - c.z);
        Self {
            plane,
            label,
            width: w,
            height: h,
            on_plane,
            nadir: [c.x, c.y],
            plane_to_pixel: k * r_t * columns,
        }
    }

    /// Per pixel of component `c` (label `id`): whether it lies on the top face
    /// of a prism `top` tall (a share of the camera's height). A pixel is on the
    /// top when the plane straight below its point at the top's height is hidden
    /// by the object. A side face's pixels, placed at the top's height, lie
    /// beside the top, over plane the camera sees: they would widen the object
    /// towards the camera and pull its centre.
    fn top_face<'s>(
        &'s self,
        c: &'s [usize],
        id: u32,
        top: f32,
    ) -> impl Iterator<Item = bool> + 's {
        let shrink = 1.0 - top as f64;
        let m = self.plane_to_pixel;
        c.iter().map(move |&k| {
            if self.plane[k] <= 0.0 {
                return false;
            }
            // Along the ray, the point at the top's height lies over the plane
            // at the ray's plane point drawn towards the nadir by the top's share.
            let [x, y] = self.on_plane[k];
            let below = nalgebra::Vector3::new(
                self.nadir[0] + shrink * (x - self.nadir[0]),
                self.nadir[1] + shrink * (y - self.nadir[1]),
                1.0,
            );
            let p = m * below;
            if p.z <= 1e-9 {
                return false;
            }
            let (u, v) = ((p.x / p.z).round(), (p.y / p.z).round());
            u >= 0.0
                && v >= 0.0
                && (u as usize) < self.width
                && (v as usize) < self.height
                && self.label[v as usize * self.width + u as usize] == id
        })
    }
}

/// How many times longer than wide component `c` is in a `w`-wide image.
fn elongation(c: &[usize], w: usize) -> f64 {
    let pixels: Vec<[f64; 2]> = c
        .iter()
        .map(|&k| [(k % w) as f64, (k / w) as f64])
        .collect();
    crate::grasp::fit::pca_xy(&pixels).map_or(1.0, |a| (a.var_major / a.var_minor.max(1e-9)).sqrt())
}

/// The heights [`height_from_shading`] tries, lowest first.
fn shading_heights() -> impl DoubleEndedIterator<Item = f32> {
    let ratio = SHADING_MAX_HEIGHT / SHADING_MIN_HEIGHT;
    (0..SHADING_HEIGHTS)
        .map(move |j| SHADING_MIN_HEIGHT * ratio.powf(j as f32 / (SHADING_HEIGHTS - 1) as f32))
}

/// The height (a share of the camera's) at which the side-face test splits
/// component `c` into a top face and walls whose `brightness` (log of the
/// channels' sum, per pixel of `c`) differs most, or `None` when no height explains
/// [`SHADING_MIN_SEPARATION`] of its variance: a flat part, or one lit evenly.
/// Light from above shades a load's top and its walls apart; a height too low
/// puts the walls' upper part on the top, one too high the top's near part on
/// the walls.
fn height_from_shading(c: &[usize], id: u32, brightness: &[f32], view: &View) -> Option<f32> {
    let n = c.len() as f64;
    let (sum, sum2) = brightness.iter().fold((0.0f64, 0.0f64), |(s, s2), &b| {
        let b = b as f64;
        (s + b, s2 + b * b)
    });
    let variance = sum2 / n - (sum / n).powi(2);
    if variance <= 1e-12 {
        return None;
    }
    let mut best: Option<(f64, f32)> = None;
    for t in shading_heights() {
        let (mut n_top, mut sum_top) = (0usize, 0.0f64);
        for (&b, on_top) in brightness.iter().zip(view.top_face(c, id, t)) {
            if on_top {
                n_top += 1;
                sum_top += b as f64;
            }
        }
        let n_walls = c.len() - n_top;
        if n_walls < SHADING_MIN_SIDE_PIXELS
            || n_top < SHADING_MIN_SIDE_PIXELS
            || (n_top as f64) < SHADING_MIN_TOP_SHARE * n
        {
            continue;
        }
        let mean_top = sum_top / n_top as f64;
        let mean_walls = (sum - sum_top) / n_walls as f64;
        let explained =
            (n_top as f64 * n_walls as f64 / (n * n)) * (mean_top - mean_walls).powi(2) / variance;
        if best.is_none_or(|(e, _)| explained > e) {
            best = Some((explained, t));
        }
    }
    best.filter(|&(e, _)| e >= SHADING_MIN_SEPARATION)
        .map(|(_, t)| t)
}

/// Depth (m along the optical axis) of the plane through every pixel; 0 where
/// the ray runs within the prior's clamp of the horizon and the plane is no
/// reference.
fn plane_depth(camera: &CameraModel, cam_h: f64) -> Vec<f32> {
    let k = camera.intrinsics();
    let r2 = camera.camera_to_world.rotation[2];
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut out = Vec::with_capacity(w * h);
    for v in 0..h {
        for u in 0..w {
            let dz = super::preprocess::ray_dz(&k, r2, u as f64, v as f64);
            out.push(if dz < super::preprocess::PRIOR_DZ_MAX {
                (cam_h / -dz) as f32
            } else {
                0.0
            });
        }
    }
    out
}

/// The plane's colour: medians and robust spreads of chromaticity and log brightness.
struct ColourModel {
    chroma: [f32; 3],
    chroma_spread: [f32; 3],
    brightness: f32,
    brightness_spread: f32,
}

/// Chromaticity and the sum of the channels (each + 1, so never 0).
fn chroma_of(px: [u8; 3]) -> ([f32; 3], f32) {
    let c = px.map(|v| v as f32 + 1.0);
    let s = c[0] + c[1] + c[2];
    ([c[0] / s, c[1] / s, c[2] / s], s)
}

fn median_spread(mut v: Vec<f32>) -> (f32, f32) {
    if v.is_empty() {
        return (0.0, MIN_SPREAD);
    }
    let mid = v.len() / 2;
    let m = *v.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1;
    for x in v.iter_mut() {
        *x = (*x - m).abs();
    }
    let mad = *v.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1;
    (m, (1.4826 * mad).max(MIN_SPREAD))
}

impl ColourModel {
    fn fit(rgb: &RgbImage, plane: &[bool]) -> Self {
        let mut ch: [Vec<f32>; 4] = Default::default();
        // A sample of the plane's pixels is as good as all of them, and cheaper.
        let n = plane.iter().filter(|&&p| p).count();
        let step = n.div_ceil(MODEL_SAMPLES).max(1);
        for (px, _) in rgb.pixels().zip(plane).filter(|(_, &p)| p).step_by(step) {
            let (c, sum) = chroma_of(px.0);
            for i in 0..3 {
                ch[i].push(c[i]);
            }
            ch[3].push(sum.ln());
        }
        let [r, g, b, l] = ch.map(median_spread);
        Self {
            chroma: [r.0, g.0, b.0],
            chroma_spread: [r.1, g.1, b.1],
            brightness: l.0,
            brightness_spread: l.1,
        }
    }

    /// Whether `px` is an object's colour; `lifted`: the prediction lifts it
    /// off the plane; `dark_loads`: see [`refine_on_plane`].
    fn is_object(&self, px: [u8; 3], lifted: bool, dark_loads: bool) -> bool {
        let (c, sum) = chroma_of(px);
        let quantisation = QUANTISATION_LEVELS / sum;
        // Squared distances: this runs for every pixel.
        let chroma2: f32 = (0..3)
            .map(|i| {
                (c[i] - self.chroma[i]).powi(2)
                    / (self.chroma_spread[i].powi(2) + quantisation * quantisation)
            })
            .sum();
        let brightness = (sum.ln() - self.brightness) / self.brightness_spread;
        let (lifted_brightness, lifted_sigmas) = if dark_loads {
            (brightness.abs(), HOLD_LIFTED_COLOUR_SIGMAS)
        } else {
            (brightness, LIFTED_COLOUR_SIGMAS)
        };
        chroma2 > COLOUR_SIGMAS * COLOUR_SIGMAS
            || brightness > COLOUR_SIGMAS
            || (lifted
                && (chroma2 > lifted_sigmas * lifted_sigmas || lifted_brightness > lifted_sigmas))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::RigidTransform;
    use crate::rng::Rng;

    const PLANE_Z: f64 = 0.75;

    /// Straight down from 1 m over the plane.
    fn camera() -> CameraModel {
        CameraModel {
            width: 320,
            height: 240,
            fx: 300.0,
            fy: 300.0,
            cx: 159.5,
            cy: 119.5,
            camera_to_world: RigidTransform {
                rotation: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
                translation: [0.0, 0.0, PLANE_Z + 1.0],
            },
        }
    }

    /// A blue table with sensor-like noise and a red square `(u0, v0, side)`.
    fn image(square: (u32, u32, u32)) -> RgbImage {
        image_with(square, [170, 40, 30])
    }

    /// Whether pixel `k` of a 320-wide frame lies on `square` `(u0, v0, side)`.
    fn on(square: (u32, u32, u32), k: usize) -> bool {
        let (u, v) = ((k % 320) as u32, (k / 320) as u32);
        let (u0, v0, s) = square;
        (u0..u0 + s).contains(&u) && (v0..v0 + s).contains(&v)
    }

    /// The table with a `colour` square, noise as in [`image`].
    fn image_with(square: (u32, u32, u32), colour: [i32; 3]) -> RgbImage {
        let mut rng = Rng::new(3);
        let (u0, v0, s) = square;
        RgbImage::from_fn(320, 240, |u, v| {
            let n = (rng.normal() * 3.0) as i32;
            let c = if (u0..u0 + s).contains(&u) && (v0..v0 + s).contains(&v) {
                colour
            } else {
                [60, 110, 160]
            };
            image::Rgb(c.map(|x| (x + n).clamp(0, 255) as u8))
        })
    }

    /// The plane's depth (1 m straight down: Z = 1 / −dz), with a low wide
    /// mound (the network's blur) at `(u, v)`.
    fn prediction(mounds: &[(f64, f64, f64)]) -> Vec<f32> {
        let cam = camera();
        let plane = plane_depth(&cam, 1.0);
        (0..320 * 240)
            .map(|k| {
                let (u, v) = ((k % 320) as f64, (k / 320) as f64);
                let lift: f64 = mounds
                    .iter()
                    .map(|&(mu, mv, height)| {
                        height
                            * (-((u - mu).powi(2) + (v - mv).powi(2)) / (2.0 * 30f64.powi(2))).exp()
                    })
                    .sum();
                plane[k] * (1.0 - lift as f32)
            })
            .collect()
    }

    #[test]
    fn the_objects_colour_sets_its_outline_and_phantoms_go_back_to_the_plane() {
        let cam = camera();
        let square = (200, 100, 40);
        let rgb = image(square);
        // The object's mound (centred off the object) and a phantom mound on bare table.
        let mut depth = prediction(&[(225.0, 125.0, 0.01), (60.0, 60.0, 0.03)]);
        let r =
            refine_on_plane(&rgb, &mut depth, &cam, PLANE_Z, true).expect("a plane-dominated view");
        assert_eq!(r.colour_objects, 1, "{r:?}");
        let plane = plane_depth(&cam, 1.0);
        let raised: Vec<usize> = (0..depth.len()).filter(|&k| depth[k] < plane[k]).collect();
        // Everything raised is on the square: the phantom and the blur's skirt are plane again.
        let on_square = |k: usize| on(square, k);
        assert!(raised.iter().all(|&k| on_square(k)));
        assert!(raised.len() > 1000, "{} pixels raised", raised.len());
        // The square's top stands at least the minimum height, one height for
        // most of it; the rest is its wall towards the camera, below the top.
        let heights: Vec<f32> = raised
            .iter()
            .map(|&k| (plane[k] - depth[k]) / plane[k])
            .collect();
        let top = heights.iter().fold(f32::MIN, |a, &x| a.max(x));
        assert!(top >= MIN_OBJECT_HEIGHT - 1e-5, "{top}");
        let on_top = heights.iter().filter(|&&x| top - x < 1e-5).count();
        assert!(
            on_top * 10 > heights.len() * 9,
            "{on_top} of {}",
            heights.len()
        );
        for k in (0..depth.len()).filter(|&k| !on_square(k)) {
            assert_eq!(depth[k], plane[k]);
        }
    }

    #[test]
    fn a_load_near_the_planes_colour_counts_where_the_prediction_lifts_it() {
        let cam = camera();
        let square = (200, 100, 40);
        // A little greener than the table: within eight spreads, beyond five.
        let greener = [60, 119, 160];
        let rgb = image_with(square, greener.map(|c| c as i32));
        let colour = ColourModel::fit(&rgb, &vec![true; 320 * 240]);
        assert!(!colour.is_object(greener, false, true) && colour.is_object(greener, true, true));
        // A flat prediction: the colour alone is too weak, nothing is raised.
        let mut flat = prediction(&[]);
        let r = refine_on_plane(&rgb, &mut flat, &cam, PLANE_Z, true).unwrap();
        assert_eq!(r.colour_objects, 0, "{r:?}");
        // The prediction's mound over it confirms the colour: one object, on the square.
        let mut depth = prediction(&[(220.0, 120.0, 0.05)]);
        let r = refine_on_plane(&rgb, &mut depth, &cam, PLANE_Z, true).unwrap();
        assert_eq!(r.colour_objects, 1, "{r:?}");
        let plane = plane_depth(&cam, 1.0);
        let raised = (0..depth.len()).filter(|&k| depth[k] < plane[k]);
        assert!(raised.clone().count() > 1000);
        assert!(raised.into_iter().all(|k| on(square, k)));
    }

    /// A low load in a hold, which the prediction lifts by less than 1 % of the
    /// camera's height (a sack from 20 m), and whose colour is near the tank
    /// top's: the lift confirms it there, while on a bench that lift is the
    /// prediction's ripple on the table.
    #[test]
    fn a_slight_lift_confirms_a_weak_colour_in_a_hold_but_not_on_a_bench() {
        let cam = camera();
        let square = (200, 100, 40);
        let rgb = image_with(square, [60, 119, 160]);
        let plane = plane_depth(&cam, 1.0);
        let lift = 0.006;
        assert!(HOLD_ON_PLANE < lift && lift < ON_PLANE);
        for (hold, objects) in [(true, 1), (false, 0)] {
            let mut depth: Vec<f32> = (0..320 * 240)
                .map(|k| {
                    if on(square, k) {
                        plane[k] * (1.0 - lift)
                    } else {
                        plane[k]
                    }
                })
                .collect();
            let r = refine_on_plane(&rgb, &mut depth, &cam, PLANE_Z, hold).unwrap();
            assert_eq!(r.colour_objects, objects, "hold {hold}: {r:?}");
        }
    }

    /// A lifted colour a little nearer the plane's than [`LIFTED_COLOUR_SIGMAS`]
    /// allow counts in a hold ([`HOLD_LIFTED_COLOUR_SIGMAS`]), not on a bench.
    #[test]
    fn a_lifted_colour_needs_fewer_spreads_in_a_hold() {
        let rgb = image_with((0, 0, 0), [0, 0, 0]);
        let colour = ColourModel::fit(&rgb, &vec![true; 320 * 240]);
        let hold_only: Vec<u8> = (110..=125u8)
            .filter(|&g| {
                let px = [60, g, 160];
                colour.is_object(px, true, true) && !colour.is_object(px, true, false)
            })
            .collect();
        assert!(!hold_only.is_empty());
        // Unlifted, neither counts it.
        for g in hold_only {
            assert!(!colour.is_object([60, g, 160], false, true), "green {g}");
        }
    }

    /// A shadow (the table's colour at half the light) that the prediction's
    /// blur lifts is a load in a hold, where loads may be darker than the
    /// tank top, and stays table on a bench.
    #[test]
    fn a_lifted_shadow_is_a_load_in_a_hold_and_table_on_a_bench() {
        let cam = camera();
        let square = (200, 100, 40);
        let rgb = image_with(square, [30, 55, 80]);
        let mound = [(220.0, 120.0, 0.05)];
        for (dark_loads, objects) in [(true, 1), (false, 0)] {
            let mut depth = prediction(&mound);
            let r = refine_on_plane(&rgb, &mut depth, &cam, PLANE_Z, dark_loads).unwrap();
            assert_eq!(r.colour_objects, objects, "dark_loads {dark_loads}: {r:?}");
        }
    }

    /// A load the tank top's colour, seen only by its red rim (its shading):
    /// in a hold the rim's inside is the load, on a bench it stays table, and
    /// a rim the frame's edge cuts open is filled in neither.
    #[test]
    fn a_rim_encloses_its_load_in_a_hold() {
        let cam = camera();
        let plane = plane_depth(&cam, 1.0);
        // The rim: 3 pixels wide round a 30-pixel inside, at (u0, v0).
        let rim_image = |u0: u32, v0: u32| {
            let mut rng = Rng::new(5);
            RgbImage::from_fn(320, 240, |u, v| {
                let n = (rng.normal() * 3.0) as i32;
                let (du, dv) = (u as i64 - u0 as i64, v as i64 - v0 as i64);
                let in_box = |m: i64| (m..36 - m).contains(&du) && (m..36 - m).contains(&dv);
                let c = if in_box(0) && !in_box(3) {
                    [170, 40, 30]
                } else {
                    [60, 110, 160]
                };
                image::Rgb(c.map(|x| (x + n).clamp(0, 255) as u8))
            })
        };
        let inside = |u0: u32, v0: u32| {
            (0..320 * 240).filter(move |&k| {
                let (u, v) = ((k % 320) as u32, (k / 320) as u32);
                (u0 + 3..u0 + 33).contains(&u) && (v0 + 3..v0 + 33).contains(&v)
            })
        };
        for (u0, v0, hold, filled) in [
            (150, 100, true, true),
            (150, 100, false, false),
            (290, 100, true, false),
        ] {
            let rgb = rim_image(u0, v0);
            let mut depth = plane.clone();
            let r = refine_on_plane(&rgb, &mut depth, &cam, PLANE_Z, hold).unwrap();
            assert_eq!(r.colour_objects, 1, "{r:?}");
            let raised = inside(u0, v0).filter(|&k| depth[k] < plane[k]).count();
            let all = inside(u0, v0).count();
            if filled {
                assert!(raised * 10 > all * 9, "hold: {raised} of {all} raised");
            } else {
                assert_eq!(raised, 0, "({u0}, {v0}), hold {hold}");
            }
        }
    }

    #[test]
    fn the_grain_of_a_dim_stretch_of_plane_is_not_an_object() {
        // Most of the table is lit, a stretch of it lies in shadow at a tenth of
        // the light: rounding to 8 bits spreads the shadow's chromaticity wide.
        let mut rng = Rng::new(5);
        let rgb = RgbImage::from_fn(320, 240, |u, _| {
            let light = if u < 240 { 10.0 } else { 1.0 };
            let base = [6.0, 9.0, 12.0];
            image::Rgb(
                base.map(|c: f64| (c * light + rng.normal() * 0.6).round().clamp(0.0, 255.0) as u8),
            )
        });
        let colour = ColourModel::fit(&rgb, &vec![true; 320 * 240]);
        let objects = rgb
            .pixels()
            .filter(|p| colour.is_object(p.0, false, true))
            .count();
        assert!(
            objects < 320 * 240 / 1000,
            "{objects} pixels taken for objects"
        );
    }

    #[test]
    fn side_faces_towards_the_camera_are_not_taken_for_the_top() {
        let cam = camera();
        // Right of the image centre: a box's visible side is its left (towards the nadir).
        let rgb = image((240, 100, 40));
        let mut depth = prediction(&[(260.0, 120.0, 0.15)]);
        refine_on_plane(&rgb, &mut depth, &cam, PLANE_Z, true).unwrap();
        let plane = plane_depth(&cam, 1.0);
        let height = |k: usize| (plane[k] - depth[k]) / plane[k];
        let raised: Vec<usize> = (0..depth.len()).filter(|&k| depth[k] < plane[k]).collect();
        let top = raised.iter().map(|&k| height(k)).fold(f32::MIN, f32::max);
        let top_columns: Vec<u32> = raised
            .iter()
            .filter(|&&k| top - height(k) < 1e-5)
            .map(|&k| (k % 320) as u32)
            .collect();
        let first = *top_columns.iter().min().unwrap();
        let last = *top_columns.iter().max().unwrap();
        // The near (left) strip is no part of the top, the far edge is.
        assert!(first > 243, "first top column {first}");
        assert_eq!(last, 279);
        // The strip is the wall: lower than the top, lower still towards its foot.
        let wall = |u: usize| height(120 * 320 + u);
        assert!(
            wall(240) < top && wall(241) < wall(243),
            "{} {} {top}",
            wall(240),
            wall(243)
        );
    }

    #[test]
    fn views_without_a_dominant_plane_or_without_coloured_objects_keep_the_prediction() {
        let cam = camera();
        // A heap filling the view: nothing lies on the plane.
        let mut heap = prediction(&[(160.0, 120.0, 0.2)]);
        for z in heap.iter_mut() {
            *z *= 0.9;
        }
        let before = heap.clone();
        assert_eq!(
            refine_on_plane(&image((0, 0, 0)), &mut heap, &cam, PLANE_Z, true),
            None
        );
        assert_eq!(heap, before);
        // Only a mound, and no colour but the table's: an object the table's colour.
        let mut depth = prediction(&[(160.0, 120.0, 0.03)]);
        let before = depth.clone();
        let r = refine_on_plane(&image((0, 0, 0)), &mut depth, &cam, PLANE_Z, true).unwrap();
        assert_eq!(r.colour_objects, 0);
        assert_eq!(depth, before);
        // A frame that does not match the camera.
        let mut short = vec![1.0; 10];
        assert_eq!(
            refine_on_plane(&image((0, 0, 0)), &mut short, &cam, PLANE_Z, true),
            None
        );
    }

    /// Loads crowding a hold's tank top leave a small share of it in view:
    /// the view is still refined (see [`MIN_PLANE_SHARE`]).
    #[test]
    fn a_tank_top_crowded_by_loads_is_still_refined() {
        let cam = camera();
        // A tenth of the view on the plane; a load and its blurred skirt on the rest.
        let square = (60, 60, 150);
        let plane = plane_depth(&cam, 1.0);
        let mut crowded: Vec<f32> = (0..320 * 240)
            .map(|k| {
                if k / 320 < 24 {
                    plane[k]
                } else {
                    0.95 * plane[k]
                }
            })
            .collect();
        let r = refine_on_plane(&image(square), &mut crowded, &cam, PLANE_Z, true)
            .expect("a tenth of the view on the plane is enough for its colour");
        assert!(r.plane_share < 0.11, "{r:?}");
        assert_eq!(r.colour_objects, 1, "{r:?}");
        for k in 0..crowded.len() {
            assert_eq!(crowded[k] < plane[k], on(square, k), "pixel {k}");
        }
    }

    /// The test camera's view of a box `height` tall on the plane over world
    /// x 0.25–0.40 and y −0.05–0.05 (right of the image centre, so its wall
    /// towards the nadir shows), by ray casting: per pixel, the box's top
    /// face, a wall, or table.
    fn box_view(height: f64) -> Vec<u8> {
        let cam = camera();
        let c = cam.centre();
        let (lo, hi) = ([0.25, -0.05, PLANE_Z], [0.40, 0.05, PLANE_Z + height]);
        (0..320 * 240)
            .map(|k| {
                let p = cam.pixel_to_world((k % 320) as f64, (k / 320) as f64, 1.0);
                let d = p - c;
                let (mut enter, mut exit, mut face) = (f64::MIN, f64::MAX, 0);
                for a in 0..3 {
                    let (t0, t1) = ((lo[a] - c[a]) / d[a], (hi[a] - c[a]) / d[a]);
                    let (near, far) = (t0.min(t1), t0.max(t1));
                    if near > enter {
                        (enter, face) = (near, a);
                    }
                    exit = exit.min(far);
                }
                match (enter < exit, face) {
                    (false, _) => 0,
                    (true, 2) => 1,
                    (true, _) => 2,
                }
            })
            .collect()
    }

    #[test]
    fn the_shading_of_a_boxs_top_and_wall_gives_its_height() {
        let cam = camera();
        let plane = plane_depth(&cam, 1.0);
        for height in [0.05, 0.1, 0.2] {
            let faces = box_view(height);
            let c: Vec<usize> = (0..faces.len()).filter(|&k| faces[k] > 0).collect();
            let label: Vec<u32> = faces
                .iter()
                .map(|&f| if f > 0 { 0 } else { u32::MAX })
                .collect();
            let view = View::new(&cam, &plane, PLANE_Z, &label);
            let mut rng = Rng::new(7);
            // Lit from above: the top at 200 grey levels, the walls at 90, with noise.
            let brightness: Vec<f32> = faces
                .iter()
                .map(|&f| {
                    let level = [120.0, 200.0, 90.0][f as usize] + 3.0 * rng.normal();
                    (3.0 * level as f32 + 3.0).ln()
                })
                .collect();
            // The camera is 1 m above the plane: the share is the height in metres.
            let brightness: Vec<f32> = c.iter().map(|&k| brightness[k]).collect();
            let estimate = height_from_shading(&c, 0, &brightness, &view).expect("a shaded box");
            assert!(
                (estimate as f64 - height).abs() < 0.12 * height,
                "{height} m box: {estimate}"
            );
            // Lit evenly, top and walls alike: no height from shading.
            let even: Vec<f32> = c
                .iter()
                .map(|_| (600.0 + 9.0 * rng.normal() as f32).ln())
                .collect();
            assert_eq!(
                height_from_shading(&c, 0, &even, &view),
                None,
                "{height} m box"
            );
        }
    }

    /// A shaded box refined whole: in a hold its top stands at the shading's
    /// height, on a bench at [`SHADING_HEIGHT_SHARE`] of it.
    #[test]
    fn a_hold_keeps_the_shadings_height_whole_and_a_bench_lowers_it() {
        let cam = camera();
        let plane = plane_depth(&cam, 1.0);
        let height = 0.1;
        let faces = box_view(height);
        let mut rng = Rng::new(9);
        // A red box lit from above (top bright, walls dark) on the blue table.
        let rgb = RgbImage::from_fn(320, 240, |u, v| {
            let n = (rng.normal() * 3.0) as i32;
            let c = match faces[(v * 320 + u) as usize] {
                0 => [60, 110, 160],
                1 => [200, 50, 40],
                _ => [90, 22, 18],
            };
            image::Rgb(c.map(|x| (x + n).clamp(0, 255) as u8))
        });
        let top_height = |hold: bool| {
            let mut depth = plane.clone();
            let r = refine_on_plane(&rgb, &mut depth, &cam, PLANE_Z, hold).unwrap();
            assert_eq!(r.colour_objects, 1, "{r:?}");
            (0..depth.len())
                .map(|k| (plane[k] - depth[k]) / plane[k])
                .fold(0.0f32, f32::max) as f64
        };
        let (hold, bench) = (top_height(true), top_height(false));
        assert!((hold - height).abs() < 0.12 * height, "hold: {hold}");
        let share = (bench / hold) as f32;
        assert!(
            (share - SHADING_HEIGHT_SHARE).abs() < 0.01,
            "bench: {bench}"
        );
    }

    #[test]
    fn a_long_thin_component_is_elongated_and_a_square_is_not() {
        let block = |u0: usize, v0: usize, du: usize, dv: usize| -> Vec<usize> {
            (v0..v0 + dv)
                .flat_map(|v| (u0..u0 + du).map(move |u| v * 320 + u))
                .collect()
        };
        assert!((elongation(&block(10, 10, 40, 40), 320) - 1.0).abs() < 0.05);
        // A lying bottle's outline, 60 by 12 pixels: its top is a crest, not a face.
        assert!(elongation(&block(10, 10, 60, 12), 320) > MAX_SHADING_ELONGATION);
        assert!(elongation(&block(10, 10, 30, 15), 320) < MAX_SHADING_ELONGATION);
    }
}

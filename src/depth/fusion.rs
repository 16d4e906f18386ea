//! Fusion of sensor depth with predicted depth: the sensor where it measured,
//! the prediction aligned to the sensor by a robust scale/shift fit elsewhere.

/// How the prediction was aligned to the sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Alignment {
    /// z_sensor ≈ scale · z_predicted + shift.
    pub scale: f64,
    pub shift: f64,
    /// Pixel pairs the fit used.
    pub pairs: usize,
    /// Share of those pairs the robust fit kept as inliers.
    pub inlier_share: f64,
    /// Median of |z_sensor − (scale · z_predicted + shift)| / z_sensor over
    /// the pairs: how well the prediction's shape matches what the sensor
    /// measured (the inlier share cannot say: its cut-off scales with the misfit).
    pub residual: f64,
}

/// A fused depth map and which of its pixels the sensor measured.
#[derive(Debug, Clone)]
pub struct Fused {
    /// Metres along the optical axis, 0 = unknown.
    pub depth: Vec<f32>,
    /// True where the value is the sensor's own measurement.
    pub measured: Vec<bool>,
    pub alignment: Alignment,
}

impl Alignment {
    /// Whether the prediction fits the sensor well enough to fill its holes:
    /// a misfit of at most [`MAX_FILL_RESIDUAL`], or too few pairs to tell
    /// (then the prediction is all there is).
    pub fn fills_holes(&self) -> bool {
        self.residual.is_nan() || self.residual <= MAX_FILL_RESIDUAL
    }
}

impl Fused {
    /// Whether the prediction filled the sensor's holes; false when it
    /// misfit the sensor (the holes then stay unknown, as with the sensor alone).
    pub fn filled(&self) -> bool {
        self.alignment.fills_holes()
    }
}

/// The prediction fills holes only where its aligned shape matches the
/// sensor's to within this median relative residual: a prediction that far
/// off the pixels the sensor measured is not describing this scene, and in
/// the holes it invents loads. On the real RealSense frames of an empty ARC
/// tote in tests/realdata.rs (the network knows simulated holds and benches)
/// the residuals are 5.8 % and 7.5 %, and without this limit the second
/// tote's filled wall shadows gave 2 grasps, the first at confidence 0.25,
/// higher than any grasp on the real objects. Simulated frames sit far
/// below: over the 750 hold rgbd frames of seed 11 (both splits) the
/// median is 0.26 % and 99 % are under 6.9 %, and the bench's 270 are all
/// under 1.7 %. Hold and bench rgbd successes, seeds 11–13 (2250 and 810
/// attempts), are the same with and without it: 2101 and 711.
pub const MAX_FILL_RESIDUAL: f64 = 0.03;

/// Fewer valid pairs than this and the prediction is used unaligned.
const MIN_PAIRS: usize = 64;
/// The fit samples at most this many pairs; more adds time, not accuracy.
const MAX_PAIRS: usize = 6000;

fn valid(z: f32) -> bool {
    z.is_finite() && z > 0.0
}

fn median(v: &mut [f64]) -> f64 {
    let mid = v.len() / 2;
    *v.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1
}

/// Fits z_s ≈ a z_p + b by iteratively reweighted least squares with Tukey's
/// biweight, starting from the median ratio, so holes' edges, flying pixels and
/// the odd mislabelled region do not drag the fit.
pub fn fit_scale_shift(sensor: &[f32], predicted: &[f32]) -> Alignment {
    let idx: Vec<usize> = (0..sensor.len().min(predicted.len()))
        .filter(|&i| valid(sensor[i]) && valid(predicted[i]))
        .collect();
    let step = idx.len().div_ceil(MAX_PAIRS).max(1);
    let pairs: Vec<(f64, f64)> = idx
        .iter()
        .step_by(step)
        .map(|&i| (predicted[i] as f64, sensor[i] as f64))
        .collect();
    if pairs.len() < MIN_PAIRS {
        return Alignment {
            scale: 1.0,
            shift: 0.0,
            pairs: pairs.len(),
            inlier_share: 0.0,
            residual: f64::NAN,
        };
    }
    let mut ratios: Vec<f64> = pairs.iter().map(|(p, s)| s / p).collect();
    let (mut a, mut b) = (median(&mut ratios), 0.0);
    let mut inliers = pairs.len();
    for _ in 0..8 {
        let mut res: Vec<f64> = pairs.iter().map(|(p, s)| (s - (a * p + b)).abs()).collect();
        let mad = median(&mut res).max(1e-4);
        let c = 4.685 * 1.4826 * mad;
        let (mut sw, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        inliers = 0;
        for (p, s) in &pairs {
            let r = (s - (a * p + b)) / c;
            if r.abs() >= 1.0 {
                continue;
            }
            inliers += 1;
            let w = (1.0 - r * r).powi(2);
            sw += w;
            sx += w * p;
            sy += w * s;
            sxx += w * p * p;
            sxy += w * p * s;
        }
        let det = sw * sxx - sx * sx;
        if sw <= 0.0 || det.abs() < 1e-12 * sw * sw {
            break;
        }
        let (na, nb) = ((sw * sxy - sx * sy) / det, (sxx * sy - sx * sxy) / det);
        if !(na.is_finite() && nb.is_finite() && na > 0.0) {
            break;
        }
        let converged = (na - a).abs() < 1e-6 && (nb - b).abs() < 1e-6;
        (a, b) = (na, nb);
        if converged {
            break;
        }
    }
    let mut relative: Vec<f64> = pairs
        .iter()
        .map(|(p, s)| (s - (a * p + b)).abs() / s)
        .collect();
    Alignment {
        scale: a,
        shift: b,
        pairs: pairs.len(),
        inlier_share: inliers as f64 / pairs.len() as f64,
        residual: median(&mut relative),
    }
}

/// Side of the tiles over which the prediction's local bias is measured, pixels.
const TILE: usize = 16;
/// Valid pixels a tile needs for its own bias estimate.
const MIN_TILE_PAIRS: usize = 12;

/// Local correction of the aligned prediction: per tile, the median of
/// (sensor − aligned prediction) where both exist; tiles without enough pairs
/// borrow from their neighbours; sampled bilinearly between tile centres.
/// A global fit cannot fix a model that is wrong in one region (the coaming
/// predicted too far, say); the sensor around a hole can.
fn local_offsets(sensor: &[f32], aligned: &[f32], width: usize, height: usize) -> Vec<f32> {
    let (tx, ty) = (width.div_ceil(TILE), height.div_ceil(TILE));
    let mut tiles: Vec<Option<f32>> = vec![None; tx * ty];
    let mut buf = Vec::new();
    for j in 0..ty {
        for i in 0..tx {
            buf.clear();
            for y in j * TILE..((j + 1) * TILE).min(height) {
                for x in i * TILE..((i + 1) * TILE).min(width) {
                    let k = y * width + x;
                    if valid(sensor[k]) && valid(aligned[k]) {
                        buf.push((sensor[k] - aligned[k]) as f64);
                    }
                }
            }
            if buf.len() >= MIN_TILE_PAIRS {
                tiles[j * tx + i] = Some(median(&mut buf) as f32);
            }
        }
    }
    if tiles.iter().all(Option::is_none) {
        return vec![0.0; width * height];
    }
    // Grow known tiles into unknown ones, a ring at a time.
    while tiles.iter().any(Option::is_none) {
        let prev = tiles.clone();
        for j in 0..ty {
            for i in 0..tx {
                if prev[j * tx + i].is_some() {
                    continue;
                }
                let mut acc = (0.0, 0);
                for (dj, di) in [
                    (-1i64, 0i64),
                    (1, 0),
                    (0, -1),
                    (0, 1),
                    (-1, -1),
                    (-1, 1),
                    (1, -1),
                    (1, 1),
                ] {
                    let (nj, ni) = (j as i64 + dj, i as i64 + di);
                    if nj >= 0 && ni >= 0 && (nj as usize) < ty && (ni as usize) < tx {
                        if let Some(v) = prev[nj as usize * tx + ni as usize] {
                            acc = (acc.0 + v, acc.1 + 1);
                        }
                    }
                }
                if acc.1 > 0 {
                    tiles[j * tx + i] = Some(acc.0 / acc.1 as f32);
                }
            }
        }
    }
    let tile = |i: usize, j: usize| tiles[j.min(ty - 1) * tx + i.min(tx - 1)].unwrap_or(0.0);
    let mut out = Vec::with_capacity(width * height);
    for y in 0..height {
        let fy = ((y as f32 + 0.5) / TILE as f32 - 0.5).max(0.0);
        let (j, wy) = (fy as usize, fy.fract());
        for x in 0..width {
            let fx = ((x as f32 + 0.5) / TILE as f32 - 0.5).max(0.0);
            let (i, wx) = (fx as usize, fx.fract());
            let top = tile(i, j) * (1.0 - wx) + tile(i + 1, j) * wx;
            let bottom = tile(i, j + 1) * (1.0 - wx) + tile(i + 1, j + 1) * wx;
            out.push(top * (1.0 - wy) + bottom * wy);
        }
    }
    out
}

/// Half-side of the window a speckled hole pixel takes its returns from,
/// pixels (7×7).
const SPECKLE_RADIUS: i64 = 3;
/// A return is a speckle, an island in a hole, when at least this many of its
/// eight neighbours are holes; a return on the edge of a measured surface
/// (beside a shadow, a gap between loads) has three to five.
const SPECKLE_MIN_HOLE_NEIGHBOURS: usize = 6;
/// Speckles a hole pixel needs around it ...
const SPECKLE_MIN_RETURNS: usize = 3;
/// ... agreeing to within this share of their median depth (about 4σ of the
/// hold's sensor at 8–30 m, 3σ of the bench's at 0.7 m: a load's top and the
/// floor 1.5 m below it never agree) ...
const SPECKLE_AGREEMENT: f32 = 0.012;
/// ... this share of them ...
const SPECKLE_INLIER_SHARE: f32 = 0.8;
/// ... and lying in at least this many of the window's four quadrants.
const SPECKLE_MIN_QUADRANTS: usize = 3;

/// Fills the holes a sensor leaves between scattered returns of one surface,
/// with the median of those returns; returns how many pixels it filled.
///
/// A depth sensor loses most of its returns off polished steel seen nearly
/// head-on (a standing coil's top, a steel pipe's crown, a nut or a gear on a
/// bench) and off dark surfaces: what is left is a sprinkle of valid pixels,
/// each an island in a hole shaped like the load. With the sensor alone the
/// planner then meets the load in pieces (a coil's ring as arcs); fused, the
/// model's prediction fills it, at the prediction's height. The returns that
/// got through lie on the load's surface, so between them the surface is
/// theirs. Only islands count: the returns along a measured surface's edge
/// (beside a shadow, across a gap between two loads) would close the hole
/// over what is really there. A hole pixel is filled where islands surround
/// it and agree. The fill reads only the sensor's own returns (one pass), so
/// it never grows from what it filled.
///
/// Test splits, `quaygrasp eval --scenes 375 (bench 135) --calibration-scenes
/// 25`, hold seeds 11–16 and bench seeds 11–13, against no fill: hold depth
/// 2110 → 2116 of 2250 and rgbd 2096 → 2108 (18 steel coils fixed, 3
/// attempts lost), bench depth 351 → 358 of 405 and rgbd 359 → 361 (weights,
/// gears, nuts). A 9×9 window gave 2118, 2109, 355 and 361; returns with five
/// hole neighbours as islands, hold depth 2118. Every return as a source,
/// islands or not, closed gaps between loads: hold depth 2108, 21 lost.
pub fn fill_speckled_holes(depth: &mut [f32], width: usize, height: usize) -> usize {
    if depth.len() != width * height || width < 3 || height < 3 {
        return 0;
    }
    let source = depth.to_vec();
    let (w, h) = (width as i64, height as i64);
    // Returns most of whose neighbours are holes. A return on the image's
    // border has at most five neighbours and is never an island.
    let mut island = vec![false; width * height];
    let mut islands = 0usize;
    for y in 1..height - 1 {
        for x in 1..width - 1 {
            let k = y * width + x;
            if !valid(source[k]) {
                continue;
            }
            let holes = [
                k - width - 1,
                k - width,
                k - width + 1,
                k - 1,
                k + 1,
                k + width - 1,
                k + width,
                k + width + 1,
            ]
            .iter()
            .filter(|&&n| !valid(source[n]))
            .count();
            if holes >= SPECKLE_MIN_HOLE_NEIGHBOURS {
                island[k] = true;
                islands += 1;
            }
        }
    }
    if islands < SPECKLE_MIN_RETURNS {
        return 0;
    }
    // Islands per window, from a summed-area table: most holes (shadows,
    // occlusions) have none near them and are passed over at once.
    let stride = width + 1;
    let mut sat = vec![0u32; stride * (height + 1)];
    for y in 0..height {
        let mut row = 0u32;
        for x in 0..width {
            row += u32::from(island[y * width + x]);
            sat[(y + 1) * stride + x + 1] = sat[y * stride + x + 1] + row;
        }
    }
    let islands_in = |x0: i64, y0: i64, x1: i64, y1: i64| -> u32 {
        let (x0, y0) = (x0.max(0) as usize, y0.max(0) as usize);
        let (x1, y1) = ((x1.min(w - 1) + 1) as usize, (y1.min(h - 1) + 1) as usize);
        sat[y1 * stride + x1] + sat[y0 * stride + x0]
            - sat[y0 * stride + x1]
            - sat[y1 * stride + x0]
    };
    let r = SPECKLE_RADIUS;
    let mut near: Vec<(f32, usize)> = Vec::new();
    let mut filled = 0;
    for y in 0..h {
        for x in 0..w {
            let k = (y * w + x) as usize;
            if valid(source[k]) {
                continue;
            }
            if (islands_in(x - r, y - r, x + r, y + r) as usize) < SPECKLE_MIN_RETURNS {
                continue;
            }
            near.clear();
            for dy in -r..=r {
                for dx in -r..=r {
                    let (nx, ny) = (x + dx, y + dy);
                    if dx == 0 || dy == 0 || nx < 0 || ny < 0 || nx >= w || ny >= h {
                        continue;
                    }
                    let n = (ny * w + nx) as usize;
                    if island[n] {
                        let quadrant = usize::from(dx > 0) + 2 * usize::from(dy > 0);
                        near.push((source[n], quadrant));
                    }
                }
            }
            if near.len() < SPECKLE_MIN_RETURNS {
                continue;
            }
            let mid = near.len() / 2;
            let m = near
                .select_nth_unstable_by(mid, |a, b| a.0.total_cmp(&b.0))
                .1
                 .0;
            let tol = SPECKLE_AGREEMENT * m;
            let mut quadrants = [false; 4];
            let mut inliers = 0;
            for &(z, q) in &near {
                if (z - m).abs() <= tol {
                    inliers += 1;
                    quadrants[q] = true;
                }
            }
            let surrounded = quadrants.iter().filter(|&&q| q).count() >= SPECKLE_MIN_QUADRANTS;
            if surrounded && inliers as f32 >= SPECKLE_INLIER_SHARE * near.len() as f32 {
                depth[k] = m;
                filled += 1;
            }
        }
    }
    filled
}

/// Sensor where valid; in the holes, the prediction aligned to the sensor
/// globally (scale/shift), then locally (per-tile bias from the sensor
/// around), unless it misfits the sensor by more than [`MAX_FILL_RESIDUAL`].
pub fn fuse(sensor: &[f32], predicted: &[f32], width: u32, height: u32) -> Fused {
    let alignment = fit_scale_shift(sensor, predicted);
    if !alignment.fills_holes() {
        return Fused {
            depth: sensor
                .iter()
                .map(|&s| if valid(s) { s } else { 0.0 })
                .collect(),
            measured: sensor.iter().map(|&s| valid(s)).collect(),
            alignment,
        };
    }
    let (a, b) = (alignment.scale as f32, alignment.shift as f32);
    let aligned: Vec<f32> = predicted
        .iter()
        .map(|&p| if valid(p) { (a * p + b).max(0.0) } else { 0.0 })
        .collect();
    let (w, h) = (width as usize, height as usize);
    let offsets = if sensor.len() == w * h && aligned.len() == w * h {
        local_offsets(sensor, &aligned, w, h)
    } else {
        vec![0.0; sensor.len()]
    };
    let mut measured = Vec::with_capacity(sensor.len());
    let mut depth: Vec<f32> = sensor
        .iter()
        .zip(&aligned)
        .zip(&offsets)
        .map(|((&s, &p), &off)| {
            let ok = valid(s);
            measured.push(ok);
            if ok {
                s
            } else if p > 0.0 {
                (p + off).max(0.0)
            } else {
                0.0
            }
        })
        .collect();
    if sensor.len() == w * h {
        clamp_small_holes(&mut depth, sensor, w, h);
    }
    Fused {
        depth,
        measured,
        alignment,
    }
}

/// Holes of at most this many pixels are filled within the depth range of
/// the sensor around them: fewer than a small load covers at hold range (a
/// sack at 20 m is ~130 pixels at 320×240). The hold eval's gaps between
/// pipes are under 30; results were the same for limits of 30 to 200.
const SMALL_HOLE_PIXELS: usize = 64;

/// A small hole (glints, dark specks, the gaps between pipes) lies on or
/// between the surfaces measured around it: its filled depth is clamped to
/// the border's range (the border's own noise is slack enough; a 1 % slack
/// kept spikes 0.2 m tall at 24 m). The prediction, blurred across such edges, otherwise
/// puts spikes in the gaps, which stand out above the loads as objects of
/// their own. Large holes (a whole dark load) keep the prediction: nothing
/// else says the load is there.
fn clamp_small_holes(depth: &mut [f32], sensor: &[f32], w: usize, h: usize) {
    let holes: Vec<bool> = sensor.iter().map(|&s| !valid(s)).collect();
    for hole in super::components4(&holes, w, h) {
        if hole.len() > SMALL_HOLE_PIXELS {
            continue;
        }
        let (mut lo, mut hi) = (f32::MAX, f32::MIN);
        for &k in &hole {
            for q in super::neighbours4(k, w, h).filter(|&q| valid(sensor[q])) {
                lo = lo.min(sensor[q]);
                hi = hi.max(sensor[q]);
            }
        }
        if lo > hi {
            continue;
        }
        for &k in &hole {
            if depth[k] > 0.0 {
                depth[k] = depth[k].clamp(lo, hi);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// A 60×40 view of a floor at 20 m with a load's top at 18.5 m in
    /// columns 20..40, rows 10..30, whose returns survive with `survive`.
    fn speckled_view(rng: &mut Rng, survive: f64) -> Vec<f32> {
        (0..60 * 40)
            .map(|k| {
                let (x, y) = (k % 60, k / 60);
                let on_load = (20..40).contains(&x) && (10..30).contains(&y);
                if !on_load {
                    (20.0 + 0.05 * rng.normal()) as f32
                } else if rng.chance(survive) {
                    (18.5 + 0.05 * rng.normal()) as f32
                } else {
                    0.0
                }
            })
            .collect()
    }

    #[test]
    fn a_speckled_load_is_filled_from_its_own_returns() {
        let mut rng = Rng::new(7);
        let sensor = speckled_view(&mut rng, 0.2);
        let mut depth = sensor.clone();
        let filled = fill_speckled_holes(&mut depth, 60, 40);
        let holes = sensor.iter().filter(|&&z| z == 0.0).count();
        assert!(filled > 0);
        // Everything filled lies on the load's top, never on the floor.
        for k in 0..depth.len() {
            if sensor[k] == 0.0 && depth[k] > 0.0 {
                assert!((depth[k] - 18.5).abs() < 0.2, "{} at {k}", depth[k]);
            }
        }
        // The load's inside (two pixels in from its edges) goes from a fifth
        // known to most of it (88 % here).
        let inner: Vec<usize> = (0..depth.len())
            .filter(|&k| (22..38).contains(&(k % 60)) && (12..28).contains(&(k / 60)))
            .collect();
        let known = |d: &[f32]| inner.iter().filter(|&&k| d[k] > 0.0).count() as f64;
        let n = inner.len() as f64;
        assert!(known(&sensor) <= 0.3 * n, "{} of {n}", known(&sensor));
        assert!(known(&depth) >= 0.8 * n, "{} of {n}", known(&depth));
        assert!(filled <= holes);
    }

    #[test]
    fn a_gap_or_a_shadow_beside_measured_surfaces_stays_a_hole() {
        // Two loads' tops at one depth with a gap 3 pixels wide between
        // them, and a shadow 6 pixels wide beside the second: every return
        // lies on a surface's edge, none is an island.
        let (w, h) = (60, 30);
        let mut sensor: Vec<f32> = (0..w * h)
            .map(|k| match k % w {
                20..=22 | 40..=45 => 0.0,
                _ => 18.5,
            })
            .collect();
        // Random single dropouts stay single: their neighbours are measured.
        sensor[5 * w + 10] = 0.0;
        let mut depth = sensor.clone();
        assert_eq!(fill_speckled_holes(&mut depth, w, h), 0);
        assert_eq!(depth, sensor);
    }

    #[test]
    fn speckles_of_two_surfaces_fill_neither_where_they_meet() {
        // Sparse returns of a load's top (18.5 m) left of column 30 and of
        // the dark floor (20 m) right of it: holes near the boundary see
        // islands of both and disagree, and are left.
        let mut rng = Rng::new(3);
        let (w, h) = (60, 40);
        let sensor: Vec<f32> = (0..w * h)
            .map(|k| {
                if !rng.chance(0.2) {
                    0.0
                } else if k % w < 30 {
                    18.5
                } else {
                    20.0
                }
            })
            .collect();
        let mut depth = sensor.clone();
        fill_speckled_holes(&mut depth, w, h);
        for k in 0..depth.len() {
            if sensor[k] == 0.0 && depth[k] > 0.0 {
                let expected = if k % w < 30 { 18.5 } else { 20.0 };
                assert_eq!(depth[k], expected, "at column {}", k % w);
            }
        }
    }

    #[test]
    fn recovers_scale_and_shift_despite_outliers() {
        let mut rng = Rng::new(1);
        let n = 20_000;
        let predicted: Vec<f32> = (0..n).map(|_| rng.range(5.0, 20.0) as f32).collect();
        let sensor: Vec<f32> = predicted
            .iter()
            .map(|&p| {
                if rng.chance(0.2) {
                    0.0 // holes
                } else if rng.chance(0.1) {
                    rng.range(1.0, 40.0) as f32 // flying pixels and junk
                } else {
                    (1.08 * p as f64 - 0.4 + 0.02 * rng.normal()) as f32
                }
            })
            .collect();
        let f = fuse(&sensor, &predicted, 200, 100);
        assert!(
            (f.alignment.scale - 1.08).abs() < 0.005,
            "{:?}",
            f.alignment
        );
        assert!((f.alignment.shift + 0.4).abs() < 0.05, "{:?}", f.alignment);
        for i in 0..n {
            if sensor[i] > 0.0 {
                assert!(f.measured[i] && f.depth[i] == sensor[i]);
            } else {
                assert!(!f.measured[i]);
                // The aligned prediction, or, in a small hole, within the
                // sensor's depths around it (this noise image's prediction
                // jumps between every pair of pixels; its holes join into
                // specks a few pixels across).
                let aligned = (f.depth[i] as f64 - (1.08 * predicted[i] as f64 - 0.4)).abs() < 0.06;
                let (x, y) = ((i % 200) as i64, (i / 200) as i64);
                let (mut lo, mut hi) = (f32::MAX, f32::MIN);
                for dy in -4..=4i64 {
                    for dx in -4..=4i64 {
                        let (u, v) = (x + dx, y + dy);
                        if (0..200).contains(&u) && (0..100).contains(&v) {
                            let z = sensor[(v * 200 + u) as usize];
                            if z > 0.0 {
                                lo = lo.min(z);
                                hi = hi.max(z);
                            }
                        }
                    }
                }
                assert!(
                    aligned || (lo..=hi).contains(&f.depth[i]),
                    "{} at {i}",
                    f.depth[i]
                );
            }
        }
    }

    #[test]
    fn a_regional_bias_is_corrected_from_the_sensor_around_a_hole() {
        // The model is 2 m too far on the left half; the sensor has a hole there.
        let (w, h) = (64usize, 32usize);
        let truth: Vec<f32> = (0..w * h).map(|k| 10.0 + (k % w) as f32 * 0.01).collect();
        let predicted: Vec<f32> = (0..w * h)
            .map(|k| truth[k] + if k % w < w / 2 { 2.0 } else { 0.0 })
            .collect();
        let sensor: Vec<f32> = (0..w * h)
            .map(|k| {
                let (x, y) = (k % w, k / w);
                if (10..14).contains(&x) && (10..20).contains(&y) {
                    0.0
                } else {
                    truth[k]
                }
            })
            .collect();
        let f = fuse(&sensor, &predicted, w as u32, h as u32);
        let hole = 15 * w + 12;
        assert!(!f.measured[hole]);
        assert!(
            (f.depth[hole] - truth[hole]).abs() < 0.2,
            "{} vs {}",
            f.depth[hole],
            truth[hole]
        );
    }

    /// A prediction of another scene (a floor sloping across the columns,
    /// where the sensor sees one sloping down the rows) cannot be aligned to
    /// it; its holes stay unknown. An agreeing prediction fills them.
    #[test]
    fn a_prediction_that_misfits_the_sensor_fills_no_holes() {
        let (w, h) = (64usize, 48usize);
        let floor = |k: usize| 2.0 + 0.02 * (k / w) as f32;
        let mut sensor: Vec<f32> = (0..w * h).map(floor).collect();
        for y in 10..20 {
            for x in 40..50 {
                sensor[y * w + x] = 0.0;
            }
        }
        let elsewhere: Vec<f32> = (0..w * h).map(|k| 2.0 + 0.02 * (k % w) as f32).collect();
        let f = fuse(&sensor, &elsewhere, w as u32, h as u32);
        assert!(
            f.alignment.residual > MAX_FILL_RESIDUAL,
            "{:?}",
            f.alignment
        );
        assert!(!f.filled());
        for ((&s, &z), &m) in sensor.iter().zip(&f.depth).zip(&f.measured) {
            assert_eq!(m, s > 0.0);
            assert_eq!(z, s);
        }
        let agreeing: Vec<f32> = (0..w * h).map(floor).collect();
        let f = fuse(&sensor, &agreeing, w as u32, h as u32);
        assert!(
            f.filled() && f.alignment.residual < 1e-3,
            "{:?}",
            f.alignment
        );
        let hole = 15 * w + 45;
        assert!(
            (f.depth[hole] - floor(hole)).abs() < 1e-3,
            "{}",
            f.depth[hole]
        );
    }

    #[test]
    fn too_few_pairs_keeps_the_prediction() {
        let f = fuse(&[0.0; 100], &[3.0; 100], 10, 10);
        assert_eq!(f.alignment.scale, 1.0);
        assert!(f.depth.iter().all(|&z| z == 3.0));
        assert!(f.measured.iter().all(|&m| !m));
    }

    /// A small hole between two measured surfaces (a gap between pipes) is
    /// filled within their depths, whatever the prediction says; a large
    /// hole (a whole dark load) keeps the prediction.
    #[test]
    fn small_holes_stay_within_their_border_and_large_ones_keep_the_prediction() {
        let (w, h) = (64usize, 48usize);
        // Floor at 20 m, a load's top at 19 m on the right half.
        let truth = |x: usize| if x >= 32 { 19.0f32 } else { 20.0 };
        let mut sensor: Vec<f32> = (0..w * h).map(|k| truth(k % w)).collect();
        // The prediction agrees except in a spike 1.5 m proud at the edge.
        let mut predicted = sensor.clone();
        let block = |xs: std::ops::Range<usize>, ys: std::ops::Range<usize>| -> Vec<usize> {
            ys.flat_map(|y| xs.clone().map(move |x| y * w + x))
                .collect()
        };
        let small = block(30..34, 20..24);
        for &k in &small {
            sensor[k] = 0.0;
            predicted[k] = 17.5;
        }
        // A 12 × 12 hole over the floor, where the prediction sees a load 1 m up.
        let large = block(4..16, 30..42);
        for &k in &large {
            sensor[k] = 0.0;
            predicted[k] = 19.0;
        }
        let f = fuse(&sensor, &predicted, w as u32, h as u32);
        for &k in &small {
            assert!((19.0..=20.0).contains(&f.depth[k]), "{} at {k}", f.depth[k]);
        }
        for &k in &large {
            assert!((f.depth[k] - 19.0).abs() < 0.05, "{} at {k}", f.depth[k]);
        }
    }
}

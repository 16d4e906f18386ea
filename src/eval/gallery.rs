//! Pictures of an evaluation: the failure gallery (the grasp drawn on the RGB
//! and on the depth it was planned from) and the reliability diagram.

use image::{Rgb, RgbImage};
use nalgebra::Point3;

use super::calibrate::Bin;
use crate::camera::CameraModel;
use crate::grasp::Grasp;

/// Colour of each failed rule's stripe along a tile's top edge (see failures.json).
pub fn rule_colour(rule: &str) -> Rgb<u8> {
    match rule {
        "no_grasp" => Rgb([40, 40, 40]),
        "no_object" => Rgb([230, 30, 30]),
        "axis" => Rgb([250, 150, 0]),
        "width" => Rgb([240, 230, 0]),
        "stable" => Rgb([0, 200, 80]),
        "depth" => Rgb([0, 200, 230]),
        "collision" => Rgb([40, 80, 250]),
        "outside_hatch" => Rgb([170, 60, 230]),
        "bite" => Rgb([140, 90, 40]),
        "carries_load" => Rgb([255, 255, 255]),
        _ => Rgb([250, 90, 200]),
    }
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

/// A line, two pixels thick.
pub fn line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), c: Rgb<u8>) {
    let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).clamp(1, 4000);
    for k in 0..=n {
        let t = k as f64 / n as f64;
        let (x, y) = (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
        for (dx, dy) in [(0, 0), (1, 0), (0, 1)] {
            put(img, x.round() as i64 + dx, y.round() as i64 + dy, c);
        }
    }
}

/// Depth as grey levels, near bright, over the frame's own range.
pub fn depth_image(width: u32, height: u32, depth: &[f32]) -> RgbImage {
    let valid = depth.iter().copied().filter(|z| *z > 0.0 && z.is_finite());
    let (lo, hi) = valid.fold((f32::MAX, 0.0f32), |(l, h), z| (l.min(z), h.max(z)));
    RgbImage::from_fn(width, height, |u, v| {
        let z = depth[(v * width + u) as usize];
        if z.is_nan() || z <= 0.0 {
            return Rgb([120, 0, 0]);
        }
        let g = 255.0 * (1.0 - (z - lo) / (hi - lo).max(1e-6));
        let g = (30.0 + 0.85 * g) as u8;
        Rgb([g, g, g])
    })
}

/// Draws a grasp: both jaws' outlines at the fingertips (red) and the centre (green).
pub fn draw_grasp(img: &mut RgbImage, camera: &CameraModel, g: &Grasp, jaw: (f64, f64)) {
    let (thickness, jaw_width) = jaw;
    let a = [g.closing_axis[0], g.closing_axis[1]];
    let n = (a[0] * a[0] + a[1] * a[1]).sqrt().max(1e-9);
    let a = [a[0] / n, a[1] / n];
    let p = [-a[1], a[0]];
    let z = g.position[2] - g.features.grip_depth / 2.0;
    let half = g.width / 2.0 + g.features.opening_margin.max(0.0);
    let sx = |(u, v, _): (f64, f64, f64)| (u, v);
    for sign in [-1.0, 1.0] {
        let corner = |s: f64, t: f64| {
            let w = Point3::new(
                g.position[0] + sign * a[0] * s + p[0] * t,
                g.position[1] + sign * a[1] * s + p[1] * t,
                z,
            );
            camera.world_to_pixel(&w).map(sx)
        };
        let c = [
            corner(half, -jaw_width / 2.0),
            corner(half + thickness, -jaw_width / 2.0),
            corner(half + thickness, jaw_width / 2.0),
            corner(half, jaw_width / 2.0),
        ];
        for k in 0..4 {
            if let (Some(x), Some(y)) = (c[k], c[(k + 1) % 4]) {
                line(img, x, y, Rgb([255, 30, 30]));
            }
        }
    }
    if let Some((u, v, _)) = camera.world_to_pixel(&Point3::from(g.position)) {
        line(img, (u - 5.0, v), (u + 5.0, v), Rgb([30, 255, 30]));
        line(img, (u, v - 5.0), (u, v + 5.0), Rgb([30, 255, 30]));
    }
}

/// Marks a tile's top edge with one stripe per failed rule.
pub fn stripe(img: &mut RgbImage, rules: &[&str]) {
    let w = img.width();
    for (k, r) in rules.iter().enumerate() {
        let c = rule_colour(r);
        let (x0, x1) = (
            w * k as u32 / rules.len() as u32,
            w * (k as u32 + 1) / rules.len() as u32,
        );
        for y in 0..6 {
            for x in x0..x1 {
                img.put_pixel(x, y, c);
            }
        }
    }
}

/// Tiles of equal size in rows of `columns`, 4 px apart on black.
pub fn grid(tiles: &[RgbImage], columns: usize) -> RgbImage {
    let (tw, th) = tiles
        .first()
        .map(|t| (t.width(), t.height()))
        .unwrap_or((1, 1));
    let rows = tiles.len().div_ceil(columns).max(1);
    let gap = 4;
    let mut out = RgbImage::new(
        columns as u32 * (tw + gap) - gap,
        rows as u32 * (th + gap) - gap,
    );
    for (k, t) in tiles.iter().enumerate() {
        let (c, r) = ((k % columns) as u32, (k / columns) as u32);
        image::imageops::overlay(
            &mut out,
            t,
            (c * (tw + gap)) as i64,
            (r * (th + gap)) as i64,
        );
    }
    out
}

/// The reliability diagram: per bin, accuracy (blue bar) against the diagonal
/// (grey), with the bin's mean confidence as a red tick; bar width grows with
/// the bin's share of samples. 400 × 400 px, confidence on x, accuracy on y.
pub fn reliability_diagram(bins: &[Bin]) -> RgbImage {
    let size = 400u32;
    let margin = 20.0;
    let span = size as f64 - 2.0 * margin;
    let mut img = RgbImage::from_pixel(size, size, Rgb([255, 255, 255]));
    let to_px = |x: f64, y: f64| (margin + x * span, size as f64 - margin - y * span);
    let total: usize = bins.iter().map(|b| b.count).sum();
    for b in bins.iter().filter(|b| b.count > 0) {
        let share = b.count as f64 / total.max(1) as f64;
        let w = (b.hi - b.lo) * (0.3 + 0.7 * share.sqrt());
        let mid = (b.lo + b.hi) / 2.0;
        let (x0, y0) = to_px(mid - w / 2.0, 0.0);
        let (x1, y1) = to_px(mid + w / 2.0, b.accuracy);
        for x in x0.round() as i64..x1.round() as i64 {
            for y in y1.round() as i64..y0.round() as i64 {
                put(&mut img, x, y, Rgb([70, 110, 220]));
            }
        }
        let (cx, cy) = to_px(b.confidence, b.confidence);
        line(&mut img, (cx - 6.0, cy), (cx + 6.0, cy), Rgb([220, 30, 30]));
    }
    line(
        &mut img,
        to_px(0.0, 0.0),
        to_px(1.0, 1.0),
        Rgb([150, 150, 150]),
    );
    line(&mut img, to_px(0.0, 0.0), to_px(1.0, 0.0), Rgb([0, 0, 0]));
    line(&mut img, to_px(0.0, 0.0), to_px(0.0, 1.0), Rgb([0, 0, 0]));
    for k in 0..=10 {
        let t = k as f64 / 10.0;
        let (x, y) = to_px(t, 0.0);
        line(&mut img, (x, y), (x, y + 5.0), Rgb([0, 0, 0]));
        let (x, y) = to_px(0.0, t);
        line(&mut img, (x - 5.0, y), (x, y), Rgb([0, 0, 0]));
    }
    img
}

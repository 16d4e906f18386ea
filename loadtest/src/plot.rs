//! Latency against throughput as a PNG, drawn pixel by pixel with `image` (no
//! plotting or font crate): p50 as filled dots on a solid line, p99 as squares on
//! a thin line, one colour per series, raw-runtime ceilings as dashed verticals.

use crate::report::RunResult;
use anyhow::{Context, Result};
use image::{Rgb, RgbImage};
use std::path::Path;

const W: u32 = 960;
const H: u32 = 600;
const LEFT: i32 = 84;
const RIGHT: i32 = 24;
const TOP: i32 = 56;
const BOTTOM: i32 = 64;
const PALETTE: [[u8; 3]; 6] = [
    [31, 119, 180],
    [214, 39, 40],
    [44, 160, 44],
    [148, 103, 189],
    [255, 127, 14],
    [23, 190, 207],
];
const INK: Rgb<u8> = Rgb([30, 30, 30]);
const GRID: Rgb<u8> = Rgb([225, 225, 225]);

/// A 5×7 bitmap font: each glyph is 7 rows of 5 bits, the most significant bit leftmost.
fn glyph(c: char) -> [u8; 7] {
    match c.to_ascii_uppercase() {
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        'A' => [0x0E, 0x11, 0x11, 0x11, 0x1F, 0x11, 0x11],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C],
        ',' => [0x00, 0x00, 0x00, 0x00, 0x0C, 0x04, 0x08],
        '-' => [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00],
        '+' => [0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00],
        '/' => [0x00, 0x01, 0x02, 0x04, 0x08, 0x10, 0x00],
        '(' => [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02],
        ')' => [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08],
        '%' => [0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03],
        ':' => [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00],
        '_' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F],
        '=' => [0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00],
        '<' => [0x02, 0x04, 0x08, 0x10, 0x08, 0x04, 0x02],
        '>' => [0x08, 0x04, 0x02, 0x01, 0x02, 0x04, 0x08],
        _ => [0; 7],
    }
}

/// Pixel width of `text` at `scale`.
fn text_width(text: &str, scale: i32) -> i32 {
    text.chars().count() as i32 * 6 * scale
}

struct Canvas {
    img: RgbImage,
}

impl Canvas {
    fn put(&mut self, x: i32, y: i32, c: Rgb<u8>) {
        if x >= 0 && y >= 0 && (x as u32) < W && (y as u32) < H {
            self.img.put_pixel(x as u32, y as u32, c);
        }
    }

    fn rect(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, c: Rgb<u8>) {
        for y in y0..=y1 {
            for x in x0..=x1 {
                self.put(x, y, c);
            }
        }
    }

    /// A line `thick` pixels wide; every `dash` pixels on and off when dash > 0.
    fn line(
        &mut self,
        (x0, y0): (i32, i32),
        (x1, y1): (i32, i32),
        c: Rgb<u8>,
        thick: i32,
        dash: i32,
    ) {
        let steps = (x1 - x0).abs().max((y1 - y0).abs()).max(1);
        for i in 0..=steps {
            if dash > 0 && (i / dash) % 2 == 1 {
                continue;
            }
            let x = x0 + (x1 - x0) * i / steps;
            let y = y0 + (y1 - y0) * i / steps;
            let r = thick / 2;
            self.rect(x - r, y - r, x - r + thick - 1, y - r + thick - 1, c);
        }
    }

    fn text(&mut self, x: i32, y: i32, text: &str, scale: i32, c: Rgb<u8>) {
        for (i, ch) in text.chars().enumerate() {
            let rows = glyph(ch);
            let gx = x + i as i32 * 6 * scale;
            for (ry, bits) in rows.iter().enumerate() {
                for rx in 0..5 {
                    if bits & (0x10 >> rx) != 0 {
                        let px = gx + rx * scale;
                        let py = y + ry as i32 * scale;
                        self.rect(px, py, px + scale - 1, py + scale - 1, c);
                    }
                }
            }
        }
    }

    fn dot(&mut self, x: i32, y: i32, r: i32, c: Rgb<u8>) {
        for dy in -r..=r {
            for dx in -r..=r {
                if dx * dx + dy * dy <= r * r {
                    self.put(x + dx, y + dy, c);
                }
            }
        }
    }

    fn square(&mut self, x: i32, y: i32, r: i32, c: Rgb<u8>) {
        for d in -r..=r {
            for (px, py) in [
                (x + d, y - r),
                (x + d, y + r),
                (x - r, y + d),
                (x + r, y + d),
            ] {
                self.put(px, py, c);
                self.put(px, py + if py < y { 1 } else { -1 }, c);
            }
        }
    }
}

/// A "nice" tick step (1, 2 or 5 × 10^k) giving about `target` ticks over `span`.
pub fn tick_step(span: f64, target: f64) -> f64 {
    let raw = (span / target).max(1e-9);
    let mag = 10f64.powf(raw.log10().floor());
    let m = raw / mag;
    let nice = if m <= 1.0 {
        1.0
    } else if m <= 2.0 {
        2.0
    } else if m <= 5.0 {
        5.0
    } else {
        10.0
    };
    nice * mag
}

fn fmt_tick(v: f64, step: f64) -> String {
    if step >= 1.0 {
        format!("{v:.0}")
    } else if step >= 0.1 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// A series: a name and its runs (raw runs become ceilings, the rest points).
pub type Series = (String, Vec<RunResult>);

/// Draws every series into a PNG at `path`.
pub fn draw(series: &[Series], title: &str, path: &Path) -> Result<()> {
    let img = render(series, title);
    img.save_with_format(path, image::ImageFormat::Png)
        .with_context(|| format!("cannot write --plot {}", path.display()))
}

/// The plot as an image.
pub fn render(series: &[Series], title: &str) -> RgbImage {
    let mut c = Canvas {
        img: RgbImage::from_pixel(W, H, Rgb([255, 255, 255])),
    };
    let all = series.iter().flat_map(|(_, runs)| runs.iter());
    let max_x = all
        .clone()
        .map(|r| r.throughput_rps)
        .fold(0.0f64, f64::max)
        .max(1.0)
        * 1.1;
    let max_y = all
        .filter(|r| r.target != "raw")
        .map(|r| r.latency_ms.p99)
        .fold(0.0f64, f64::max)
        .max(1.0)
        * 1.1;
    let (x0, y0, x1, y1) = (LEFT, TOP, W as i32 - RIGHT, H as i32 - BOTTOM);
    let px = |v: f64| x0 + ((v / max_x) * f64::from(x1 - x0)).round() as i32;
    let py = |v: f64| y1 - ((v / max_y) * f64::from(y1 - y0)).round() as i32;

    // Grid, ticks and labels.
    let xs = tick_step(max_x, 8.0);
    let ys = tick_step(max_y, 6.0);
    let mut v = 0.0;
    while v <= max_x + 1e-9 {
        let x = px(v);
        c.line((x, y0), (x, y1), GRID, 1, 0);
        let label = fmt_tick(v, xs);
        c.text(x - text_width(&label, 1) / 2, y1 + 8, &label, 1, INK);
        v += xs;
    }
    let mut v = 0.0;
    while v <= max_y + 1e-9 {
        let y = py(v);
        c.line((x0, y), (x1, y), GRID, 1, 0);
        let label = fmt_tick(v, ys);
        c.text(x0 - 8 - text_width(&label, 1), y - 3, &label, 1, INK);
        v += ys;
    }
    c.line((x0, y0), (x0, y1), INK, 2, 0);
    c.line((x0, y1), (x1, y1), INK, 2, 0);
    let xlabel = "THROUGHPUT (FRAMES/S)";
    c.text(
        (x0 + x1) / 2 - text_width(xlabel, 2) / 2,
        y1 + 28,
        xlabel,
        2,
        INK,
    );
    c.text(8, y0 - 22, "LATENCY (MS)", 2, INK);
    c.text((x0 + x1) / 2 - text_width(title, 2) / 2, 10, title, 2, INK);

    // Series.
    let mut legend_y = y0 + 6;
    for (i, (name, runs)) in series.iter().enumerate() {
        let col = Rgb(PALETTE[i % PALETTE.len()]);
        let light = Rgb(PALETTE[i % PALETTE.len()].map(|v| v / 2 + 110));
        let mut pts: Vec<&RunResult> = runs.iter().filter(|r| r.target != "raw").collect();
        pts.sort_by(|a, b| a.throughput_rps.total_cmp(&b.throughput_rps));
        for w in pts.windows(2) {
            let (a, b) = (w[0], w[1]);
            c.line(
                (px(a.throughput_rps), py(a.latency_ms.p99)),
                (px(b.throughput_rps), py(b.latency_ms.p99)),
                light,
                1,
                0,
            );
            c.line(
                (px(a.throughput_rps), py(a.latency_ms.p50)),
                (px(b.throughput_rps), py(b.latency_ms.p50)),
                col,
                2,
                0,
            );
        }
        for r in &pts {
            c.square(px(r.throughput_rps), py(r.latency_ms.p99), 4, col);
            c.dot(px(r.throughput_rps), py(r.latency_ms.p50), 4, col);
        }
        for (k, r) in runs.iter().filter(|r| r.target == "raw").enumerate() {
            let x = px(r.throughput_rps);
            c.line((x, y0), (x, y1), col, 2, 6);
            // Labels stacked up from the x axis, one row per ceiling, left of its line.
            let label = format!("RAW B={} {:.1}", r.batch.unwrap_or(0), r.throughput_rps);
            let (tx, ty) = (x - text_width(&label, 1) - 4, y1 - 14 - 12 * (k + i) as i32);
            c.rect(tx - 2, ty - 2, x - 3, ty + 8, Rgb([255, 255, 255]));
            c.text(tx, ty, &label, 1, col);
        }
        // Legend, top right.
        let lx = x1 - 300;
        let entry = if pts.is_empty() {
            format!("{name} (RAW CEILING, DASHED)")
        } else {
            format!("{name}: DOT P50, SQUARE P99")
        };
        c.dot(lx, legend_y + 3, 4, col);
        c.square(lx + 12, legend_y + 3, 4, col);
        c.text(lx + 24, legend_y, &entry, 1, INK);
        legend_y += 14;
    }
    c.img
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::tests::run;

    #[test]
    fn ticks_are_one_two_five() {
        assert_eq!(tick_step(100.0, 5.0), 20.0);
        assert_eq!(tick_step(7.0, 6.0), 2.0);
        assert_eq!(tick_step(0.9, 5.0), 0.2);
        assert_eq!(tick_step(330.0, 8.0), 50.0);
    }

    #[test]
    fn the_plot_puts_points_where_the_numbers_say() {
        let grpc = vec![
            run("grpc", "grpc", 20.0, 30.0, 50.0),
            run("grpc", "grpc", 60.0, 40.0, 90.0),
        ];
        let mut raw = run("raw", "raw", 70.0, 50.0, 50.0);
        raw.batch = Some(4);
        let img = render(&[("grpc".into(), grpc), ("raw".into(), vec![raw])], "TEST");
        assert_eq!(img.dimensions(), (W, H));
        // The axes' ranges: x to 70·1.1 = 77 frames/s, y to 90·1.1 = 99 ms.
        let (x0, y0, x1, y1) = (LEFT, TOP, W as i32 - RIGHT, H as i32 - BOTTOM);
        let px = |v: f64| x0 + ((v / 77.0) * f64::from(x1 - x0)).round() as i32;
        let py = |v: f64| y1 - ((v / 99.0) * f64::from(y1 - y0)).round() as i32;
        let blue = Rgb(PALETTE[0]);
        let red = Rgb(PALETTE[1]);
        assert_eq!(
            *img.get_pixel(px(20.0) as u32, py(30.0) as u32),
            blue,
            "p50 dot"
        );
        assert_eq!(
            *img.get_pixel(px(60.0) as u32, py(40.0) as u32),
            blue,
            "p50 dot"
        );
        assert_eq!(
            *img.get_pixel(px(60.0) as u32 + 4, py(90.0) as u32),
            blue,
            "p99 square's side"
        );
        let column = (y0..y1)
            .filter(|&y| *img.get_pixel(px(70.0) as u32, y as u32) == red)
            .count();
        assert!(column > 100, "a dashed raw ceiling line, {column} pixels");
        // Something was written as text at the top.
        assert!((0..40).any(|y| (0..W).any(|x| *img.get_pixel(x, y) == INK)));
        let path = std::env::temp_dir().join(format!("loadtest-plot-{}.png", std::process::id()));
        draw(
            &[("x".into(), vec![run("x", "http", 5.0, 1.0, 2.0)])],
            "T",
            &path,
        )
        .unwrap();
        let back = image::open(&path).unwrap();
        assert_eq!((back.width(), back.height()), (W, H));
        std::fs::remove_file(&path).unwrap();
    }
}

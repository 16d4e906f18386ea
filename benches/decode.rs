//! Request-image decoding and model preprocessing at 320×240 and 640×480:
//! `frame::decode_rgb` (JPEG q90, PNG, raw RGB8), `depth::preprocess` (resize to the
//! model's 320×240 with the triangle filter, normalise to NCHW f32, plane prior), and
//! both together, which is what a request costs before it queues. The target for a
//! 640×480 JPEG is ≤ 4 ms decode + resize on one core.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use quaygrasp::depth::{self, Frame};
use quaygrasp::frame::{decode_rgb, DecodeLimits, EncodedImage};
use quaygrasp::sim::{self, Scenario, SceneSpec};
use std::io::Cursor;

/// One simulated frame and its encodings, made once outside the timed loops.
struct Input {
    /// The simulated scene (camera and floor for the prior).
    frame: sim::Frame,
    /// The RGB as an image.
    rgb: image::RgbImage,
    /// JPEG, quality 90, as the load test sends.
    jpeg: EncodedImage,
    /// Lossless PNG.
    png: EncodedImage,
    /// Raw RGB8, tightly packed.
    raw: EncodedImage,
}

fn input(w: u32, h: u32) -> Input {
    let frame = sim::simulate(Scenario::Hold, 2024, 12, w, h, &SceneSpec::default());
    let rgb = image::RgbImage::from_raw(w, h, frame.images.rgb.clone()).expect("sized");
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 90)
        .encode_image(&rgb)
        .expect("jpeg");
    let mut png = Vec::new();
    rgb.write_to(&mut Cursor::new(&mut png), image::ImageFormat::Png)
        .expect("png");
    let enc = |encoding: &str, data: Vec<u8>, width: u32, height: u32| EncodedImage {
        encoding: encoding.into(),
        data,
        width,
        height,
        stride: 0,
    };
    Input {
        jpeg: enc("jpeg", jpeg, 0, 0),
        png: enc("png", png, 0, 0),
        raw: enc("rgb8", rgb.as_raw().clone(), w, h),
        rgb,
        frame,
    }
}

fn floor(f: &sim::Frame) -> f64 {
    f.scene.structure.as_ref().map_or(0.0, |s| s.floor_z)
}

fn bench_decode(c: &mut Criterion) {
    let limits = DecodeLimits::default();
    let mut g = c.benchmark_group("decode");
    g.sample_size(40);
    for (w, h) in [(320, 240), (640, 480)] {
        let inp = input(w, h);
        for (name, img) in [("jpeg", &inp.jpeg), ("png", &inp.png), ("rgb8", &inp.raw)] {
            g.bench_function(format!("{name}_{w}x{h}"), |b| {
                b.iter(|| decode_rgb(black_box(img), &limits).expect("decodes"))
            });
        }
        g.bench_function(format!("resize_only_{w}x{h}_to_320x240"), |b| {
            b.iter(|| {
                image::imageops::resize(
                    black_box(&inp.rgb),
                    320,
                    240,
                    image::imageops::FilterType::Triangle,
                )
            })
        });
        g.bench_function(format!("preprocess_{w}x{h}"), |b| {
            b.iter(|| {
                let f = Frame::new(
                    black_box(&inp.rgb),
                    &inp.frame.scene.camera,
                    floor(&inp.frame),
                )
                .expect("frame");
                depth::preprocess(&[f], (320, 240)).expect("preprocess")
            })
        });
        g.bench_function(format!("jpeg_decode_preprocess_{w}x{h}"), |b| {
            b.iter(|| {
                let rgb = decode_rgb(black_box(&inp.jpeg), &limits).expect("decodes");
                let f =
                    Frame::new(&rgb, &inp.frame.scene.camera, floor(&inp.frame)).expect("frame");
                depth::preprocess(&[f], (320, 240)).expect("preprocess")
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench_decode);
criterion_main!(benches);

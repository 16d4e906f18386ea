//! `quaygrasp prior`: the depth model's prior input for every frame of a simulator
//! output, as one `.npy` array. Training reads it, so the network learns from exactly
//! the prior the service computes.

use crate::depth::preprocess::fill_plane_prior;
use crate::depth::StructurePrior;
use crate::grasp::Workspace;
use crate::sim::scene::Scene;
use anyhow::{Context, Result};
use clap::Args;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct PriorArgs {
    /// A `quaygrasp sim` output directory (frames in DIR/000000, DIR/000001, …).
    #[arg(long)]
    frames: PathBuf,
    /// Output: float32 [N, H, W] in .npy format, frames in directory-name order.
    #[arg(long)]
    out: PathBuf,
    /// `structure`: the empty hold from the scene's hold box, hatch and coaming
    /// (bench frames: the table plane); `plane`: the reference plane alone.
    #[arg(long, value_parser = ["structure", "plane"], default_value = "structure")]
    kind: String,
}

pub fn run(args: PriorArgs) -> Result<()> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(&args.frames)
        .with_context(|| format!("--frames {}", args.frames.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
                && p.join("scene.json").is_file()
        })
        .collect();
    dirs.sort();
    anyhow::ensure!(
        !dirs.is_empty(),
        "--frames {}: no frames (DIR/000000/scene.json, …)",
        args.frames.display()
    );
    let mut size = None;
    let mut values: Vec<f32> = Vec::new();
    for dir in &dirs {
        let path = dir.join("scene.json");
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let scene: Scene = serde_json::from_str(&text)
            .with_context(|| format!("{} is not a scene", path.display()))?;
        let cam = &scene.camera;
        let wh = (cam.width, cam.height);
        anyhow::ensure!(
            *size.get_or_insert(wh) == wh,
            "{}: frames of different sizes",
            dir.display()
        );
        let start = values.len();
        values.resize(start + (wh.0 * wh.1) as usize, 0.0);
        let out = &mut values[start..];
        match (&scene.structure, args.kind.as_str()) {
            (Some(hold), "structure") => StructurePrior::new(&Workspace::from(hold)).fill(
                &cam.intrinsics(),
                &cam.camera_to_world,
                wh,
                out,
            ),
            _ => fill_plane_prior(&cam.intrinsics(), &cam.camera_to_world, wh, out),
        }
    }
    let (w, h) = size.expect("at least one frame");
    write_npy_f32(&args.out, &[dirs.len(), h as usize, w as usize], &values)
        .with_context(|| format!("writing {}", args.out.display()))
}

/// A little-endian float32 C-order array in NumPy's .npy format (version 1.0).
fn write_npy_f32(path: &Path, shape: &[usize], values: &[f32]) -> std::io::Result<()> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let mut header = format!(
        "{{'descr': '<f4', 'fortran_order': False, 'shape': ({},), }}",
        dims.join(", ")
    );
    // Magic (6) + version (2) + length (2) + header + newline, padded to 64 bytes.
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let mut file = std::io::BufWriter::new(std::fs::File::create(path)?);
    file.write_all(b"\x93NUMPY\x01\x00")?;
    file.write_all(&(header.len() as u16).to_le_bytes())?;
    file.write_all(header.as_bytes())?;
    for v in values {
        file.write_all(&v.to_le_bytes())?;
    }
    file.flush()
}

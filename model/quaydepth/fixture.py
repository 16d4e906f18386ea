"""tests/fixtures/depth_ref: reference frames and model outputs for the Rust ONNX test."""
from __future__ import annotations

import hashlib
import json
import os

import numpy as np
import torch
from PIL import Image

from .geometry import PLANE_PRIOR_FORMULA, STRUCTURE_PRIOR, plane_prior

STRIDE = 17        # every 17th pixel of the flattened H*W array (coprime with W=320: all columns covered)
PRIOR_STRIDE = 97  # a sparser check of the service's own plane-prior computation


def f32(x) -> float:
    """Shortest decimal that round-trips to the same float32 (exact float32 value, fewer digits)."""
    return float(np.format_float_positional(np.float32(x), unique=True, trim="-"))


def write_fixture(model, ort_sess, splits, out_dir, onnx_path, per_scenario=5, log=print):
    """splits: {"hold": Split, "bench": Split} (test splits). Frames 0..per_scenario-1 of each."""
    os.makedirs(out_dir, exist_ok=True)
    for f in os.listdir(out_dir):
        if f.startswith("frame_") or f == "reference.json":
            os.remove(os.path.join(out_dir, f))
    frames, worst = [], 0.0
    k = 0
    model = model.eval()
    for scen in ("hold", "bench"):
        sp = splits[scen]
        for i in range(per_scenario):
            meta = sp.meta["frames"][i]
            src = os.path.join(meta["dir"], "rgb.png")
            name = f"frame_{k:02d}.png"
            # lossless re-encode at maximum compression (pixel-identical, checked below) to keep the fixture small
            Image.open(src).convert("RGB").save(os.path.join(out_dir, name), optimize=True, compress_level=9)
            rgb = np.asarray(Image.open(os.path.join(out_dir, name)).convert("RGB"))
            assert np.array_equal(rgb, sp.rgb[i]), "PNG copy differs from cached frame"
            prior = np.asarray(sp.prior[i])
            if scen == "bench":
                assert np.array_equal(prior, plane_prior(meta["camera"]))
            structure = json.load(open(os.path.join(meta["dir"], "scene.json"))).get("structure")
            workspace = None if structure is None else {
                "hold_min": structure["hold"]["min"], "hold_max": structure["hold"]["max"],
                "hatch_min": structure["hatch"]["min"], "hatch_max": structure["hatch"]["max"],
                "hatch_z": structure["hatch"]["z"]}
            x = (rgb.astype(np.float32) / np.float32(255.0)).transpose(2, 0, 1)[None].copy()
            p = prior[None, None].copy()
            with torch.no_grad():
                ref = model(torch.from_numpy(x), torch.from_numpy(p)).numpy()
            got = ort_sess.run(None, {"rgb": x, "plane_prior": p})[0]
            diff = float(np.abs(ref - got).max())
            worst = max(worst, diff)
            flat = ref.reshape(-1)
            pflat = prior.reshape(-1)
            frames.append({
                "file": name, "scenario": scen, "source": meta["dir"],
                "camera": meta["camera"], "plane_z": meta["plane_z"], "h": meta["h"], "workspace": workspace,
                "depth_norm": [[int(j), f32(flat[j])] for j in range(0, flat.size, STRIDE)],
                "plane_prior": [[int(j), f32(pflat[j])] for j in range(0, pflat.size, PRIOR_STRIDE)],
                "depth_norm_stats": {"min": f32(flat.min()), "max": f32(flat.max()), "mean": float(flat.mean())},
                "max_abs_diff_torch_vs_ort": diff,
            })
            k += 1
    sha = hashlib.sha256(open(onnx_path, "rb").read()).hexdigest()
    ref = {
        "description": "QuayDepth reference outputs: PyTorch eager float32 model (same weights as the ONNX file) "
                       "at every `stride`-th index of the flattened H*W output; values are the exact float32 "
                       "outputs written as their shortest round-tripping decimal.",
        "model": "model/quaydepth.onnx", "model_sha256": sha,
        "input_size": [320, 240], "layout": "index = v * 320 + u",
        "inputs": {"rgb": "float32 [1,3,240,320] = png uint8 / 255, RGB, NCHW",
                   "plane_prior": PLANE_PRIOR_FORMULA + " " + STRUCTURE_PRIOR},
        "output": "depth_norm = Z / h (metric depth = depth_norm * h, h = camera t.z - plane_z)",
        "stride": STRIDE, "plane_prior_stride": PRIOR_STRIDE, "tolerance": 1e-4,
        "max_abs_diff": worst,
        "max_abs_diff_note": "max |PyTorch - onnxruntime-python (1 thread)| over all pixels of all frames",
        "frames": frames,
    }
    with open(os.path.join(out_dir, "reference.json"), "w") as fh:
        json.dump(ref, fh, separators=(",", ":"))
    size = sum(os.path.getsize(os.path.join(out_dir, f)) for f in os.listdir(out_dir))
    log(f"fixture: {len(frames)} frames, max |torch-ort| {worst:.3g}, {size / 1e6:.2f} MB in {out_dir}")
    return {"frames": len(frames), "max_abs_diff": worst, "bytes": size, "stride": STRIDE}

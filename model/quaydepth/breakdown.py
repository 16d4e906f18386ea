"""Where the depth error lives: test-set pixels by what they show (bulk heap, unit load,
structure: tank top, walls, coaming) and frames by arrangement, for the exported ONNX model.

    PYTHONPATH=model .venv/bin/python -m quaydepth.breakdown [--model model/quaydepth.onnx] [--frames 500]

Pixels are classed by the simulator's mask (mask.png ids -> scene.json objects; 0 is structure).

It also measures what the grasp planner reads off the depth: each unit load's (or bench object's)
top height over the reference plane, the 90th percentile of its pixels' heights in the world frame,
predicted against true ("heights": per class, the median ratio and the mean |log ratio|). Pixel
metrics hide this on the bench, where objects are a few % of the pixels.
"""
from __future__ import annotations

import argparse
import json
import os

import numpy as np
from PIL import Image

from .data import Split
from .export import ort_session
from .geometry import camera_height, ray_dz


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default="model/quaydepth.onnx")
    ap.add_argument("--cache", default="data/cache/test_hold")
    ap.add_argument("--frames", type=int, default=500)
    ap.add_argument("--out", default="", help="also write the JSON here")
    a = ap.parse_args(argv)
    s = Split(a.cache)
    sess = ort_session(a.model, threads=2)
    kinds = ("heap", "unit", "structure")
    acc = {k: np.zeros(3) for k in kinds}  # pixels, outside delta1, sum of abs rel
    by_arr: dict[str, np.ndarray] = {}
    heights: dict[str, list[float]] = {}
    n = min(a.frames, len(s))
    for i in range(n):
        d = s.meta["frames"][i]["dir"]
        scene = json.load(open(os.path.join(d, "scene.json")))
        mask = np.asarray(Image.open(os.path.join(d, "mask.png")))
        heap_ids = {o["id"] for o in scene["objects"] if o["shape"] == "heap"}
        rgb = s.rgb[i].astype(np.float32).transpose(2, 0, 1)[None] / 255.0
        prior = s.prior[i][None, None].astype(np.float32)
        pred = sess.run(None, {"rgb": rgb, "plane_prior": prior})[0][0, 0] * s.h[i]
        gt = s.depth[i].astype(np.float64) * 0.001
        v = gt > 0
        ratio = np.maximum(pred / np.maximum(gt, 1e-6), gt / np.maximum(pred, 1e-6))
        rel = np.abs(pred - gt) / np.maximum(gt, 1e-6)
        is_heap = np.isin(mask, list(heap_ids)) if heap_ids else np.zeros_like(v)
        cls = {"heap": v & is_heap, "unit": v & (mask > 0) & ~is_heap, "structure": v & (mask == 0)}
        for k, m in cls.items():
            acc[k] += [m.sum(), (ratio[m] >= 1.25).sum(), rel[m].sum()]
        for o, ratio_o in top_height_ratios(scene, mask, pred, gt):
            heights.setdefault(o, []).append(ratio_o)
        arr = scene.get("arrangement", "?")
        by_arr.setdefault(arr, np.zeros(4))
        by_arr[arr] += [v.sum(), (ratio[v] >= 1.25).sum(), rel[v].sum(), 1]
    out = {"model": a.model, "frames": n,
           "pixels": {k: {"share_of_pixels": float(acc[k][0] / sum(x[0] for x in acc.values())),
                          "outside_delta1": float(acc[k][1] / max(acc[k][0], 1)),
                          "abs_rel": float(acc[k][2] / max(acc[k][0], 1))} for k in kinds},
           "arrangements": {k: {"frames": int(x[3]), "outside_delta1": float(x[1] / max(x[0], 1)),
                                "abs_rel_pooled": float(x[2] / max(x[0], 1))} for k, x in sorted(by_arr.items())},
           "heights": {k: {"objects": len(v), "median_ratio": float(np.median(v)),
                           "mean_abs_log_ratio": float(np.mean(np.abs(np.log(v))))}
                       for k, v in sorted(heights.items())}}
    print(json.dumps(out, indent=1))
    if a.out:
        json.dump(out, open(a.out, "w"), indent=1)


def top_height_ratios(scene: dict, mask: np.ndarray, pred: np.ndarray, gt: np.ndarray):
    """(class, predicted / true top height) of every solid object with at least 5 valid pixels."""
    dz = ray_dz(scene["camera"], mask.shape[1], mask.shape[0])
    h = camera_height(scene)
    out = []
    for o in scene["objects"]:
        m = (mask == o["id"]) & (gt > 0)
        if o["shape"] == "heap" or m.sum() < 5:
            continue
        true_top = np.percentile(h + gt[m] * dz[m], 90)
        pred_top = np.percentile(h + pred[m] * dz[m], 90)
        out.append((o["class"], float(np.clip(pred_top, 1e-3, None) / max(true_top, 1e-3))))
    return out


if __name__ == "__main__":
    main()

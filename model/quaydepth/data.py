"""Simulator output -> in-RAM arrays (cached as .npy, memory-mapped by every process that needs them)."""
from __future__ import annotations

import json
import os
import subprocess
from multiprocessing import Pool

import numpy as np
from PIL import Image

from .geometry import H, W, camera_height, plane_prior, plane_z


def frame_dirs(root: str) -> list[str]:
    return sorted(os.path.join(root, d) for d in os.listdir(root)
                  if d.isdigit() and os.path.isfile(os.path.join(root, d, "scene.json")))


def load_frame(d: str, sensor: bool = False) -> dict:
    scene = json.load(open(os.path.join(d, "scene.json")))
    rgb = np.asarray(Image.open(os.path.join(d, "rgb.png")).convert("RGB"), dtype=np.uint8)
    depth = np.asarray(Image.open(os.path.join(d, "depth.png")), dtype=np.uint16)
    if rgb.shape[:2] != (H, W) or depth.shape != (H, W):
        raise ValueError(f"{d}: expected {W}x{H}, got rgb {rgb.shape} depth {depth.shape}")
    out = {"rgb": rgb, "depth": depth, "camera": scene["camera"], "plane_z": plane_z(scene),
           "h": camera_height(scene), "scenario": scene.get("scenario", "?"), "dir": d}
    if sensor:
        sp = os.path.join(d, "sensor_depth.png")
        out["sensor"] = np.asarray(Image.open(sp), dtype=np.uint16)
    return out


def _load(args):
    return load_frame(*args)


ARRAYS = ("rgb", "depth", "prior", "plane_prior", "h", "sensor")
# Share of hold crops trained with the plane prior instead of the structure prior: requests
# without a workspace get the plane prior, and the model must still do its best on them.
PLANE_PRIOR_MIX = 0.2
# Bulk frames are drawn this many times as often as other hold frames: a heap filling the view
# is the hardest case (13 % of its pixels fell outside delta1 with uniform sampling, against
# 0.5 % for unit cargo), and it is only 30 % of the hold frames.
BULK_WEIGHT = 2.0


def build_cache(src_root: str, cache_dir: str, sensor: bool = False, procs: int = 2, log=print,
                sim: str = "target/release/quaygrasp") -> None:
    """Decodes every frame of a simulator output directory once into .npy files.

    prior.npy is the model's prior as the service computes it (`quaygrasp prior`: the empty hold
    traced from the scene's workspace, or the table plane); plane_prior.npy the plane alone."""
    dirs = frame_dirs(src_root)
    if not dirs:
        raise FileNotFoundError(f"no frames in {src_root}")
    os.makedirs(cache_dir, exist_ok=True)
    n = len(dirs)
    rgb = np.lib.format.open_memmap(os.path.join(cache_dir, "rgb.npy"), "w+", np.uint8, (n, H, W, 3))
    depth = np.lib.format.open_memmap(os.path.join(cache_dir, "depth.npy"), "w+", np.uint16, (n, H, W))
    prior = np.lib.format.open_memmap(os.path.join(cache_dir, "prior.npy"), "w+", np.float32, (n, H, W))
    sens = (np.lib.format.open_memmap(os.path.join(cache_dir, "sensor.npy"), "w+", np.uint16, (n, H, W))
            if sensor else None)
    hs = np.zeros(n, np.float64)
    meta = []
    with Pool(procs) as pool:
        for i, f in enumerate(pool.imap(_load, [(d, sensor) for d in dirs], chunksize=8)):
            rgb[i], depth[i], hs[i] = f["rgb"], f["depth"], f["h"]
            prior[i] = plane_prior(f["camera"])
            if sens is not None:
                sens[i] = f["sensor"]
            meta.append({"dir": os.path.relpath(f["dir"]), "scenario": f["scenario"], "camera": f["camera"],
                         "plane_z": f["plane_z"], "h": f["h"]})
    for a in (rgb, depth, prior, sens):
        if a is not None:
            a.flush()
    os.replace(os.path.join(cache_dir, "prior.npy"), os.path.join(cache_dir, "plane_prior.npy"))
    subprocess.run(sim.split() + ["prior", "--frames", src_root, "--out", os.path.join(cache_dir, "prior.npy")],
                   check=True)
    structure = np.load(os.path.join(cache_dir, "prior.npy"), mmap_mode="r")
    if structure.shape != (n, H, W):
        raise ValueError(f"quaygrasp prior wrote {structure.shape}, expected {(n, H, W)}")
    np.save(os.path.join(cache_dir, "h.npy"), hs)
    json.dump({"source": src_root, "count": n, "frames": meta}, open(os.path.join(cache_dir, "meta.json"), "w"))
    log(f"cached {n} frames from {src_root} -> {cache_dir}")


def _arrangement(frame_dir: str) -> str:
    try:
        return json.load(open(os.path.join(frame_dir, "scene.json"))).get("arrangement", "?")
    except OSError:
        return "?"  # the cache outlived its frames: uniform sampling


class Split:
    """A memory-mapped cached split."""

    def __init__(self, cache_dir: str):
        self.dir = cache_dir
        self.meta = json.load(open(os.path.join(cache_dir, "meta.json")))
        self.rgb = np.load(os.path.join(cache_dir, "rgb.npy"), mmap_mode="r")
        self.depth = np.load(os.path.join(cache_dir, "depth.npy"), mmap_mode="r")
        self.prior = np.load(os.path.join(cache_dir, "prior.npy"), mmap_mode="r")
        self.plane_prior = np.load(os.path.join(cache_dir, "plane_prior.npy"), mmap_mode="r")
        self.scenario = os.path.basename(cache_dir.rstrip("/")).split("_")[-1]
        self.h = np.load(os.path.join(cache_dir, "h.npy"))
        sp = os.path.join(cache_dir, "sensor.npy")
        self.sensor = np.load(sp, mmap_mode="r") if os.path.exists(sp) else None

    def frame_weights(self) -> np.ndarray:
        """Per-frame sampling probabilities for training (bulk frames weighted by BULK_WEIGHT)."""
        arrangement = [_arrangement(f["dir"]) for f in self.meta["frames"]]
        w = np.array([BULK_WEIGHT if a == "bulk" else 1.0 for a in arrangement], np.float64)
        return w / w.sum()

    def __len__(self):
        return len(self.h)

    def load_ram(self):
        """Pulls the arrays into RAM (faster random crops than page-cache hits)."""
        self.rgb, self.depth, self.prior = np.array(self.rgb), np.array(self.depth), np.array(self.prior)
        self.plane_prior = np.array(self.plane_prior)
        if self.sensor is not None:
            self.sensor = np.array(self.sensor)
        return self


class Concat:
    """Training view over several splits (e.g. hold + bench), sampled with per-split weights
    (None: in proportion to their sizes)."""

    def __init__(self, splits, weights=None):
        self.splits = splits
        self.index = [(si, i) for si, s in enumerate(splits) for i in range(len(s))]
        sizes = np.array([len(s) for s in splits], np.float64)
        w = sizes if weights is None else np.asarray(weights, np.float64)
        self.weights = w / w.sum()
        self.frame_p = [s.frame_weights() for s in splits]

    def __len__(self):
        return len(self.index)

    def pick(self, rng, n):
        si = rng.choice(len(self.splits), size=n, p=self.weights)
        return [(int(s), int(rng.choice(len(self.splits[s]), p=self.frame_p[s]))) for s in si]


def sample_batch(data: Concat, rng: np.random.Generator, batch: int, crop_hw=(144, 192), augment=True):
    """Random crops at full resolution (pixel scale kept), flips, photometric jitter.

    Returns numpy arrays: rgb float32 [B,3,h,w] in [0,1], prior [B,1,h,w], gt depth_norm [B,1,h,w]
    (0 where depth is unknown).
    """
    ch, cw = crop_hw
    rgb = np.empty((batch, 3, ch, cw), np.float32)
    pri = np.empty((batch, 1, ch, cw), np.float32)
    gt = np.empty((batch, 1, ch, cw), np.float32)
    for b, (si, i) in enumerate(data.pick(rng, batch)):
        s = data.splits[si]
        y0 = int(rng.integers(0, H - ch + 1))
        x0 = int(rng.integers(0, W - cw + 1))
        sl = (i, slice(y0, y0 + ch), slice(x0, x0 + cw))
        im = s.rgb[sl].astype(np.float32) * (1.0 / 255.0)
        plane = augment and s.scenario == "hold" and rng.random() < PLANE_PRIOR_MIX
        p = (s.plane_prior if plane else s.prior)[sl]
        d = s.depth[sl].astype(np.float32) * np.float32(0.001 / s.h[i])
        if augment:
            if rng.random() < 0.5:
                im, p, d = im[:, ::-1], p[:, ::-1], d[:, ::-1]
            if rng.random() < 0.5:
                im, p, d = im[::-1], p[::-1], d[::-1]
            gain = rng.uniform(0.8, 1.2) * rng.uniform(0.92, 1.08, 3)
            im = np.clip((im - 0.5) * rng.uniform(0.85, 1.15) + 0.5, 0, 1) * gain.astype(np.float32)
            im = np.clip(im, 0.0, 1.0)
        rgb[b] = im.transpose(2, 0, 1)
        pri[b, 0] = p
        gt[b, 0] = d
    return rgb, pri, gt

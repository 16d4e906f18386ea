"""Training: stage 1 (L1 + gradient matching) and stage 2 (the ablation arms: L1-only vs pix2pix cGAN).

    python -m quaydepth.train stage1 --cache data/cache --out runs/stage1.pt --steps 8000 --threads 2
    python -m quaydepth.train stage2 --arm cgan --init runs/stage1.pt --out runs/cgan.pt --steps 900 --threads 1

Losses (all on valid pixels, gt depth > 0):
* "L1" = weighted mean |log depth_norm_pred - log depth_norm_gt| (pixels off the prior weigh OBJECT_W; = L1 on log metric depth, h cancels;
  it approximates AbsRel, the metric we are judged by);
* gradient matching (MiDaS-style) on the log-depth residual at scales 1, 1/2, 1/4, 1/8, weight 0.5;
* rec = L1 + 0.5 * grad. Stage 1 minimises rec. Stage 2, arm "l1": 100 * rec;
  arm "cgan": 1 * adversarial (BCE, PatchGAN conditioned on RGB + prior) + 100 * rec.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import time

import numpy as np
import torch
import torch.nn.functional as F

from .data import Concat, Split, sample_batch
from .net import PatchDiscriminator, QuayDepth, count_params

GRAD_W = 0.5
LAMBDA_L1 = 100.0
BATCH = 6            # per process
CROP = (192, 256)    # random crops at full resolution (h, w)
HOLD_FRAC = 0.7      # share of hold frames in a batch (bench is easy: the table is nearly the plane)
# Pixels off the prior (cargo, bench objects; |log gt/prior| > OBJECT_TAU, 4.5 mm at 0.9 m) weigh
# OBJECT_W times the rest in the L1 term. 1: model 2.1.0 was trained with equal weights. Trial
# (15 Dec, full train_all.sh run with 4): the tops of test loads came out closer to the truth (mean
# |log predicted/true top height| bench 0.78 -> 0.59, hold 1.04 -> 0.78 over 200 test frames each, `quaydepth.breakdown`),
# but the structure's pixels got 3x as many outside delta1 (0.27 % -> 0.74 %, AbsRel 0.015 -> 0.023)
# and the planner lost more on the floor than it won on the loads: hold rgb successes of 750
# (seeds 11, 12; test + calibration) 413 -> 326, bench rgb of 810 (seeds 11-13) 474 -> 483.
OBJECT_W = 1.0
OBJECT_TAU = 0.005


def rec_loss(pred, gt, prior):
    valid = (gt > 0).float()
    log_gt = torch.log(gt.clamp_min(1e-6))
    r = (torch.log(pred.clamp_min(1e-6)) - log_gt) * valid
    off_prior = ((log_gt - torch.log(prior.clamp_min(1e-6))).abs() > OBJECT_TAU).float()
    w = valid * (1.0 + (OBJECT_W - 1.0) * off_prior)
    l1 = (r.abs() * w).sum() / w.sum().clamp_min(1.0)
    g = 0.0
    for s in (1, 2, 4, 8):
        rs, vs = (r, valid) if s == 1 else (r[:, :, ::s, ::s], valid[:, :, ::s, ::s])
        vx = vs[..., 1:] * vs[..., :-1]
        vy = vs[..., 1:, :] * vs[..., :-1, :]
        gx = (rs[..., 1:] - rs[..., :-1]).abs() * vx
        gy = (rs[..., 1:, :] - rs[..., :-1, :]).abs() * vy
        g = g + (gx.sum() + gy.sum()) / (vx.sum() + vy.sum()).clamp_min(1.0)
    g = g / 4
    return l1 + GRAD_W * g, l1.detach(), g.detach()


def load_train(cache_root, hold_frac=None, scenarios=("hold", "bench")):
    w = None if hold_frac is None else [hold_frac, 1 - hold_frac]
    return Concat([Split(os.path.join(cache_root, f"train_{s}")).load_ram() for s in scenarios], w)


def estimate_r_max(data: Concat, rng, n=400):
    """Margin above the plane prior (points below the reference plane, e.g. beyond the table)."""
    qs = []
    for _ in range(n):
        si, i = data.index[int(rng.integers(0, len(data)))]
        s = data.splits[si]
        d = s.depth[i].astype(np.float64) * 0.001 / s.h[i]
        v = d > 0
        if v.any():
            qs.append(d[v] / s.prior[i][v])
    q = float(np.quantile(np.concatenate(qs), 0.9995))
    return float(min(max(1.05, 1.03 * q), 2.0)), q


def lr_at(step, total, lr_max, warm=300, lr_min_frac=0.01):
    if step < warm:
        return lr_max * (step + 1) / warm
    t = (step - warm) / max(1, total - warm)
    return lr_max * (lr_min_frac + (1 - lr_min_frac) * 0.5 * (1 + math.cos(math.pi * t)))


def to_t(*arrs):
    return [torch.from_numpy(a) for a in arrs]


def save_ckpt(path, model, cfg, extra):
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    torch.save({"model": model.state_dict(), "cfg": cfg, **extra}, path + ".tmp")
    os.replace(path + ".tmp", path)


def load_model(path):
    ck = torch.load(path, map_location="cpu", weights_only=False)
    m = QuayDepth(**ck["cfg"])
    m.load_state_dict(ck["model"])
    return m.eval(), ck


def stage1(a):
    """Single process, or data-parallel over `--world` processes (gloo, 1 thread each): every rank draws
    its own crops (seed + rank), gradients are averaged, rank 0 writes the checkpoint."""
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    dist = None
    if a.world > 1:
        import torch.distributed as dist
        dist.init_process_group("gloo", init_method=f"file://{os.path.abspath(a.out)}.rendezvous",
                                rank=a.rank, world_size=a.world)
    rng = np.random.default_rng(a.seed)
    data = load_train(a.cache, a.hold_frac)
    r_max, q = estimate_r_max(data, rng)  # same rng state on every rank -> same r_max
    rng = np.random.default_rng([a.seed, a.rank])
    cfg = {"r_max": r_max}
    net = QuayDepth(**cfg).train()
    model = net
    if dist is not None:
        from torch.nn.parallel import DistributedDataParallel
        model = DistributedDataParallel(net)
    print(f"stage1: {len(data)} train frames, r_max {r_max:.4f} (q99.95 of gt/prior {q:.4f}), "
          f"{count_params(net)} params, threads {a.threads}, rank {a.rank}/{a.world}", flush=True)
    decay = [p for n, p in net.named_parameters() if p.ndim > 1]
    no_decay = [p for n, p in net.named_parameters() if p.ndim <= 1]
    opt = torch.optim.AdamW([{"params": decay, "weight_decay": 1e-4}, {"params": no_decay, "weight_decay": 0}],
                            lr=a.lr, betas=(0.9, 0.99))
    log, t0, acc = [], time.time(), []
    for step in range(a.steps):
        for g in opt.param_groups:
            g["lr"] = lr_at(step, a.steps, a.lr)
        rgb, pri, gt = to_t(*sample_batch(data, rng, a.batch, (a.crop_h, a.crop_w)))
        pred = model(rgb, pri)
        loss, l1, gl = rec_loss(pred, gt, pri)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 2.0)
        opt.step()
        acc.append((loss.item(), l1.item(), gl.item()))
        if (step + 1) % a.log_every == 0 or step + 1 == a.steps:
            m = np.mean(acc, 0)
            acc = []
            el = time.time() - t0
            log.append({"step": step + 1, "loss": m[0], "l1_log": m[1], "grad": m[2], "elapsed_s": el})
            print(f"stage1[{a.rank}] step {step + 1}/{a.steps} loss {m[0]:.4f} l1_log {m[1]:.4f} grad {m[2]:.4f} "
                  f"lr {opt.param_groups[0]['lr']:.2e} {el:.0f}s ({el / (step + 1):.3f}s/step)", flush=True)
        stop = bool(a.max_seconds and time.time() - t0 > a.max_seconds)
        if dist is not None and (step + 1) % 25 == 0:  # every rank stops at the same step
            flag = torch.tensor([float(stop)])
            dist.all_reduce(flag, op=dist.ReduceOp.MAX)
            stop = bool(flag.item())
        elif dist is not None:
            stop = False
        if stop:
            print(f"stage1: time guard hit at step {step + 1}", flush=True)
            break
    wall = time.time() - t0
    if a.rank == 0:
        recalibrate_bn(net, data, np.random.default_rng([a.seed, 99]))
        save_ckpt(a.out, net, cfg, {"stage": 1, "steps": step + 1, "wall_s": wall, "log": log, "seed": a.seed,
                                    "threads": a.threads, "world": a.world, "batch": a.batch * a.world,
                                    "crop": [a.crop_h, a.crop_w]})
    if dist is not None:
        dist.barrier()
        dist.destroy_process_group()
        if a.rank == 0 and os.path.exists(a.out + ".rendezvous"):
            os.remove(a.out + ".rendezvous")
    print(f"stage1[{a.rank}] done: {step + 1} steps in {wall:.0f}s -> {a.out}", flush=True)


def stage2(a):
    """Both arms: same init, same data stream (same seed), same optimiser and schedule for G."""
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    rng = np.random.default_rng(a.seed)
    data = load_train(a.cache, a.hold_frac)
    model, ck = load_model(a.init)
    model.train()
    cfg = ck["cfg"]
    opt_g = torch.optim.Adam(model.parameters(), lr=a.lr, betas=(0.5, 0.999))
    disc = opt_d = None
    if a.arm == "cgan":
        disc = PatchDiscriminator().train()
        opt_d = torch.optim.Adam(disc.parameters(), lr=a.lr_d, betas=(0.5, 0.999))
    print(f"stage2 arm {a.arm}: {len(data)} frames, {a.steps} steps, threads {a.threads}"
          + (f", D params {count_params(disc)}" if disc else ""), flush=True)
    log, t0, acc = [], time.time(), []
    for step in range(a.steps):
        # pix2pix schedule: constant, then linear decay to 0 over the second half
        lr_f = 1.0 if step < a.steps // 2 else 1.0 - (step - a.steps // 2) / max(1, a.steps - a.steps // 2)
        for g in opt_g.param_groups:
            g["lr"] = a.lr * lr_f
        rgb, pri, gt = to_t(*sample_batch(data, rng, a.batch, (a.crop_h, a.crop_w)))
        pred = model(rgb, pri)
        rec, l1, gl = rec_loss(pred, gt, pri)
        adv_v = d_v = 0.0
        if disc is not None:
            for g in opt_d.param_groups:
                g["lr"] = a.lr_d * lr_f
            real = torch.where(gt > 0, gt, pred.detach())  # holes carry no cue for D
            d_real = disc(rgb, pri, real)
            d_fake = disc(rgb, pri, pred.detach())
            loss_d = 0.5 * (F.binary_cross_entropy_with_logits(d_real, torch.ones_like(d_real))
                            + F.binary_cross_entropy_with_logits(d_fake, torch.zeros_like(d_fake)))
            opt_d.zero_grad(set_to_none=True)
            loss_d.backward()
            opt_d.step()
            d_g = disc(rgb, pri, pred)
            adv = F.binary_cross_entropy_with_logits(d_g, torch.ones_like(d_g))
            loss_g = adv + LAMBDA_L1 * rec
            adv_v, d_v = adv.item(), loss_d.item()
        else:
            loss_g = LAMBDA_L1 * rec
        opt_g.zero_grad(set_to_none=True)
        loss_g.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 200.0)
        opt_g.step()
        acc.append((rec.item(), l1.item(), gl.item(), adv_v, d_v))
        if (step + 1) % a.log_every == 0 or step + 1 == a.steps:
            m = np.mean(acc, 0)
            acc = []
            el = time.time() - t0
            log.append({"step": step + 1, "rec": m[0], "l1_log": m[1], "grad": m[2], "adv": m[3], "loss_d": m[4],
                        "elapsed_s": el})
            print(f"stage2[{a.arm}] step {step + 1}/{a.steps} rec {m[0]:.4f} l1_log {m[1]:.4f} adv {m[3]:.3f} "
                  f"D {m[4]:.3f} {el:.0f}s ({el / (step + 1):.3f}s/step)", flush=True)
        if a.max_seconds and time.time() - t0 > a.max_seconds:
            print(f"stage2[{a.arm}]: time guard hit at step {step + 1}", flush=True)
            break
    wall = time.time() - t0
    recalibrate_bn(model, data, np.random.default_rng([a.seed, 99]))
    save_ckpt(a.out, model.eval(), cfg, {"stage": 2, "arm": a.arm, "steps": step + 1, "wall_s": wall, "log": log,
                                         "seed": a.seed, "threads": a.threads, "init": a.init,
                                         "batch": a.batch, "crop": [a.crop_h, a.crop_w]})
    print(f"stage2[{a.arm}] done: {step + 1} steps in {wall:.0f}s -> {a.out}", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("stage", choices=["stage1", "stage2"])
    ap.add_argument("--cache", default="data/cache")
    ap.add_argument("--out", required=True)
    ap.add_argument("--init")
    ap.add_argument("--arm", choices=["l1", "cgan"])
    ap.add_argument("--steps", type=int, default=8000)
    ap.add_argument("--batch", type=int, default=BATCH)
    ap.add_argument("--crop-h", type=int, default=CROP[0])
    ap.add_argument("--crop-w", type=int, default=CROP[1])
    ap.add_argument("--lr", type=float, default=None)
    ap.add_argument("--lr-d", type=float, default=2e-4)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--hold-frac", type=float, default=HOLD_FRAC, help="share of hold frames in a batch")
    ap.add_argument("--world", type=int, default=1, help="data-parallel processes (stage 1)")
    ap.add_argument("--rank", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--log-every", type=int, default=200)
    ap.add_argument("--max-seconds", type=float, default=0)
    a = ap.parse_args(argv)
    if a.stage == "stage1":
        a.lr = a.lr or 3e-3
        stage1(a)
    else:
        a.lr = a.lr or 1e-4
        stage2(a)



def recalibrate_bn(model, data, rng, batches=40, batch=8, crop_hw=(240, 320)):
    """'Precise BN': replaces the running BN statistics (an EMA that lags the last updates) by their
    average over `batches` fresh training batches, in train mode, without gradient. Same for every arm."""
    bns = [m for m in model.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    saved = [(m.momentum,) for m in bns]
    for m in bns:
        m.reset_running_stats()
        m.momentum = None  # cumulative moving average
    model.train()
    with torch.no_grad():
        for _ in range(batches):
            rgb, pri, _gt = to_t(*sample_batch(data, rng, batch, crop_hw, augment=False))
            model(rgb, pri)
    for m, (mom,) in zip(bns, saved):
        m.momentum = mom
    return model.eval()


if __name__ == "__main__":
    main()

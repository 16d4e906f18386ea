"""Training-step timing, used to choose torch.set_num_threads and the step budgets.

    python -m quaydepth.speed --threads 1 --arm l1 --steps 8   -> prints one JSON line
"""
from __future__ import annotations

import argparse
import json
import time

import torch
import torch.nn.functional as F

from .net import PatchDiscriminator, QuayDepth
from .train import BATCH, CROP, LAMBDA_L1, rec_loss


def time_steps(threads, arm, steps, batch=BATCH, crop=CROP, warmup=2):
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    m = QuayDepth().train()
    opt = torch.optim.Adam(m.parameters(), 1e-4)
    disc = PatchDiscriminator().train() if arm == "cgan" else None
    opt_d = torch.optim.Adam(disc.parameters(), 1e-4) if disc else None
    h, w = crop
    rgb = torch.rand(batch, 3, h, w)
    pri = 1.0 + 0.2 * torch.rand(batch, 1, h, w)
    gt = pri * (0.5 + 0.5 * torch.rand(batch, 1, h, w))
    ts = []
    for i in range(warmup + steps):
        t = time.perf_counter()
        pred = m(rgb, pri)
        rec = rec_loss(pred, gt, pri)[0]
        if disc is not None:
            dr, df = disc(rgb, pri, gt), disc(rgb, pri, pred.detach())
            ld = F.binary_cross_entropy_with_logits(dr, torch.ones_like(dr)) + \
                F.binary_cross_entropy_with_logits(df, torch.zeros_like(df))
            opt_d.zero_grad()
            ld.backward()
            opt_d.step()
            dg = disc(rgb, pri, pred)
            loss = F.binary_cross_entropy_with_logits(dg, torch.ones_like(dg)) + LAMBDA_L1 * rec
        else:
            loss = LAMBDA_L1 * rec
        opt.zero_grad()
        loss.backward()
        opt.step()
        if i >= warmup:
            ts.append(time.perf_counter() - t)
    ts.sort()
    return {"threads": threads, "arm": arm, "steps": steps, "batch": batch, "crop": list(crop),
            "median_step_s": ts[len(ts) // 2], "mean_step_s": sum(ts) / len(ts)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--arm", default="l1")
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--batch", type=int, default=BATCH)
    a = ap.parse_args()
    print(json.dumps(time_steps(a.threads, a.arm, a.steps, a.batch)), flush=True)


if __name__ == "__main__":
    main()

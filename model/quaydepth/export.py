"""ONNX export (single file, opset 17+, dynamic batch), metadata, parity and latency checks."""
from __future__ import annotations

import os
import time
import warnings

import numpy as np
import onnx
import torch

from .geometry import PLANE_PRIOR_FORMULA, STRUCTURE_PRIOR

OPSET = 18
VERSION = "2.1.0"


class _Wrapper(torch.nn.Module):
    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, rgb, plane_prior):
        return self.net(rgb, plane_prior)


def metadata(extra: dict | None = None) -> dict:
    md = {
        "quaygrasp.name": "quaydepth",
        "quaygrasp.version": VERSION,
        "quaygrasp.input_size": "320x240",
        "quaygrasp.inputs": "rgb: float32 [N,3,240,320] = uint8/255, RGB order, NCHW (normalisation is inside the "
                            "network); plane_prior: float32 [N,1,240,320]",
        "quaygrasp.output": "depth_norm = Z / h, h = camera height above the reference plane "
                            "(float32 [N,1,240,320]; Z = metric depth along the optical axis; metric depth = depth_norm * h)",
        "quaygrasp.plane_prior": PLANE_PRIOR_FORMULA,
        "quaygrasp.prior": STRUCTURE_PRIOR,
        "quaygrasp.reference_plane": "hold: scene structure.floor_z (tank top); bench: table_z; h = t.z - plane_z",
    }
    if extra:
        md.update({k: str(v) for k, v in extra.items()})
    return md


def export_onnx(net: torch.nn.Module, path: str, extra_meta: dict | None = None, log=print) -> dict:
    net = net.eval()
    wrapper = _Wrapper(net).eval()
    args = (torch.rand(2, 3, 240, 320), torch.ones(2, 1, 240, 320) * 1.1)
    exporter = "dynamo"
    tmp = path + ".tmp"
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    try:
        batch = torch.export.Dim("N", min=1, max=1024)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prog = torch.onnx.export(
                wrapper, args, dynamo=True, external_data=False, opset_version=OPSET,
                input_names=["rgb", "plane_prior"], output_names=["depth_norm"],
                dynamic_shapes={"rgb": {0: batch}, "plane_prior": {0: batch}}, optimize=True)
        prog.save(tmp, external_data=False)
    except Exception as e:  # pragma: no cover - fallback path
        log(f"dynamo export failed ({type(e).__name__}: {e}); using the legacy exporter")
        exporter = "torchscript"
        torch.onnx.export(
            wrapper, args, tmp, dynamo=False, opset_version=OPSET,
            input_names=["rgb", "plane_prior"], output_names=["depth_norm"],
            dynamic_axes={"rgb": {0: "N"}, "plane_prior": {0: "N"}, "depth_norm": {0: "N"}})
    model = onnx.load(tmp)
    os.remove(tmp)
    extra = dict(extra_meta or {})
    extra["quaygrasp.exporter"] = f"torch {torch.__version__} ({exporter}), opset {OPSET}"
    del model.metadata_props[:]
    for k, v in metadata(extra).items():
        p = model.metadata_props.add()
        p.key, p.value = k, v
    model.producer_name = "quaydepth"
    model.doc_string = "QuayDepth plane-normalised monocular depth for quaygrasp; see model/MODEL_CARD.md"
    onnx.checker.check_model(model)
    onnx.save(model, path)
    opset = max(o.version for o in model.opset_import if o.domain in ("", "ai.onnx"))
    return {"path": path, "bytes": os.path.getsize(path), "exporter": exporter, "opset": opset,
            "nodes": len(model.graph.node)}


def ort_session(path: str, threads: int = 1):
    import onnxruntime as ort
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])


def ort_latency(path: str, threads: int = 1, runs: int = 50, batch: int = 1) -> dict:
    sess = ort_session(path, threads)
    rng = np.random.default_rng(0)
    feeds = {"rgb": rng.random((batch, 3, 240, 320), dtype=np.float32),
             "plane_prior": np.full((batch, 1, 240, 320), 1.1, np.float32)}
    for _ in range(5):
        sess.run(None, feeds)
    ts = []
    for _ in range(runs):
        t = time.perf_counter()
        sess.run(None, feeds)
        ts.append((time.perf_counter() - t) * 1000)
    ts = np.array(ts)
    return {"threads": threads, "batch": batch, "runs": runs, "median_ms": float(np.median(ts)),
            "p90_ms": float(np.percentile(ts, 90)), "min_ms": float(ts.min()), "mean_ms": float(ts.mean())}

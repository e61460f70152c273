"""Inference back-ends for a LiCS network and its export to ONNX / TorchScript.

Every back-end is a *runner*: ``runner.run(scan, goal) -> action`` with ``scan`` (B, H) float32 metres (cleaned),
``goal`` (B, 2) float32 unit vector, ``action`` (B, 2) float32 normalised ``(v, ω)``. The policy uses batch 1
on one thread, where per-operator overhead dominates the ~5 MFLOP of the Transformer, so a graph runtime
(onnxruntime with all graph optimisations, or a frozen TorchScript graph) is several times faster than eager
torch. ``auto`` picks the first available of :data:`AUTO_ORDER` (the order measured fastest by ``lics perf``).
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import math
import os
import time
import warnings
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from lics.fileutil import atomic_write_bytes, atomic_write_text
from lics.inference.runners import Batch1Mixin, RunnerError, onnxruntime_available
from lics.inference.runners import OnnxRunner as RuntimeOnnxRunner

__all__ = [
    "AUTO_ORDER",
    "Batch1Transformer",
    "BACKENDS",
    "ExportError",
    "OnnxRunner",
    "TorchRunner",
    "TorchScriptRunner",
    "available_backends",
    "export_onnx",
    "export_runtime",
    "export_torchscript",
    "make_runner",
    "first_usable_graph",
    "runtime_graphs",
    "time_runner",
]

log = logging.getLogger(__name__)

BACKENDS = ("onnx", "torchscript", "torch")
AUTO_ORDER = ("onnx", "torchscript", "torch")
ONNX_OPSET = 17


class ExportError(RuntimeError):
    """An export or back-end that cannot be built (missing runtime, exporter failure, output mismatch)."""


def _example_inputs(beams: int, batch: int = 1) -> Tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    scan = torch.rand(batch, beams, generator=g) * 6.0
    goal = torch.nn.functional.normalize(torch.randn(batch, 2, generator=g), dim=1)
    return scan, goal


class Batch1Transformer(nn.Module):
    """The LiCS Transformer re-expressed for one sample at a time, for export (same weights, same maths).

    Batch 1 lets every activation be 2-D ``(tokens, d)``, so a graph runtime fuses each linear layer with its bias
    (one Gemm), and the head split needs one reshape + one transpose for q, k and v together. The attention scale
    is folded into the query weights, the positional embedding into the patch-embedding bias, and the three
    decoder layers' key/value projections of the (fixed) encoder memory into one matrix product. About 40 % fewer
    graph nodes than the batched model; outputs agree to float rounding (checked by :func:`make_runner`).

    ``scan`` (1, H) metres, ``goal`` (1, 2) -> (1, 2).
    """

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        cfg = model.cfg
        if cfg.arch != "transformer" or not cfg.norm_first:
            raise ExportError("Batch1Transformer needs a pre-norm transformer (got %s)" % cfg.arch)
        self.n, self.p, self.d, self.h = cfg.patches, cfg.patch_size, cfg.d_model, cfg.heads
        self.hd = cfg.d_model // cfg.heads
        self.clip = float(cfg.laser_clip)
        scale = 1.0 / math.sqrt(self.hd)
        with torch.no_grad():
            self.embed_w = nn.Parameter(model.embed.weight.detach().clone(), requires_grad=False)
            self.embed_b = nn.Parameter((model.embed.bias + model.pos[0]).detach().clone(), requires_grad=False)
            self.enc = nn.ModuleList()
            for blk in model.encoder:
                m = nn.Module()
                w = blk.attn.qkv.weight.detach().clone()
                b = blk.attn.qkv.bias.detach().clone()
                w[: self.d] *= scale
                b[: self.d] *= scale
                m.qkv = nn.Linear(self.d, 3 * self.d)
                m.qkv.weight.copy_(w)
                m.qkv.bias.copy_(b)
                m.out, m.norm1, m.norm2, m.fc1, m.fc2 = blk.attn.out, blk.norm1, blk.norm2, blk.ff.fc1, blk.ff.fc2
                self.enc.append(m)
            self.enc_norm = model.enc_norm
            self.goal_embed = model.goal_embed
            self.kv = nn.Linear(self.d, 2 * self.d * len(model.decoder))
            self.kv.weight.copy_(torch.cat([blk.attn.kv.weight for blk in model.decoder], 0))
            self.kv.bias.copy_(torch.cat([blk.attn.kv.bias for blk in model.decoder], 0))
            self.dec = nn.ModuleList()
            for blk in model.decoder:
                m = nn.Module()
                m.q = nn.Linear(self.d, self.d)
                m.q.weight.copy_(blk.attn.q.weight * scale)
                m.q.bias.copy_(blk.attn.q.bias * scale)
                m.out, m.norm1, m.norm2, m.fc1, m.fc2 = blk.attn.out, blk.norm1, blk.norm2, blk.ff.fc1, blk.ff.fc2
                self.dec.append(m)
            self.dec_norm = model.dec_norm
            self.head = model.head
        self.eval()

    def forward(self, scan: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        n, d, h, hd = self.n, self.d, self.h, self.hd
        x = torch.clamp(scan, 0.0, self.clip).reshape(n, self.p) * (1.0 / self.clip)  # (N, D)
        x = F.linear(x, self.embed_w, self.embed_b)  # (N, d)
        for m in self.enc:
            qkv = m.qkv(m.norm1(x)).reshape(n, 3, h, hd).permute(1, 2, 0, 3)  # (3, h, N, hd)
            q, k, v = torch.split(qkv, 1, dim=0)  # (1, h, N, hd) each
            att = torch.softmax(torch.matmul(q, k.transpose(2, 3)), dim=-1)  # (1, h, N, N)
            y = torch.matmul(att, v).permute(2, 0, 1, 3).reshape(n, d)  # (N, d)
            x = x + m.out(y)
            x = x + m.fc2(torch.relu(m.fc1(m.norm2(x))))
        mem = self.enc_norm(x)
        kv = self.kv(mem).reshape(n, 2 * len(self.dec), h, hd).permute(1, 2, 0, 3)  # (2L, h, N, hd)
        kvs = torch.split(kv, 1, dim=0)  # 2L x (1, h, N, hd)
        q = self.goal_embed(goal)  # (1, d)
        for i, m in enumerate(self.dec):
            qh = m.q(m.norm1(q)).reshape(1, h, 1, hd)
            att = torch.softmax(torch.matmul(qh, kvs[2 * i].transpose(2, 3)), dim=-1)  # (1, h, 1, N)
            y = torch.matmul(att, kvs[2 * i + 1]).reshape(1, d)
            q = q + m.out(y)
            q = q + m.fc2(torch.relu(m.fc1(m.norm2(q))))
        return self.head(self.dec_norm(q))  # (1, 2)


def export_onnx(model: nn.Module, beams: int, path: Optional[str] = None, dynamic_batch: bool = True,
                metadata: Optional[Dict[str, str]] = None) -> bytes:
    """Exports ``model`` to ONNX (opset 17, inputs ``scan`` (B, H), ``goal`` (B, 2), output ``action`` (B, 2)).

    Args:
        model: a network from :mod:`lics.learning.models` (put in eval mode here).
        beams: H.
        path: when given, the model is also written there (write-then-rename).
        dynamic_batch: a free batch dimension; ``False`` fixes batch 1 (a few graph nodes fewer).
        metadata: string key/values stored in the ONNX ``metadata_props`` (e.g. the checkpoint digest).

    Returns:
        The serialised ONNX model.
    """
    model = model.eval()
    args = _example_inputs(beams)
    axes = {"scan": {0: "batch"}, "goal": {0: "batch"}, "action": {0: "batch"}} if dynamic_batch else None
    bio = io.BytesIO()
    try:
        with warnings.catch_warnings(), torch.no_grad():
            warnings.simplefilter("ignore")
            torch.onnx.export(
                model, args, bio, dynamo=False, opset_version=ONNX_OPSET, input_names=["scan", "goal"],
                output_names=["action"], dynamic_axes=axes, do_constant_folding=True,
            )
    except Exception as exc:  # the exporter raises many types
        raise ExportError("ONNX export failed: %s" % exc) from exc
    data = _with_metadata(bio.getvalue(), metadata)
    if path:
        atomic_write_bytes(path, data)
    return data


def _with_metadata(data: bytes, metadata: Optional[Dict[str, str]]) -> bytes:
    """ONNX bytes with ``metadata`` added to the model's ``metadata_props``."""
    if not metadata:
        return data
    import onnx

    try:
        proto = onnx.load_from_string(data)
    except Exception as exc:  # protobuf's DecodeError and others
        raise ExportError("not an ONNX graph (%s)" % exc) from None
    for k, v in metadata.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = str(k), str(v)
    return proto.SerializeToString()


def runtime_graphs(model: nn.Module, beams: int, dynamic_batch: bool = False) -> List[Tuple[str, Callable[[], bytes]]]:
    """The ONNX graphs the run time may use for ``model``, fastest first: ``(kind, build)`` with ``build()`` giving
    the serialised graph (raising :class:`ExportError` when it cannot be built).

    Kinds: ``batch1-contrib`` (a pre-norm Transformer written with onnxruntime's contrib operators,
    :mod:`lics.learning.onnx_graph`), ``batch1`` (the traced :class:`Batch1Transformer`) and ``dynamic`` (the
    network traced as it is, with a free batch: the MLP, RNN and LSTM, or any network with ``dynamic_batch``).
    A caller keeps the first whose outputs agree with eager torch and falls back to the next.
    """
    if dynamic_batch:
        return [("dynamic", lambda: export_onnx(model.eval(), beams, dynamic_batch=True))]
    from lics.learning import onnx_graph

    graph, batch1 = inference_graph(model)
    traced = ("batch1" if batch1 else "dynamic", lambda: export_onnx(graph, beams, dynamic_batch=not batch1))
    if not onnx_graph.supports(model):
        return [traced]

    def contrib() -> bytes:
        try:
            return onnx_graph.build(model)
        except (ImportError, ValueError, AttributeError) as exc:
            raise ExportError("the contrib-operator graph cannot be written: %s" % exc) from exc

    return [("batch1-contrib", contrib), traced]


def first_usable_graph(graphs: List[Tuple[str, Callable[[], bytes]]],
                       attempt: Callable[[str, Callable[[], bytes], bool], Any], what: str) -> Tuple[str, Any]:
    """``(kind, attempt(kind, build, last))`` of the first of :func:`runtime_graphs`' ``graphs`` for which
    ``attempt`` succeeds; a failing graph is logged (naming ``what`` and the graph tried next) and the next one
    tried.

    Raises:
        ExportError: the last graph failed too (its error).
    """
    from lics.inference.artifact import ArtifactError

    for i, (kind, build) in enumerate(graphs):
        last = i + 1 == len(graphs)
        try:
            return kind, attempt(kind, build, last)
        except (ArtifactError, ExportError, RunnerError) as exc:
            if last:
                raise ExportError(str(exc)) from None
            log.warning("%s: ONNX graph %s not usable (%s); trying %s", what, kind, exc, graphs[i + 1][0])
    raise ExportError("%s: no ONNX graph to try" % what)


def export_torchscript(model: nn.Module, beams: int, path: Optional[str] = None) -> torch.jit.ScriptModule:
    """Traces, freezes and optimises ``model`` for inference; optionally saves it (write-then-rename)."""
    model = model.eval()
    args = _example_inputs(beams)
    try:
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            traced = torch.jit.trace(model, args)
            frozen = torch.jit.optimize_for_inference(torch.jit.freeze(traced))
    except Exception as exc:
        raise ExportError("TorchScript export failed: %s" % exc) from exc
    if path:
        tmp = path + ".tmp"
        torch.jit.save(frozen, tmp)
        os.replace(tmp, path)
    return frozen


class TorchRunner:
    """Eager torch (the reference)."""

    name = "torch"

    def __init__(self, model: nn.Module, beams: int) -> None:
        self.model = model.eval()

    def run(self, scan: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """``scan`` (B, H), ``goal`` (B, 2) float32 -> (B, 2) float32."""
        with torch.inference_mode():
            return self.model(torch.from_numpy(scan), torch.from_numpy(goal)).numpy()


def inference_graph(model: nn.Module) -> Tuple[nn.Module, bool]:
    """The module to export for single-sample inference and whether it is batch-1 only.

    A pre-norm Transformer becomes its :class:`Batch1Transformer`; other networks are exported as they are.
    """
    cfg = getattr(model, "cfg", None)
    if cfg is not None and cfg.arch == "transformer" and cfg.norm_first:
        return Batch1Transformer(model.eval()), True
    return model.eval(), False


class TorchScriptRunner(Batch1Mixin):
    """A traced, frozen and inference-optimised TorchScript graph (of the batch-1 graph when there is one)."""

    name = "torchscript"

    def __init__(self, model: nn.Module, beams: int, module: Optional[torch.jit.ScriptModule] = None,
                 batch1: bool = False) -> None:
        if module is None:
            graph, batch1 = inference_graph(model)
            module = export_torchscript(graph, beams)
        self.module = module
        self.batch1 = batch1

    def _one(self, scan: np.ndarray, goal: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            return self.module(torch.from_numpy(scan), torch.from_numpy(goal)).numpy()


class OnnxRunner(RuntimeOnnxRunner):
    """The run time's :class:`lics.inference.runners.OnnxRunner`, built from a torch model (exported in memory,
    the batch-1 graph when there is one) or from ONNX bytes."""

    def __init__(self, model: Optional[nn.Module], beams: int, onnx_bytes: Optional[bytes] = None,
                 threads: int = 1) -> None:
        self.graph = "given"
        if onnx_bytes is None:
            if model is None:
                raise ExportError("OnnxRunner needs a model or ONNX bytes")
            def load(kind: str, build: Callable[[], bytes], last: bool) -> None:
                RuntimeOnnxRunner.__init__(self, build(), threads=threads)
                if not last:  # a faster graph must agree with the network, else the next one
                    _verify(self, model, beams)

            self.graph, _ = first_usable_graph(runtime_graphs(model, beams), load, "the in-memory ONNX runner")
            return
        try:
            super().__init__(onnx_bytes, threads=threads)
        except RunnerError as exc:
            raise ExportError(str(exc)) from None


_RUNNERS: Dict[str, Callable[..., object]] = {
    "torch": TorchRunner,
    "torchscript": TorchScriptRunner,
    "onnx": OnnxRunner,
}


def available_backends() -> List[str]:
    """The back-ends that can run here (onnx needs onnxruntime)."""
    out = []
    for name in BACKENDS:
        if name == "onnx" and not onnxruntime_available():
            continue
        out.append(name)
    return out


def make_runner(model: nn.Module, beams: int, backend: str = "auto", verify: bool = True,
                onnx_bytes: Optional[bytes] = None):
    """Builds the runner for ``backend`` (``auto``: first of :data:`AUTO_ORDER` that builds and agrees).

    With ``verify`` the runner's output on random inputs must match eager torch within 1e-4, so a broken export
    never drives a robot; with ``auto`` a failing back-end is logged and the next one tried.

    Raises:
        ExportError: an unknown back-end, or the requested one cannot be built / disagrees with eager torch.
    """
    if backend != "auto" and backend not in _RUNNERS:
        raise ExportError("unknown inference back-end %r; known: auto, %s" % (backend, ", ".join(BACKENDS)))
    order = [b for b in AUTO_ORDER if b in available_backends()] if backend == "auto" else [backend]
    errors = []
    for name in order:
        try:
            if name == "onnx":
                runner = OnnxRunner(model, beams, onnx_bytes=onnx_bytes)
            else:
                runner = _RUNNERS[name](model, beams)
            if verify and name != "torch":
                _verify(runner, model, beams)
            return runner
        except ExportError as exc:
            if backend != "auto":
                raise
            log.warning("inference back-end %s unavailable (%s); trying the next", name, exc)
            errors.append("%s: %s" % (name, exc))
    raise ExportError("no inference back-end could be built: %s" % "; ".join(errors))


def _verify(runner, model: nn.Module, beams: int) -> None:
    scan, goal = _example_inputs(beams, batch=4)
    with torch.inference_mode():
        ref = model.eval()(scan, goal).numpy()
    got = np.concatenate([runner.run(scan[i:i + 1].numpy(), goal[i:i + 1].numpy()) for i in range(4)])
    err = float(np.max(np.abs(got - ref)))
    if not np.isfinite(err) or err > 1e-4:
        raise ExportError("%s back-end disagrees with eager torch (max abs error %.3g)" % (runner.name, err))


def time_runner(runner, beams: int, calls: int = 1000, warmup: int = 100) -> np.ndarray:
    """Latencies in µs ``(calls,)`` of single-sample calls (cycling through 64 random inputs)."""
    rng = np.random.default_rng(0)
    scans = (rng.random((64, 1, beams)) * 6.0).astype(np.float32)
    goals = rng.normal(size=(64, 1, 2)).astype(np.float32)
    goals /= np.linalg.norm(goals, axis=2, keepdims=True)
    for i in range(warmup):
        runner.run(scans[i % 64], goals[i % 64])
    out = np.empty(calls)
    for i in range(calls):
        t = time.perf_counter()
        runner.run(scans[i % 64], goals[i % 64])
        out[i] = time.perf_counter() - t
    return out * 1e6


def export_runtime(checkpoint: str, onnx_path: Optional[str] = None, dynamic_batch: bool = False) -> Dict[str, object]:
    """Writes the run-time artifact of a checkpoint: ``NAME.onnx`` and ``NAME.runtime.json`` beside it, and for a
    pre-norm Transformer the split form ``NAME.runtime.npz`` (:mod:`lics.inference.decoder`), which the run time
    prefers.

    The ONNX graph is checked on the manifest's probe inputs against eager torch before anything is written, so
    a broken export never reaches a robot. See :mod:`lics.inference.artifact` for what the run time verifies.

    Args:
        checkpoint: the ``.pt`` file (loaded and verified with :func:`lics.learning.checkpoint.load_checkpoint`).
        onnx_path: where to write the ONNX file; default ``NAME.onnx`` (the manifest is always
            ``<onnx stem>.runtime.json``, and names its checkpoint by its path relative to the manifest).
        dynamic_batch: export the batched graph instead of the (faster) batch-1 graph.

    The graph is the first of :func:`runtime_graphs` that builds and passes the probes (the contrib-operator graph
    of a pre-norm Transformer; the traced batch-1 graph when onnxruntime here cannot run it); the manifest and the
    ONNX metadata say which (``onnx.graph``).

    Returns:
        A summary: the written paths, the graph's batch and kind, the probes' largest difference from eager torch.

    Raises:
        CheckpointError: the checkpoint cannot be loaded (missing, tampered, non-finite weights).
        ExportError: the export fails or disagrees with eager torch.
    """
    from lics.inference.artifact import (
        MANIFEST_FORMAT,
        MANIFEST_VERSION,
        PROBE_ATOL,
        PROBE_COUNT,
        artifact_paths,
        check_probes,
        file_sha256,
        probe_inputs,
        split_path,
    )
    from lics.learning.checkpoint import load_checkpoint

    ck = load_checkpoint(checkpoint)
    beams = ck.config.beams
    onnx_path = onnx_path or artifact_paths(checkpoint)[1]
    man_path = artifact_paths(onnx_path)[2]
    spec = {"beams": int(beams), "laser_clip": float(ck.input_spec.laser_clip),
            "lookahead": float(ck.input_spec.lookahead)}
    scan, goal = probe_inputs(beams, PROBE_COUNT)
    with torch.inference_mode():
        expected = ck.model.eval()(torch.from_numpy(scan), torch.from_numpy(goal)).numpy().astype(np.float64)
    if not np.all(np.isfinite(expected)):
        raise ExportError("%s: eager torch gives non-finite outputs on the probe inputs; not exporting" % checkpoint)
    manifest = {  # all but the graph's own entry ("onnx"), which the loop below fills in
        "format": MANIFEST_FORMAT,
        "format_version": MANIFEST_VERSION,
        "arch": ck.config.arch,
        "input_spec": spec,
        "action_scale": {"max_v": float(ck.max_v), "max_w": float(ck.max_w)},
        "checkpoint": {"file": os.path.relpath(os.path.abspath(checkpoint), os.path.dirname(os.path.abspath(man_path))),
                       "sha256": file_sha256(checkpoint), "digest": ck.digest,
                       "git_commit": ck.meta.get("git_commit"), "created": ck.meta.get("created"),
                       "lics_version": ck.meta.get("lics_version")},
        "probes": {"count": PROBE_COUNT, "atol": PROBE_ATOL, "outputs": [[float(a) for a in row] for row in expected],
                   "inputs": "lics.inference.artifact.probe_inputs(beams, count)"},
    }
    def probe(kind: str, build: Callable[[], bytes], last: bool) -> Tuple[bytes, str, float]:
        batch = "1" if kind.startswith("batch1") else "dynamic"
        data = _with_metadata(build(), {
            "lics_checkpoint_digest": ck.digest, "arch": ck.config.arch, "batch": batch, "graph": kind,
            "max_v": repr(ck.max_v), "max_w": repr(ck.max_w), "beams": str(beams),
            "laser_clip": repr(spec["laser_clip"]), "lookahead": repr(spec["lookahead"]),
        })
        manifest["onnx"] = {"file": os.path.basename(onnx_path), "sha256": hashlib.sha256(data).hexdigest(),
                            "batch": batch, "graph": kind, "opset": ONNX_OPSET}
        return data, batch, check_probes(OnnxRunner(None, beams, onnx_bytes=data), manifest, onnx_path)

    # the fastest graph that onnxruntime runs as eager torch does
    kind, (data, batch, err) = first_usable_graph(runtime_graphs(ck.model, beams, dynamic_batch=dynamic_batch),
                                                  probe, checkpoint)
    split_file = split_path(onnx_path)
    split = _split_form(ck, manifest, split_file) if kind == "batch1-contrib" else None
    atomic_write_bytes(onnx_path, data)
    if split is not None:
        atomic_write_bytes(split_file, split)
    elif os.path.exists(split_file):  # a split form of an earlier export would not match this network
        os.remove(split_file)
    atomic_write_text(man_path, json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return {"onnx": onnx_path, "manifest": man_path, "batch": batch, "graph": kind, "probe_max_abs_error": err,
            "split": split_file if split is not None else None,
            "split_probe_max_abs_error": manifest["split"]["probe_max_abs_error"] if split is not None else None}


def _split_form(ck: Any, manifest: Dict[str, Any], path: str) -> Optional[bytes]:
    """The bytes of the split run-time form (:mod:`lics.inference.decoder`) of a pre-norm Transformer, checked
    on the manifest's probes, and its ``split`` manifest entry; ``None`` (logged) when it cannot be written or
    does not agree with eager torch (the run time then runs the complete graph)."""
    from lics.inference.artifact import ArtifactError, check_probes
    from lics.inference.decoder import SplitRunner, write_split
    from lics.learning import onnx_graph

    cfg = ck.config
    try:
        arrays, eps = onnx_graph.decoder_arrays(ck.model)
        data = write_split(onnx_graph.build(ck.model, encoder_only=True), arrays, eps)
        entry = {"file": os.path.basename(path), "sha256": hashlib.sha256(data).hexdigest(),
                 "graph": "batch1-contrib-encoder", "decoder": "numba", "layers": int(cfg.dec_layers),
                 "d_model": int(cfg.d_model), "heads": int(cfg.heads), "ffn": int(cfg.ffn)}
        manifest["split"] = entry
        entry["probe_max_abs_error"] = check_probes(SplitRunner(data, entry), manifest, path)
    except (ImportError, ValueError, ArtifactError, RunnerError) as exc:
        manifest.pop("split", None)
        log.warning("%s: no split run-time form (%s); the run time runs the complete graph", path, exc)
        return None
    return data

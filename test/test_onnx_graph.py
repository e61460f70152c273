"""The contrib-operator ONNX graph of the LiCS Transformer (lics.learning.onnx_graph): it computes what eager
torch does (float rounding apart) for several network shapes, ``lics export`` writes it and says so, and a
graph that onnxruntime cannot run or that disagrees falls back to the traced batch-1 graph."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest
import torch

from lics.data.features import InputSpec
from lics.inference.artifact import load_runtime_model, probe_inputs, read_manifest
from lics.inference.runners import OnnxRunner as RuntimeOnnxRunner
from lics.learning import export, onnx_graph
from lics.learning.checkpoint import save_checkpoint
from lics.learning.models import ModelConfig, build_model


def _model(seed=0, **cfg):
    """A network whose every weight (LayerNorms and the positional embedding included) is random."""
    torch.manual_seed(seed)
    model = build_model(ModelConfig(**cfg)).eval()
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return model


def _inputs(beams, count=16, seed=0):
    g = torch.Generator().manual_seed(seed)
    scan = torch.rand(count, beams, generator=g) * 7.0  # beyond laser_clip too: the graph clips
    goal = torch.nn.functional.normalize(torch.randn(count, 2, generator=g), dim=1)
    return scan.numpy(), goal.numpy()


def _ops(data: bytes):
    import onnx

    return {(n.domain, n.op_type) for n in onnx.load_from_string(data).graph.node}


@pytest.mark.parametrize("cfg", [
    {},
    {"heads": 2, "enc_layers": 1, "dec_layers": 1},
    {"heads": 8, "d_model": 64, "ffn": 128, "enc_layers": 2, "dec_layers": 2},
    {"beams": 360, "patches": 24, "laser_clip": 8.0},
])
def test_contrib_graph_agrees_with_eager_torch(cfg):
    model = _model(**cfg)
    beams = model.cfg.beams
    data = onnx_graph.build(model)
    ops = _ops(data)
    assert {("com.microsoft", "Attention"), ("com.microsoft", "SkipLayerNormalization")} <= ops
    runner = RuntimeOnnxRunner(data)
    assert runner.batch1
    for scan, goal in (_inputs(beams), probe_inputs(beams, 4)):
        with torch.inference_mode():
            ref = model(torch.from_numpy(scan), torch.from_numpy(goal)).numpy()
        got = runner.run(scan, goal)  # row by row: a batch-1 graph
        assert got.shape == ref.shape
        assert float(np.max(np.abs(got - ref))) < 1e-5


def test_only_pre_norm_transformers_have_the_contrib_graph():
    assert onnx_graph.supports(_model())
    for model in (_model(arch="mlp"), _model(arch="lstm"), _model(norm_first=False)):
        assert not onnx_graph.supports(model)
        with pytest.raises(ValueError, match="pre-norm LiCS Transformer"):
            onnx_graph.build(model)
        assert [kind for kind, _ in export.runtime_graphs(model, model.cfg.beams)] == ["dynamic"]
    assert [k for k, _ in export.runtime_graphs(_model(), 720)] == ["batch1-contrib", "batch1"]
    assert [k for k, _ in export.runtime_graphs(_model(), 720, dynamic_batch=True)] == ["dynamic"]


def _save(tmp_path, name="m.pt", **cfg):
    model = _model(**cfg)
    path = str(tmp_path / name)
    save_checkpoint(path, model, model.cfg, InputSpec(), 2.0, 3.14, data={"samples": 10}, training={"epochs": 1})
    return path


def test_export_writes_the_contrib_graph_and_names_it(tmp_path):
    import onnx

    path = _save(tmp_path)
    written = export.export_runtime(path)
    assert written["graph"] == "batch1-contrib" and written["batch"] == "1"
    assert written["probe_max_abs_error"] < 1e-5
    man = read_manifest(written["manifest"])
    assert man["onnx"]["graph"] == "batch1-contrib" and man["onnx"]["batch"] == "1"
    meta = {p.key: p.value for p in onnx.load(written["onnx"]).metadata_props}
    assert meta["graph"] == "batch1-contrib" and meta["lics_checkpoint_digest"] == man["checkpoint"]["digest"]
    desc, runner = load_runtime_model(path)  # the run time's checks: sha256, checkpoint, probes
    assert desc.arch == "transformer" and runner.batch1
    # the other architectures and the batched export keep the traced graph
    lstm = _save(tmp_path, "lstm.pt", arch="lstm")
    assert export.export_runtime(lstm)["graph"] == "dynamic"
    assert export.export_runtime(path, dynamic_batch=True)["graph"] == "dynamic"


def test_a_contrib_graph_that_disagrees_falls_back_to_the_traced_one(tmp_path, monkeypatch, caplog):
    real = onnx_graph.build

    def off_by_a_bit(model):  # a graph that runs but computes something else (a wrong head bias)
        import copy

        bad = copy.deepcopy(model)
        with torch.no_grad():
            bad.head.bias.add_(1e-3)
        return real(bad)

    monkeypatch.setattr(onnx_graph, "build", off_by_a_bit)
    path = _save(tmp_path)
    with caplog.at_level(logging.WARNING, logger="lics.learning.export"):
        written = export.export_runtime(path)
    assert written["graph"] == "batch1" and "ONNX graph batch1-contrib not usable" in caplog.text
    assert json.loads(open(written["manifest"]).read())["onnx"]["graph"] == "batch1"
    load_runtime_model(path)
    runner = export.OnnxRunner(_model(), 720)  # the torch-side runner falls back the same way
    assert runner.graph == "batch1"

    def unreadable(model):
        return b"not an onnx graph"

    monkeypatch.setattr(onnx_graph, "build", unreadable)
    assert export.export_runtime(path)["graph"] == "batch1"
    assert export.OnnxRunner(_model(), 720).graph == "batch1"
    monkeypatch.setattr(onnx_graph, "build", real)
    assert export.OnnxRunner(_model(), 720).graph == "batch1-contrib"

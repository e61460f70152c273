"""The contrib-operator ONNX graph of the LiCS Transformer (lics.learning.onnx_graph): it computes what eager
torch does (float rounding apart) for several network shapes, ``lics export`` writes it and says so, and a
graph that onnxruntime cannot run or that disagrees falls back to the traced batch-1 graph; the split run-time
form (the encoder graph + the numba decoder, lics.inference.decoder) computes the same, and the export writes it
only when it does."""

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

SHAPES = [  # network shapes every graph form is checked on
    {},
    {"heads": 2, "enc_layers": 1, "dec_layers": 1},
    {"heads": 8, "d_model": 64, "ffn": 128, "enc_layers": 2, "dec_layers": 2},
    {"beams": 360, "patches": 24, "laser_clip": 8.0},
]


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


@pytest.mark.parametrize("cfg", SHAPES)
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


# ------------------------------------------------------------------------------ the split run-time form ---
@pytest.mark.parametrize("cfg", SHAPES)
def test_split_form_agrees_with_eager_torch(cfg):
    """The encoder graph (onnxruntime) + the decoder kernel (numba) compute what eager torch does."""
    from lics.inference.decoder import SplitRunner, write_split

    model = _model(**cfg)
    c = model.cfg
    encoder = onnx_graph.build(model, encoder_only=True)
    assert ("com.microsoft", "Attention") in _ops(encoder)
    arrays, eps = onnx_graph.decoder_arrays(model)
    runner = SplitRunner(write_split(encoder, arrays, eps),
                         {"layers": c.dec_layers, "d_model": c.d_model, "heads": c.heads, "ffn": c.ffn})
    for scan, goal in (_inputs(c.beams), probe_inputs(c.beams, 4)):
        with torch.inference_mode():
            ref = model(torch.from_numpy(scan), torch.from_numpy(goal)).numpy()
        got = runner.run(scan, goal)
        assert got.shape == ref.shape and got.dtype == np.float32
        assert float(np.max(np.abs(got - ref))) < 1e-5


def test_the_encoder_graph_is_the_stream_before_the_last_layer_norm():
    model = _model()
    scan, _ = _inputs(720, count=1)
    got = RuntimeOnnxRunner(onnx_graph.build(model, encoder_only=True), inputs=("scan",), output="encoded")
    enc = got.session.run(["encoded"], {"scan": scan})[0]
    with torch.inference_mode():
        x = torch.clamp(torch.from_numpy(scan), 0.0, model.laser_clip) / model.laser_clip
        x = model.embed(x.reshape(1, model.patches, model.patch_size)) + model.pos
        for blk in model.encoder:
            x = blk(x, x)
    assert enc.shape == (36, 32) and float(np.max(np.abs(enc - x[0].numpy()))) < 1e-5
    with pytest.raises(ValueError, match="pre-norm LiCS Transformer"):
        onnx_graph.decoder_arrays(_model(norm_first=False))


def test_export_writes_the_split_form_and_the_run_time_prefers_it(tmp_path):
    from lics.inference.artifact import file_sha256, split_path

    path = _save(tmp_path)
    written = export.export_runtime(path)
    assert written["split"] == split_path(path) and written["split_probe_max_abs_error"] < 1e-5
    man = read_manifest(written["manifest"])
    assert man["split"]["sha256"] == file_sha256(written["split"])
    assert [man["split"][k] for k in ("layers", "d_model", "heads", "ffn")] == [3, 32, 4, 256]
    _, runner = load_runtime_model(path)
    _, whole = load_runtime_model(path, split=False)
    assert (runner.name, whole.name) == ("onnx+numba", "onnx")
    scan, goal = _inputs(720)
    assert float(np.max(np.abs(runner.run(scan, goal) - whole.run(scan, goal)))) < 1e-5
    # a batched export has no split form: the earlier one is removed, not left to mismatch
    assert export.export_runtime(path, dynamic_batch=True)["split"] is None
    assert "split" not in read_manifest(written["manifest"]) and not (tmp_path / "m.runtime.npz").exists()
    assert load_runtime_model(path)[1].name == "onnx"


def test_a_split_form_that_disagrees_is_not_written(tmp_path, monkeypatch, caplog):
    real = onnx_graph.decoder_arrays

    def off_by_a_bit(model):
        arrays, eps = real(model)
        arrays["head.b"] = arrays["head.b"] + 1e-3
        return arrays, eps

    monkeypatch.setattr(onnx_graph, "decoder_arrays", off_by_a_bit)
    path = _save(tmp_path)
    with caplog.at_level(logging.WARNING, logger="lics.learning.export"):
        written = export.export_runtime(path)
    assert written["split"] is None and written["graph"] == "batch1-contrib"
    assert "no split run-time form" in caplog.text and "differ from the exported ones" in caplog.text
    assert "split" not in read_manifest(written["manifest"])
    assert load_runtime_model(path)[1].name == "onnx"

"""LiCS networks, fused dropout, checkpoints (round trip, bad files), export back-ends and the LicsPolicy."""

from __future__ import annotations

import math
import pathlib
import pickle
import re

import numpy as np
import pytest
import torch

from lics.data.features import InputSpec
from lics.inference.artifact import ArtifactError
from lics.learning import fused
from lics.learning.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from lics.learning.export import ExportError, export_runtime, make_runner
from lics.learning.models import ARCHS, ModelConfig, ModelError, build_model, count_parameters
from lics.learning.policy import LicsPolicyError, make_lics
from lics.policies import make_policy
from lics.types import STOP, Action, Observation, Path, Pose2D, Scan, ScanSpec


def _inputs(b=3, beams=720, seed=0):
    g = torch.Generator().manual_seed(seed)
    scan = torch.rand(b, beams, generator=g) * 7.0
    goal = torch.nn.functional.normalize(torch.randn(b, 2, generator=g), dim=1)
    return scan, goal


@pytest.mark.parametrize("arch", ARCHS)
def test_every_arch_maps_batch_of_scans_and_goals_to_actions(arch):
    model = build_model(ModelConfig(arch=arch)).eval()
    scan, goal = _inputs(5)
    out = model(scan, goal)
    assert out.shape == (5, 2) and out.dtype == torch.float32
    assert torch.all(torch.isfinite(out))
    # one sample alone gives the same answer as inside a batch (no cross-sample leakage)
    assert torch.allclose(model(scan[2:3], goal[2:3]), out[2:3], atol=1e-5)


def test_transformer_has_about_130k_parameters_and_paper_shapes():
    cfg = ModelConfig()
    model = build_model(cfg)
    n = count_parameters(model)
    assert 120_000 <= n <= 140_000, n
    assert (cfg.patches, cfg.patch_size, cfg.d_model, cfg.heads, cfg.enc_layers, cfg.dec_layers, cfg.ffn) == (
        36, 20, 32, 4, 3, 3, 256)
    assert model.pos.shape == (1, 36, 32)  # trainable positional embedding, no class token
    assert model.pos.requires_grad


def test_scan_is_clipped_to_laser_clip_inside_the_network():
    model = build_model(ModelConfig()).eval()
    scan, goal = _inputs(2)
    far = scan.clone()
    far[far > 5.0] = 5.0
    assert torch.allclose(model(scan, goal), model(far, goal), atol=1e-6)


def test_dropout_active_only_in_training():
    model = build_model(ModelConfig())
    scan, goal = _inputs(8)
    model.train()
    assert not torch.allclose(model(scan, goal), model(scan, goal))
    model.eval()
    assert torch.equal(model(scan, goal), model(scan, goal))


@pytest.mark.parametrize("bad, match", [
    (dict(arch="cnn"), "arch"), (dict(beams=700), "multiple"), (dict(d_model=30), "heads"),
    (dict(dropout=1.0), "dropout"), (dict(laser_clip=-1.0), "laser_clip"),
])
def test_model_config_check_names_the_bad_value(bad, match):
    with pytest.raises(ModelError, match=match):
        ModelConfig(**bad).check()


def test_model_config_dict_round_trip_and_unknown_keys():
    cfg = ModelConfig(arch="mlp", mlp_hidden=(64, 32))
    assert ModelConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ModelError, match="unknown"):
        ModelConfig.from_dict({**cfg.to_dict(), "colour": "red"})


def test_fused_relu_dropout_statistics_gradient_and_seeding():
    fused.seed(3)
    x = torch.randn(200_000, requires_grad=True)
    y = fused.relu_dropout(x, 0.2)
    kept = y != 0
    pos = x > 0
    assert not torch.any(kept & ~pos)  # ReLU
    frac = kept[pos].float().mean().item()
    assert abs(frac - (1 - 51 / 256)) < 0.01
    scale = 1.0 / (1.0 - 51 / 256)
    assert torch.allclose(y[kept], x[kept] * scale)
    y.sum().backward()
    assert torch.allclose(x.grad, kept.float() * scale)
    fused.seed(3)
    assert torch.equal(fused.relu_dropout(x.detach(), 0.2), y.detach())
    z = fused.dropout(x.detach(), 0.5)
    assert abs((z != 0).float().mean().item() - 0.5) < 0.01
    assert torch.equal(fused.dropout(x, 0.5, training=False), x)


def test_fused_dropout_backward_recomputes_the_mask_and_ignores_thread_count():
    w = torch.randn(100_000, requires_grad=True)
    fused.seed(11)
    fused.set_threads(1)
    z = fused.dropout(w, 0.25)
    z.backward(torch.full_like(z, 3.0))
    kept = z != 0
    assert torch.equal(w.grad, kept.float() * 3.0 / 0.75)  # the mask forward used, recomputed from its key
    fused.seed(11)
    fused.set_threads(2)
    assert torch.equal(fused.dropout(w.detach(), 0.25), z.detach())
    # neighbouring elements and successive calls draw independent masks
    m = kept.float().numpy()
    assert abs(float(np.corrcoef(m[:-1], m[1:])[0, 1])) < 0.02
    m2 = (fused.dropout(w.detach(), 0.25) != 0).float().numpy()
    assert abs(float(np.corrcoef(m, m2)[0, 1])) < 0.02



def test_starting_the_kernels_keeps_torchs_thread_count():
    """numba's OpenMP pool starts with omp_set_num_threads(every core), which is torch's count too: started
    lazily it made ``lics train --threads 1`` run on every core. A fresh process, so the pool is not yet up."""
    import subprocess
    import sys

    code = ("import torch; torch.set_num_threads(1); from lics.learning import fused; fused.set_threads(1); "
            "fused.warmup(); x = torch.randn(10000, requires_grad=True); fused.relu_dropout(x, 0.2).sum()"
            ".backward(); print(torch.get_num_threads())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-1] == "1"

# ------------------------------------------------------------------------------------------------ checkpoints --
def _save(tmp_path, arch="transformer", name="m.pt", **cfg):
    torch.manual_seed(1)
    config = ModelConfig(arch=arch, **cfg)
    model = build_model(config).eval()
    path = str(tmp_path / name)
    save_checkpoint(path, model, config, InputSpec(), 2.0, 3.14, data={"samples": 10}, training={"epochs": 1})
    return path, model


def test_checkpoint_round_trip_gives_identical_outputs(tmp_path):
    path, model = _save(tmp_path)
    ck = load_checkpoint(path)
    scan, goal = _inputs(4)
    assert torch.equal(ck.model(scan, goal), model(scan, goal))
    assert (ck.max_v, ck.max_w) == (2.0, 3.14)
    assert ck.input_spec == InputSpec(720, 5.0, 2.0)
    assert ck.meta["data"] == {"samples": 10}
    assert ck.meta["git_commit"]
    raw = torch.load(path, weights_only=True)  # plain tensors and containers only
    assert set(raw) >= {"model_config", "state_dict", "input_spec", "action_scale", "normalisation", "digest"}


def test_missing_checkpoint_names_the_file(tmp_path):
    with pytest.raises(CheckpointError, match="nope.pt does not exist"):
        load_checkpoint(str(tmp_path / "nope.pt"))


def test_tampered_checkpoint_is_refused(tmp_path):
    path, _ = _save(tmp_path)
    raw = torch.load(path, weights_only=True)
    raw["state_dict"]["head.weight"] += 0.01
    torch.save(raw, path)
    with pytest.raises(CheckpointError, match="m.pt was modified"):
        load_checkpoint(path)
    raw = torch.load(path, weights_only=True)
    raw["action_scale"]["max_v"] = 20.0
    torch.save(raw, path)
    with pytest.raises(CheckpointError, match="modified"):
        load_checkpoint(path)


def test_truncated_and_foreign_files_are_refused(tmp_path):
    path, _ = _save(tmp_path)
    data = open(path, "rb").read()
    with open(path, "wb") as f:
        f.write(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="m.pt is not a readable torch checkpoint"):
        load_checkpoint(path)
    other = str(tmp_path / "weights.pt")
    torch.save({"w": torch.zeros(3)}, other)
    with pytest.raises(CheckpointError, match="not a LiCS checkpoint"):
        load_checkpoint(other)
    evil = str(tmp_path / "evil.pt")
    with open(evil, "wb") as f:
        pickle.dump({"format": "lics-checkpoint", "x": Action(1.0, 2.0)}, f, protocol=2)
    with pytest.raises(CheckpointError, match="evil.pt"):
        load_checkpoint(evil)


def test_checkpoint_of_another_architecture_is_refused(tmp_path):
    path, _ = _save(tmp_path, arch="lstm", name="lstm.pt")
    with pytest.raises(CheckpointError, match="lstm.pt is a 'lstm' checkpoint, expected architecture 'transformer'"):
        load_checkpoint(path, expect_arch="transformer")
    with pytest.raises(CheckpointError, match="lstm"):
        make_lics(2.0, 3.14, model=path, arch="transformer", backend="torch")
    export_runtime(path)
    with pytest.raises(ArtifactError, match="lstm.runtime.json is a 'lstm' model, expected architecture"):
        make_lics(2.0, 3.14, model=path, arch="transformer")
    # weights of one architecture under another's config: re-signed so only the shapes are wrong
    from lics.learning.checkpoint import checkpoint_digest

    raw = torch.load(path, weights_only=True)
    raw["model_config"] = ModelConfig().to_dict()
    raw["digest"] = checkpoint_digest(raw)
    torch.save(raw, path)
    with pytest.raises(CheckpointError, match="do not fit architecture 'transformer'"):
        load_checkpoint(path)


# ------------------------------------------------------------------------------------------------- back-ends --
@pytest.mark.parametrize("backend", ["onnx", "torchscript", "torch"])
def test_backends_agree_with_eager(backend):
    torch.manual_seed(0)
    model = build_model(ModelConfig()).eval()
    runner = make_runner(model, 720, backend=backend)  # verify=True checks 1e-4 agreement
    scan, goal = _inputs(1, seed=5)
    ref = model(scan, goal).detach().numpy()
    assert np.allclose(runner.run(scan.numpy(), goal.numpy()), ref, atol=1e-4)


def test_unknown_backend_is_an_error():
    with pytest.raises(ExportError, match="unknown inference back-end"):
        make_runner(build_model(ModelConfig()), 720, backend="tensorrt")


def test_lstm_exports_to_onnx():
    model = build_model(ModelConfig(arch="lstm")).eval()
    make_runner(model, 720, backend="onnx")


# ---------------------------------------------------------------------------------------------------- policy --
def _obs(ranges, plan=None, spec=None, pose=None):
    spec = spec or ScanSpec()
    pose = pose or Pose2D(0.0, 0.0, math.pi / 2)
    if plan is None:
        plan = Path(np.stack([np.zeros(100), np.linspace(0.0, 10.0, 100)], 1))
    return Observation(scan=Scan(np.asarray(ranges, dtype=np.float64), spec), pose=pose, plan=plan)


def test_lics_policy_from_checkpoint_path_alone(tmp_path):
    path, model = _save(tmp_path)
    policy = make_policy("lics", max_v=0.5, max_w=1.0, model=path, backend="torch")
    assert policy.name == "lics" and policy.backend == "torch"
    a = policy.act(_obs(np.full(720, 3.0)))
    assert isinstance(a, Action) and abs(a.v) <= 0.5 and abs(a.w) <= 1.0
    # the same numbers as the network on the same input, de-normalised by the checkpoint's scales
    from lics.data.features import model_input

    x = model_input(np.full(720, 3.0), 0.1, 30.0, _obs(np.full(720, 3.0)).plan, Pose2D(0, 0, math.pi / 2),
                    InputSpec())
    raw = model(torch.from_numpy(x.scan[None]), torch.from_numpy(x.goal[None])).detach().numpy()[0]
    assert a.v == pytest.approx(float(np.clip(raw[0] * 2.0, -0.5, 0.5)), abs=1e-5)
    assert a.w == pytest.approx(float(np.clip(raw[1] * 3.14, -1.0, 1.0)), abs=1e-5)


def test_lics_policy_stops_on_bad_input_and_resamples_other_lidars(tmp_path):
    path, _ = _save(tmp_path)
    policy = make_lics(2.0, 3.14, model=path, backend="torch")
    assert policy.act(_obs(np.full(720, 3.0), plan=Path(np.zeros((0, 2))))) == STOP  # empty plan
    assert policy.act(Observation(scan=Scan(np.zeros(0)), pose=Pose2D(), plan=None)) == STOP
    nan_scan = np.full(720, np.nan)
    assert isinstance(policy.act(_obs(nan_scan)), Action)  # NaN beams read as free, no exception
    hokuyo = ScanSpec(beams=1081)
    a = policy.act(_obs(np.full(1081, 2.0), spec=hokuyo))
    b = policy.act(_obs(np.full(720, 2.0)))
    assert a == b  # 1081 beams resampled to the model's 720
    assert policy.errors >= 2
    with pytest.raises(LicsPolicyError, match="unknown options"):
        make_lics(2.0, 3.14, model=path, colour="red")


# --------------------------------------------------------------------------------------------- shipped model --
SHIPPED = pathlib.Path(__file__).resolve().parents[1] / "models" / "lics.pt"


def test_shipped_checkpoint_records_its_config():
    assert SHIPPED.is_file(), "the package ships models/lics.pt"
    ckpt = load_checkpoint(str(SHIPPED), expect_arch="transformer")
    cfg = ckpt.config
    assert (cfg.arch, cfg.beams, cfg.patches, cfg.d_model, cfg.heads) == ("transformer", 720, 36, 32, 4)
    assert (cfg.enc_layers, cfg.dec_layers, cfg.ffn) == (3, 3, 256)
    assert ckpt.input_spec.laser_clip == 5.0 and ckpt.input_spec.lookahead == 2.0
    assert (ckpt.max_v, ckpt.max_w) == (2.0, 3.14)
    data = ckpt.meta["data"]
    assert data["worlds"] >= 200 and data["samples"] > 50000  # trained on the BARN train split
    trained_on = {int(re.search(r"world_(\d+)_", name).group(1)) for name in data["bag_names"]}
    assert len(trained_on) == data["worlds"]
    assert not trained_on & set(range(0, 300, 6)), "test50 worlds leaked into training"


# ------------------------------------------------------------------------------------ run-time artifact ---
def test_nan_weights_with_a_recomputed_digest_are_refused_at_load(tmp_path):
    from lics.learning.checkpoint import checkpoint_digest

    path, _ = _save(tmp_path)
    raw = torch.load(path, weights_only=True)
    name = sorted(raw["state_dict"])[3]
    raw["state_dict"][name][...] = float("nan")
    raw["digest"] = checkpoint_digest(raw)  # re-signed: only the weights are wrong
    torch.save(raw, path)
    with pytest.raises(CheckpointError, match=r"m.pt has non-finite weights \(NaN or inf in %s\)" % re.escape(name)):
        load_checkpoint(path)
    with pytest.raises(CheckpointError, match="non-finite weights"):
        export_runtime(path)


def test_export_writes_an_artifact_the_run_time_verifies(tmp_path):
    """``lics export`` output loads without torch objects, and a NaN planted in the ONNX graph or in the split form
    (with the manifest's sha256 recomputed, so only the probes can tell) is refused."""
    import hashlib
    import json

    import onnx
    from onnx import numpy_helper

    from lics.inference.artifact import load_runtime_model

    path, model = _save(tmp_path)
    written = export_runtime(path)
    desc, runner = load_runtime_model(path)
    scan, goal = _inputs(1, seed=3)
    assert np.allclose(runner.run(scan.numpy(), goal.numpy()), model(scan, goal).detach().numpy(), atol=1e-4)
    assert desc.digest == load_checkpoint(path).digest
    proto = onnx.load(written["onnx"])
    init = max(proto.graph.initializer, key=lambda t: int(np.prod(t.dims)))
    arr = numpy_helper.to_array(init).copy()
    arr.flat[0] = np.nan
    init.CopyFrom(numpy_helper.from_array(arr, init.name))
    data = proto.SerializeToString()
    with open(written["onnx"], "wb") as f:
        f.write(data)
    man = json.load(open(written["manifest"]))
    man["onnx"]["sha256"] = hashlib.sha256(data).hexdigest()
    json.dump(man, open(written["manifest"], "w"))
    with pytest.raises(ArtifactError, match="not finite .*refusing it"):
        load_runtime_model(path, split=False)
    # the same in the split form (its own sha256 recomputed): its probes refuse it
    import io

    z = dict(np.load(written["split"]))
    z["dec0.fc2.w"].flat[0] = np.nan
    buf = io.BytesIO()
    np.savez(buf, **z)
    open(written["split"], "wb").write(buf.getvalue())
    man["split"]["sha256"] = hashlib.sha256(buf.getvalue()).hexdigest()
    json.dump(man, open(written["manifest"], "w"))
    with pytest.raises(ArtifactError, match=r"m.runtime.npz: the network's output is not finite .*refusing it"):
        load_runtime_model(path)


def test_lics_train_writes_the_run_time_artifact_of_its_best_checkpoint(tmp_path):
    from lics.inference.artifact import artifact_paths, file_sha256, read_manifest
    from lics.learning.dataset import synthetic_dataset
    from lics.learning.train import TrainConfig, train

    out = str(tmp_path / "t.pt")
    summary = train(synthetic_dataset(64), out, ModelConfig(), TrainConfig(epochs=1, batch=32))
    man = read_manifest(artifact_paths(out)[2])
    assert man["checkpoint"]["sha256"] == file_sha256(out) and summary["runtime"]["onnx"].endswith("t.onnx")
    assert make_policy("lics", max_v=1.0, max_w=1.0, model=out).backend == "onnx+numba"

"""The trainer: schedule, a tiny run on a recorded bag that lowers the loss and drives a trial, resume, errors."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
import torch

from lics.barn import TrialConfig, run_trial
from lics.cli import main
from lics.data.reader import load_dataset
from lics.data.schema import BagMeta
from lics.data.writer import write_trial_bag
from lics.learning.checkpoint import load_checkpoint
from lics.learning.dataset import TensorData, synthetic_dataset
from lics.learning.models import ModelConfig, build_model
from lics.learning.train import TrainConfig, TrainError, evaluate, lr_at, output_paths, train
from lics.planning.base import StaticPlanner
from lics.policies import make_policy
from lics.world import generate_world


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory):
    """Bags of noisy goal-seeking runs in two generated worlds (a few hundred samples)."""
    d = tmp_path_factory.mktemp("demos")
    n = 0
    for i, seed in enumerate((3, 4, 5, 6)):
        world = generate_world(seed, index=i)
        steps = []
        cfg = TrialConfig(max_v=2.0, max_w=3.14, exec_noise=0.25, seed=seed, timeout=20.0)
        result = run_trial(world, make_policy("goal", max_v=1.5, max_w=2.0), StaticPlanner(), cfg, on_step=steps.append)
        write_trial_bag(str(d / ("world_%04d_a00.bag" % i)), steps,
                        BagMeta(expert="goal", world=world.name, world_index=i, noise_sigma=0.25, max_v=2.0, max_w=3.14,
                                success=result.success, collided=result.collided, steps=len(steps)))
        n += len(steps)
    assert n >= 100
    return str(d)


def test_schedule_warms_up_peaks_and_decays():
    cfg = TrainConfig(lr=1e-3, warmup=0.1, schedule="onecycle")
    lrs = [lr_at(s, 100, cfg) for s in range(100)]
    assert lrs[0] == pytest.approx(1e-4) and max(lrs) == pytest.approx(1e-3) and np.argmax(lrs) == 9
    assert lrs[-1] == pytest.approx(1e-6) and all(a >= b for a, b in zip(lrs[10:], lrs[11:]))
    assert lr_at(50, 100, TrainConfig(schedule="constant")) == 1e-3
    with pytest.raises(TrainError, match="schedule"):
        TrainConfig(schedule="step").check()


def test_tiny_training_lowers_the_loss_and_drives_a_trial(demo_dir, tmp_path):
    ds = load_dataset(demo_dir)
    out = str(tmp_path / "models" / "tiny.pt")
    cfg = TrainConfig(epochs=3, batch=32, lr=2e-3, val_frac=0.25, threads=1)
    torch.manual_seed(0)
    initial = evaluate(build_model(ModelConfig()), TensorData.from_dataset(ds, ds.action_scale()))[0]
    summary = train(ds, out, ModelConfig(), cfg, progress=False)
    hist = summary["history"]
    assert [h["epoch"] for h in hist] == [1, 2, 3]
    assert hist[-1]["train_loss"] < hist[0]["train_loss"] < initial * 1.5
    assert hist[-1]["val_loss"] is not None and np.isfinite(hist[-1]["val_loss"])
    paths = output_paths(out)
    for key in ("best", "last", "log", "png"):
        assert os.path.getsize(paths[key]) > 0, key
    log = json.load(open(paths["log"]))
    assert log["parameters"] == summary["parameters"] and len(log["history"]) == 3
    ck = load_checkpoint(out)
    assert ck.meta["data"]["samples"] == len(ds) and ck.meta["data"]["worlds"] == 4
    assert ck.meta["training"]["best_epoch"] == summary["best_epoch"]
    assert (ck.max_v, ck.max_w) == (2.0, 3.14)
    # the checkpoint alone drives a closed-loop trial
    policy = make_policy("lics", max_v=1.0, max_w=3.14, model=out)
    result = run_trial(generate_world(3, index=0), policy, StaticPlanner(), TrialConfig(max_v=1.0, timeout=5.0))
    assert result.steps > 10 and policy.errors == 0
    assert np.ptp(result.trajectory[:, 1]) > 0.05  # it moved


def test_resumed_training_equals_uninterrupted(tmp_path):
    ds = synthetic_dataset(300, worlds=3)
    cfg = TrainConfig(epochs=3, batch=64, val_frac=0.34, threads=1)
    mc = ModelConfig(d_model=16, ffn=32, enc_layers=1, dec_layers=1)
    full = train(ds, str(tmp_path / "a" / "m.pt"), mc, cfg, progress=False)
    part = train(ds, str(tmp_path / "b" / "m.pt"), mc, cfg, progress=False, stop_after=2)
    assert part["epochs_done"] == 2
    done = train(ds, str(tmp_path / "b" / "m.pt"), mc, cfg, progress=False, resume=True)
    assert [h["train_loss"] for h in done["history"]] == pytest.approx([h["train_loss"] for h in full["history"]],
                                                                       rel=1e-5)
    a = load_checkpoint(str(tmp_path / "a" / "m.last.pt")).model.state_dict()
    b = load_checkpoint(str(tmp_path / "b" / "m.last.pt")).model.state_dict()
    assert all(torch.allclose(a[k], b[k], atol=1e-5) for k in a)
    with pytest.raises(TrainError, match="other lr"):
        train(ds, str(tmp_path / "b" / "m.pt"), mc, TrainConfig(epochs=3, batch=64, val_frac=0.34, lr=0.1),
              progress=False, resume=True)
    with pytest.raises(TrainError, match="other data"):
        train(synthetic_dataset(200, worlds=3), str(tmp_path / "b" / "m.pt"), mc, cfg, progress=False, resume=True)


def test_init_starts_from_a_checkpoint_and_refuses_another_network(tmp_path):
    ds = synthetic_dataset(300, worlds=3)
    mc = ModelConfig(d_model=16, ffn=32, enc_layers=1, dec_layers=1)
    cfg = TrainConfig(epochs=2, batch=64, val_frac=0.34, threads=1)
    base = str(tmp_path / "base.pt")
    first = train(ds, base, mc, cfg, progress=False)
    # a fine-tuning run with a tiny learning rate starts where the checkpoint is, not from a fresh initialisation
    tiny = TrainConfig(epochs=1, batch=64, val_frac=0.34, threads=1, lr=1e-9, init=base)
    tuned = train(ds, str(tmp_path / "tuned.pt"), mc, tiny, progress=False)
    fresh = train(ds, str(tmp_path / "fresh.pt"), mc, TrainConfig(epochs=1, batch=64, val_frac=0.34, threads=1,
                                                                  lr=1e-9), progress=False)
    assert tuned["history"][0]["val_loss"] == pytest.approx(first["best_loss"], rel=1e-3)
    assert fresh["history"][0]["val_loss"] > 1.5 * first["best_loss"]
    a = load_checkpoint(base).model.state_dict()
    b = load_checkpoint(str(tmp_path / "tuned.pt")).model.state_dict()
    assert all(torch.allclose(a[k], b[k], atol=1e-6) for k in a)
    assert load_checkpoint(str(tmp_path / "tuned.pt")).meta["training"]["config"]["init"] == base
    with pytest.raises(TrainError, match=r"another model config: ffn=32 \(the run: 64\)"):
        train(ds, str(tmp_path / "other.pt"), ModelConfig(d_model=16, ffn=64, enc_layers=1, dec_layers=1), tiny,
              progress=False)
    with pytest.raises(TrainError, match="--init .*missing.pt"):
        train(ds, str(tmp_path / "other.pt"), mc, TrainConfig(epochs=1, threads=1, init=str(tmp_path / "missing.pt")),
              progress=False)


def test_init_cli_takes_the_checkpoints_architecture(tmp_path, capsys):
    ds = synthetic_dataset(200, worlds=2)
    base = str(tmp_path / "base.pt")
    train(ds, base, ModelConfig(d_model=16, ffn=32, enc_layers=1, dec_layers=1), TrainConfig(epochs=1, threads=1),
          progress=False)
    npz = str(tmp_path / "d.npz")
    ds.save(npz)
    out = str(tmp_path / "ft.pt")
    assert main(["train", "--data", npz, "--init", base, "--epochs", "1", "--lr", "1e-4", "--out", out,
                 "--threads", "1", "--no-progress"]) == 0
    assert load_checkpoint(out).config.to_dict() == load_checkpoint(base).config.to_dict()
    capsys.readouterr()
    assert main(["train", "--data", npz, "--init", str(tmp_path / "nope.pt"), "--out", out, "--no-progress"]) == 2
    assert "--init %s: no such checkpoint" % (tmp_path / "nope.pt") in capsys.readouterr().err


@pytest.mark.parametrize("arch", ["mlp", "lstm"])
def test_ablations_train_the_same_way(arch, tmp_path):
    ds = synthetic_dataset(200, worlds=2)
    s = train(ds, str(tmp_path / ("%s.pt" % arch)), ModelConfig(arch=arch), TrainConfig(epochs=1, batch=100,
                                                                                         threads=1), progress=False)
    assert s["arch"] == arch and load_checkpoint(str(tmp_path / ("%s.pt" % arch)), expect_arch=arch)


def test_train_and_dataset_cli(demo_dir, tmp_path, capsys):
    npz = str(tmp_path / "d.npz")
    assert main(["dataset", "--data", demo_dir, "--out", npz, "--workers", "1", "--no-progress"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["bags"] == 4 and info["samples"] > 100
    out = str(tmp_path / "cli.pt")
    assert main(["train", "--data", npz, "--epochs", "1", "--batch", "128", "--out", out, "--threads", "1",
                 "--no-progress", "--model-opt", "d_model=16", "--model-opt", "ffn=32"]) == 0
    assert load_checkpoint(out).config.d_model == 16
    capsys.readouterr()
    # two data sets at once (e.g. A*-plan and static-plan demonstrations): twice the samples, worlds held out
    # of both, and the checkpoint names its validation worlds (for closed-loop validation on them)
    two = str(tmp_path / "two.pt")
    assert main(["train", "--data", npz, "--data", demo_dir, "--epochs", "1", "--batch", "128", "--out", two,
                 "--threads", "1", "--no-progress", "--model-opt", "d_model=16", "--model-opt", "ffn=32"]) == 0
    summary = json.loads(capsys.readouterr().out)
    data = load_checkpoint(two).meta["data"]
    assert summary["data"]["samples"] == 2 * info["samples"] and data["bags"] == 8
    assert data["val_worlds"] and all(w.startswith("world_") for w in data["val_worlds"])
    assert main(["train", "--data", str(tmp_path / "nothing"), "--out", out, "--no-progress"]) == 2
    assert "--data %s: no such file or folder" % (tmp_path / "nothing") in capsys.readouterr().err

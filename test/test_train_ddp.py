"""Training under torchrun: two gloo processes give the single-process losses; rank 0 alone writes files."""

from __future__ import annotations

import json
import os

import pytest

from lics.cli import main
from lics.learning import distributed
from lics.learning.dataset import synthetic_dataset
from lics.learning.models import ModelConfig
from lics.learning.train import TrainConfig, train

# The same global batches in the same order: only float summation order differs (observed ~1e-7 relative for this model;
# docs/cluster.md: up to 8e-5 for the default Transformer, whose threads sum in another order).
LOSS_RTOL = 1e-4


def test_two_processes_match_one_process_with_the_same_global_batch(tmp_path, capsys):
    data = tmp_path / "demos.npz"
    ds = synthetic_dataset(500, beams=720, worlds=4)
    ds.save(str(data), key="synthetic")
    common = ["--data", str(data), "--epochs", "1", "--batch", "64", "--threads", "1", "--no-progress",
              "--model-opt", "dropout=0", "--model-opt", "d_model=32", "--device", "cpu"]
    ddp_out = tmp_path / "ddp" / "m.pt"
    assert main(["train"] + common + ["--out", str(ddp_out), "--nproc-per-node", "2"]) == 0
    capsys.readouterr()

    mc = ModelConfig.from_dict({**ModelConfig().to_dict(), "dropout": 0.0, "d_model": 32})
    one = train(ds, str(tmp_path / "one" / "m.pt"), mc, TrainConfig(epochs=1, batch=64, threads=1, device="cpu"),
                progress=False)
    log = json.load(open(str(ddp_out)[:-3] + ".log.json"))
    assert log["ranks"] == 2
    h2, h1 = log["history"][0], one["history"][0]
    assert h2["train_loss"] == pytest.approx(h1["train_loss"], rel=LOSS_RTOL)
    assert h2["val_loss"] == pytest.approx(h1["val_loss"], rel=LOSS_RTOL)
    written = sorted(os.listdir(ddp_out.parent))  # one set of files: rank 1 wrote nothing beside rank 0
    assert written == ["m.last.pt", "m.log.json", "m.loss.png", "m.onnx", "m.pt", "m.runtime.json", "m.runtime.npz"]


def test_shards_cover_a_batch_once_and_bad_env_is_an_error(monkeypatch):
    for n in (1, 63, 64, 65):
        parts = [distributed.shard(n, distributed.DistContext(r, 3, r, 3)) for r in range(3)]
        assert sum(len(range(n)[p]) for p in parts) == n and parts[0].start == 0 and parts[-1].stop == n
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    assert distributed.from_env() == distributed.DistContext()
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setenv("RANK", "2")
    with pytest.raises(distributed.DistError, match="RANK=2, WORLD_SIZE=2"):
        distributed.from_env()
    monkeypatch.setenv("RANK", "x")
    with pytest.raises(distributed.DistError, match="RANK='x' is not an integer"):
        distributed.from_env()
    assert main(["train", "--data", "none.npz", "--out", "m.pt", "--nproc-per-node", "0"]) == 2

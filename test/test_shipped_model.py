"""The shipped model: ``models/lics.pt`` loads through ``LicsPolicy`` with its recorded config and drives."""

from __future__ import annotations

import pathlib
import re

import pytest

from lics.barn import TrialConfig, run_trial
from lics.learning.checkpoint import load_checkpoint
from lics.planning.base import make_planner
from lics.policies import make_policy
from lics.ros.worlds import scene_world
from lics.world import generate_world

MODEL = pathlib.Path(__file__).resolve().parents[1] / "models" / "lics.pt"


def test_shipped_checkpoint_records_its_config():
    assert MODEL.is_file(), "the package ships models/lics.pt"
    ckpt = load_checkpoint(str(MODEL), expect_arch="transformer")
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


def test_shipped_model_reaches_the_goal_in_an_open_world():
    policy = make_policy("lics", max_v=1.4, max_w=3.14, model=str(MODEL))
    assert policy.name == "lics"
    result = run_trial(scene_world("empty"), policy, make_planner("static"), TrialConfig(max_v=1.4, seed=0))
    assert result.success, result.out_line()


@pytest.mark.parametrize("seed,planner", [(11, "astar"), (12, "static")])
def test_shipped_model_crosses_a_generated_world(seed, planner):
    policy = make_policy("lics", max_v=1.4, max_w=3.14, model=str(MODEL))
    result = run_trial(generate_world(seed), policy, make_planner(planner), TrialConfig(max_v=1.4, seed=seed))
    assert result.success and not result.collided, result.out_line()
    assert result.nav_metric > 0.4 and result.steps > 10


def test_the_fast_bench_of_the_shipped_chain_crosses_its_worlds(tmp_path):
    """``lics bench --fast`` (4 generated worlds, 1 trial) with LiCS as shipped: model, escape memory, guided
    recovery, through the safety layer — the CI variant of the model card's experiments."""
    import json

    from lics.cli import main

    out = tmp_path / "fast"
    rc = main(["bench", "--fast", "--policy", "lics", "--policy-opt", "lics:model=%s" % MODEL, "--speeds",
               "1.4,2.0", "--safety", "on", "--out", str(out), "--no-progress"])
    assert rc == 0
    doc = json.loads((out / "results.json").read_text())
    assert len(doc["trials"]) == 8
    assert not any(t["collided"] for t in doc["trials"])
    assert sum(t["success"] for t in doc["trials"]) >= 7, [t["out_line"] for t in doc["trials"]]

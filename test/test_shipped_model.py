"""The shipped model: ``models/lics.pt`` loads through ``LicsPolicy`` with its recorded config and drives.

Torch-free (also run by the Python 3.8 job); the checkpoint's own record is checked in ``test_models.py``."""

from __future__ import annotations

import pathlib

import pytest

from lics.barn import TrialConfig, run_trial
from lics.inference.artifact import load_runtime_model
from lics.planning.base import make_planner
from lics.policies import make_policy
from lics.ros.worlds import scene_world
from lics.world import generate_world

MODEL = pathlib.Path(__file__).resolve().parents[1] / "models" / "lics.pt"


def test_shipped_artifact_records_its_config():
    """What the run time reads (no torch): the manifest beside the checkpoint."""
    assert MODEL.is_file(), "the package ships models/lics.pt"
    desc, _ = load_runtime_model(str(MODEL), expect_arch="transformer")
    assert desc.input_spec.laser_clip == 5.0 and desc.input_spec.lookahead == 2.0
    assert (desc.max_v, desc.max_w) == (2.0, 3.14)


@pytest.mark.parametrize("name", ["lics", "lics_sigma0"])
def test_shipped_transformers_run_their_contrib_operator_graph_here(name):
    """The shipped Transformers' ONNX graphs use onnxruntime's contrib operators (Attention,
    SkipLayerNormalization): they load and reproduce eager torch's probe outputs under this onnxruntime (the Python
    3.8 job runs this at the run-time floor, onnxruntime 1.19.2)."""
    from lics.inference.artifact import artifact_paths, check_probes, read_manifest

    model = MODEL.parent / (name + ".pt")
    man = read_manifest(artifact_paths(str(model))[2])
    assert man["onnx"]["graph"] == "batch1-contrib" and man["onnx"]["batch"] == "1"
    _, runner = load_runtime_model(str(model), expect_arch="transformer")
    assert runner.batch1
    assert check_probes(runner, man, name) < 1e-5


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

"""Run-time chains: named compositions of layers around the network, and the safety check as a layer."""

from __future__ import annotations

import os

import numpy as np
import pytest

from lics.policies import make_policy
from lics.runtime import CHAINS, ChainError, SafetyLayer, make_chain
from lics.runtime.chains import build_layers
from lics.runtime.safety import PAPER_SAFETY
from lics.types import Action, Observation, Path, Pose2D, Scan

MODEL = os.path.join(os.path.dirname(__file__), "..", "models", "lics.pt")


class _Forward:
    name = "forward"
    guide_plan = np.zeros((2, 2))

    def __init__(self):
        self.resets = 0

    def reset(self):
        self.resets += 1

    def act(self, obs):
        return Action(1.5, 0.0)


def _obs(ranges):
    return Observation(scan=Scan(np.asarray(ranges, dtype=np.float64)), pose=Pose2D(0, 0, 0), velocity=Action(0, 0),
                       plan=Path(np.array([[0.0, 0.0], [5.0, 0.0]])), goal=np.array([5.0, 0.0]), stamp=0.0)


def test_safety_layer_passes_a_free_command_and_stops_one_into_a_wall():
    layer = SafetyLayer(_Forward())
    assert layer.name == "forward" and layer.guide_plan is not None
    free = np.full(720, 4.0)  # returns all round, 4 m away (a scan with none is a blind sensor: stop)
    assert layer.act(_obs(free)) == Action(1.5, 0.0)
    wall = free.copy()
    wall[340:380] = 0.35  # a return 0.4 m ahead of base_link, straight on
    out = layer.act(_obs(wall))
    assert out.v < 1.5 and layer.interventions == 1
    assert PAPER_SAFETY.steer_range == 0.0  # the paper's check never steers
    layer.reset()
    assert layer.inner.resets == 1 and layer.interventions == 0


def test_chains_are_named_and_refuse_contradicting_options():
    assert {"paper", "paper_safety", "shipped"} <= set(CHAINS)
    assert CHAINS["paper"].safety is None and not CHAINS["paper"].escape and not CHAINS["paper"].recovery
    assert CHAINS["paper_safety"].safety.steer_range == 0.0
    assert CHAINS["shipped"].escape and CHAINS["shipped"].recovery and CHAINS["shipped"].safety is None
    with pytest.raises(ChainError, match="unknown chain"):
        make_chain("turbo", 1.0, 1.0)
    with pytest.raises(ChainError, match="fixes escape"):
        make_chain("paper", 1.0, 1.0, escape=True)


def test_build_layers_composes_in_one_order():
    assert [layer.name for layer in build_layers("shipped")] == ["guide", "recovery", "motion"]
    assert [layer.name for layer in build_layers("nomotion")] == ["guide", "recovery"]
    assert build_layers("paper") == []
    assert [layer.name for layer in build_layers("paper_safety")] == ["safety"]
    assert [layer.name for layer in build_layers("norecovery")] == ["guide"]
    rec = build_layers("unguided")[1]
    assert rec.guide is not None and not rec.recovery.config.guided


@pytest.mark.skipif(not os.path.exists(MODEL), reason="models/lics.pt is not in this checkout")
def test_paper_rows_build_the_network_with_their_layers():
    alone = make_policy("lics_paper", max_v=1.4, max_w=3.14, model=MODEL)
    assert alone.name == "lics_paper" and alone.escape is None and alone.recovery is None and alone.layers == []
    checked = make_policy("lics_paper_safety", max_v=1.4, max_w=3.14, model=MODEL)
    assert checked.name == "lics_paper_safety" and [layer.name for layer in checked.layers] == ["safety"]
    assert checked.layers[0].check.config.steer_range == 0.0
    shipped = make_policy("lics", max_v=1.4, max_w=3.14, model=MODEL)
    assert shipped.chain_name == "shipped" and shipped.escape is not None and shipped.recovery is not None
    named = make_policy("lics", max_v=1.4, max_w=3.14, model=MODEL, chain="reactive")
    assert named.layers == [] and named.chain_name == "reactive"
    from lics.learning.policy import LicsPolicyError

    with pytest.raises(LicsPolicyError, match="chain='paper' sets the layers"):
        make_policy("lics", max_v=1.4, max_w=3.14, model=MODEL, chain="paper", escape="false")
    with pytest.raises(ChainError, match="unknown chain"):
        make_policy("lics", max_v=1.4, max_w=3.14, model=MODEL, chain="turbo")


@pytest.mark.skipif(not os.path.exists(MODEL), reason="models/lics.pt is not in this checkout")
def test_the_paper_safety_row_never_collides_where_the_network_alone_does():
    """The in-chain check (steering off) keeps the robot off a wall across the straight plan."""
    from lics.barn import TrialConfig, run_trial
    from lics.planning.base import make_planner
    from lics.ros.worlds import scene_world

    world = scene_world("wall")
    cfg = TrialConfig(max_v=1.4, seed=0, timeout=15.0)
    checked = run_trial(world, make_policy("lics_paper_safety", max_v=1.4, max_w=3.14, model=MODEL),
                        make_planner("straight"), cfg)
    assert not checked.collided, checked.out_line()

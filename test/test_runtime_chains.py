"""Run-time chains: named compositions of layers around the network, and the safety check as a layer."""

from __future__ import annotations

import os

import numpy as np
import pytest

from lics.policies import make_policy
from lics.runtime import CHAINS, ChainError, SafetyLayer, make_chain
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
    free = np.full(720, np.inf)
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


@pytest.mark.skipif(not os.path.exists(MODEL), reason="models/lics.pt is not in this checkout")
def test_paper_rows_build_the_network_with_their_layers():
    alone = make_policy("lics_paper", max_v=1.4, max_w=3.14, model=MODEL)
    assert alone.name == "lics_paper" and alone.escape is None and alone.recovery is None
    checked = make_policy("lics_paper_safety", max_v=1.4, max_w=3.14, model=MODEL)
    assert isinstance(checked, SafetyLayer) and checked.name == "lics_paper_safety"
    assert checked.inner.escape is None and checked.inner.recovery is None
    shipped = make_chain("shipped", 1.4, 3.14, model=MODEL)
    assert shipped.escape is not None and shipped.recovery is not None

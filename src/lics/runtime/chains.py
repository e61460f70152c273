"""Named compositions of run-time layers around the LiCS network: one place that says what each row runs.

:data:`CHAINS` names each composition; :func:`build_layers` turns one into the layers
(:mod:`lics.runtime.layers`) that :class:`lics.learning.policy.LicsPolicy` runs around the network, in order:
the guide (before the network), then the stall recovery with the blind-side memory, then a safety check.
``lics`` takes ``chain=NAME`` (``lics bench --policy-opt lics:chain=paper``; default ``shipped``), and the
``lics_paper`` / ``lics_paper_safety`` entries of :mod:`lics.policies` are two chains under their own policy
names, so a benchmark's results carry their row name (``lics bench --policy lics_paper,lics_paper_safety``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Union

from lics.runtime.safety import PAPER_SAFETY
from lics.safety import SafetyConfig

__all__ = [
    "CHAINS",
    "Chain",
    "ChainError",
    "build_layers",
    "chain_names",
    "get_chain",
    "make_chain",
    "make_lics_paper",
    "make_lics_paper_safety",
]


class ChainError(ValueError):
    """Unknown chain name, or options that contradict the chain."""


@dataclass(frozen=True)
class Chain:
    """The layers of one chain.

    Attributes:
        escape: the guide (escape memory: an A* path on a costmap of the scans when progress stalls).
        recovery: the stall recovery with the blind-side memory.
        guided_recovery: recoveries drive toward the escape memory's way out.
        safety: a safety check run inside the chain (None: none; the shipped steering check runs downstream).
        description: one line for tables and ``--help``.
        motion: the motion layer (:mod:`lics.runtime.motion`): the local goal from the pose predicted through the
            latency, and the braking governor (after the recovery).
    """

    escape: bool
    recovery: bool
    guided_recovery: bool
    safety: Optional[SafetyConfig]
    description: str
    motion: bool = False


CHAINS: Dict[str, Chain] = {
    "paper": Chain(False, False, False, None, "the network alone (the paper's Table I configuration)"),
    "paper_safety": Chain(False, False, False, PAPER_SAFETY,
                          "the network + the paper's safety check (slow down, rotate, back up or stop; no steering)"),
    "shipped": Chain(True, True, True, None, "the network + guide, stall recovery, blind-side memory, motion "
                     "prediction and braking governor (lics)", motion=True),
    "nomotion": Chain(True, True, True, None, "shipped without the motion layer (the shipped chain up to 0.x of "
                      "2026-12-21: guide, stall recovery and blind-side memory)"),
    "norecovery": Chain(True, False, False, None, "shipped without the stall recovery"),
    "reactive": Chain(False, False, False, None, "shipped without guide and recovery (= paper)"),
    "unguided": Chain(True, True, False, None, "shipped with the unguided (rotate / back up) recovery"),
}


def chain_names() -> List[str]:
    return sorted(CHAINS)


def get_chain(name: str) -> Chain:
    """The chain named ``name``.

    Raises:
        ChainError: no such chain.
    """
    try:
        return CHAINS[name]
    except KeyError:
        raise ChainError("unknown chain %r; known: %s" % (name, ", ".join(chain_names()))) from None


def build_layers(chain: Union[str, Chain], background_replan: bool = False, dynamics: Any = None,
                 motion_options: Optional[Dict[str, Any]] = None) -> List[Any]:
    """The layers of ``chain`` (a name or a :class:`Chain`), in the order they run.

    Args:
        chain: what to build.
        background_replan: the guide searches in a worker thread (``lics_node``: the control step never waits
            for an A* search); off in simulation, where it must be deterministic.
        dynamics: the motion layer's model of the robot (a :mod:`lics.sim.dynamics` profile name or
            :class:`~lics.sim.dynamics.Dynamics`; default ``gazebo``).
        motion_options: keyword arguments of :class:`lics.runtime.motion.MotionLayer` (pace, governor).
    """
    from lics.runtime.layers import CheckLayer, GuideLayer, RecoveryLayer

    c = get_chain(chain) if isinstance(chain, str) else chain
    layers: List[Any] = []
    guide = None
    if c.escape:
        from lics.experts.fsmt import FsmtConfig
        from lics.runtime.guide import EscapeMemory

        guide = GuideLayer(EscapeMemory(FsmtConfig().escape_config(), background=background_replan))
        layers.append(guide)
    if c.recovery:
        from lics.runtime.recovery import StallConfig, StallRecovery

        layers.append(RecoveryLayer(StallRecovery(StallConfig(guided=bool(c.guided_recovery))), guide))
    if c.motion:
        from lics.runtime.motion import MotionLayer, MotionModel

        layers.append(MotionLayer(MotionModel(dynamics), **(motion_options or {})))
    if c.safety is not None:
        layers.append(CheckLayer(c.safety))
    return layers


def make_chain(name: str, max_v: float, max_w: float, **options: Any) -> Any:
    """The LiCS policy of chain ``name`` for a trial's limits (see :data:`CHAINS`); ``options`` go to
    :func:`lics.learning.policy.make_lics` (``model``, ``backend``, ``lookahead``, ...)."""
    get_chain(name)
    clash = sorted(set(options) & {"escape", "recovery", "guided_recovery", "chain", "motion"})
    if clash:
        raise ChainError("chain %r fixes %s; pick another chain instead of overriding them" % (name, ", ".join(clash)))
    from lics.learning.policy import make_lics

    return make_lics(max_v=max_v, max_w=max_w, chain=name, **options)


def _named(chain: str, label: str):
    def factory(max_v: float, max_w: float, **options: Any) -> Any:
        policy = make_chain(chain, max_v, max_w, **options)
        try:
            policy.name = label
        except AttributeError:  # pragma: no cover
            pass
        return policy

    factory.__name__ = "make_" + label
    factory.__doc__ = "Factory registered as ``%s``: chain ``%s`` (%s)." % (label, chain, CHAINS[chain].description)
    return factory


make_lics_paper = _named("paper", "lics_paper")
make_lics_paper_safety = _named("paper_safety", "lics_paper_safety")

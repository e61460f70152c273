"""Named compositions of run-time layers around the LiCS network: one place that says what each row runs.

``make_chain(name, max_v, max_w, **options)`` builds the chain's policy; the ``lics_paper`` /
``lics_paper_safety`` entries of :mod:`lics.policies` are two of them, so a benchmark names them as policies
(``lics bench --policy lics_paper,lics_paper_safety,lics``) and their results carry their own row name.
Options other than the chain's own (``model``, ``backend``, ``lookahead``, ...) go to the network
(:func:`lics.learning.policy.make_lics`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, List, Optional

from lics.safety import SafetyConfig

__all__ = ["CHAINS", "Chain", "ChainError", "chain_names", "make_chain", "make_lics_paper", "make_lics_paper_safety"]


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
    """

    escape: bool
    recovery: bool
    guided_recovery: bool
    safety: Optional[SafetyConfig]
    description: str


CHAINS: Dict[str, Chain] = {
    "paper": Chain(False, False, False, None, "the network alone (the paper's Table I configuration)"),
    "paper_safety": Chain(False, False, False, SafetyConfig(steer_range=0.0),
                          "the network + the paper's safety check (slow down, rotate, back up or stop; no steering)"),
    "shipped": Chain(True, True, True, None, "the network + guide, stall recovery and blind-side memory (lics)"),
    "norecovery": Chain(True, False, False, None, "shipped without the stall recovery"),
    "reactive": Chain(False, False, False, None, "shipped without guide and recovery (= paper)"),
    "unguided": Chain(True, True, False, None, "shipped with the unguided (rotate / back up) recovery"),
}


def chain_names() -> List[str]:
    return sorted(CHAINS)


def make_chain(name: str, max_v: float, max_w: float, **options: Any) -> Any:
    """The policy of chain ``name`` for a trial's limits (see :data:`CHAINS`)."""
    try:
        chain = CHAINS[name]
    except KeyError:
        raise ChainError("unknown chain %r; known: %s" % (name, ", ".join(chain_names()))) from None
    clash = sorted(set(options) & {"escape", "recovery", "guided_recovery"})
    if clash:
        raise ChainError("chain %r fixes %s; pick another chain instead of overriding them" % (name, ", ".join(clash)))
    from lics.learning.policy import make_lics

    policy = make_lics(max_v=max_v, max_w=max_w, escape=chain.escape, recovery=chain.recovery,
                       guided_recovery=chain.guided_recovery, **options)
    if chain.safety is None:
        return policy
    from lics.runtime.safety import SafetyLayer

    return SafetyLayer(policy, chain.safety)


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

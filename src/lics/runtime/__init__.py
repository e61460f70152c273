"""The run-time layers around a local planner, composed by name (:mod:`lics.runtime.chains`).

A *chain* is a named composition of layers around the LiCS network; every row of the report's tables is one:

- ``paper``: the network alone (the paper's Table I configuration: no safety check, no memory);
- ``paper_safety``: the network + the paper's safety check (linear / radial ROI; when unsafe: slow down,
  rotate in place, back up or stop; no steering) — :class:`lics.runtime.safety.SafetyLayer`;
- ``shipped``: the network with the escape memory (guide), the stall recovery and the blind-side memory, as
  ``lics`` ships (its steering safety check runs downstream: the nodelet, or ``lics bench --safety on``);
- ablations of the shipped chain: ``norecovery``, ``reactive`` (neither memory nor recovery), ``unguided``.
"""

from __future__ import annotations

from lics.runtime.chains import CHAINS, ChainError, chain_names, make_chain
from lics.runtime.safety import PAPER_SAFETY, SafetyLayer

__all__ = ["CHAINS", "PAPER_SAFETY", "ChainError", "SafetyLayer", "chain_names", "make_chain"]

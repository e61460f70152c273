"""Escape memory: a light, shared way out of the loops and dead ends a reactive local planner falls into.

Following the *static* straight plan through BARN's maze-like worlds, any purely reactive planner (the published
FSMT, and the LiCS network that imitates it) can circle in front of a wall forever: the goal bearing pulls it
back into the same pocket. :class:`EscapeMemory` watches progress toward the plan's end; when the distance has
not shrunk by ``progress_min`` within ``progress_window`` (or the planner reports a stuck event, e.g. FSMT's
recovery), it guides for ``escape_time`` with an A* path on a costmap of the scans seen so far (every
``memory_every``-th scan; the ``astar`` global planner's code) instead of the given plan.

Both policies use the same module: FSMT (``escape_memory``) picks its tubes toward the guide, and the recorder
stores the guide FSMT followed (``/lics/guide_plan``), so the LiCS network learns "drive toward the local goal
of the plan I am given" with labels that do not depend on memory it cannot see; ``LicsPolicy(escape=True)``
then runs the same memory at run time to choose that plan.

The code lives in :mod:`lics.runtime`: the guide in :mod:`lics.runtime.guide`, the stall recovery in
:mod:`lics.runtime.recovery`, the blind-side memory in :mod:`lics.runtime.blind`; this module keeps the names
FSMT and older callers import.
"""

from __future__ import annotations

from lics.runtime.blind import BlindSideMemory
from lics.runtime.guide import EscapeConfig, EscapeMemory
from lics.runtime.recovery import StallConfig, StallRecovery, _clearance

__all__ = ["BlindSideMemory", "EscapeConfig", "EscapeMemory", "StallConfig", "StallRecovery", "_clearance"]

"""Loading the numba kernels of a control step before the first control step needs them.

The local goal (:func:`lics.geometry.local_goal`), the network's scan (:func:`lics.data.features.scan_input`),
the scan's points (:meth:`lics.types.Scan.points_base`) and
the blind-side memory's cells (:mod:`lics.runtime.blind`), the motion layer's braking rollout
(:func:`lics.runtime.motion.braking_hits`, :func:`~lics.runtime.motion.cone_clearance`), its prediction
(:func:`~lics.runtime.motion.predict_through`) and its measurement of
the robot's response (:func:`lics.runtime.lag_estimate.replay_errors`) are numba kernels: their first call in a
process loads them from numba's cache (about 0.15 s together) or, on the first run after an install, compiles
them (seconds).
:func:`warm_kernels` makes that first call on a throwaway input, so ``lics_node`` answers its first scan within
a control period and ``LicsPolicy``'s first ``act()`` does not wait; nothing it computes is kept.
"""

from __future__ import annotations

import threading

import numpy as np

__all__ = ["warm_kernels"]

_lock = threading.Lock()
_warmed = False


def warm_kernels() -> None:
    """Calls each kernel of a control step once (once per process; later calls return at once)."""
    global _warmed
    with _lock:
        if _warmed:
            return
        from lics.data.features import InputSpec, scan_input
        from lics.geometry import local_goal
        from lics.runtime.blind import BlindSideMemory
        from lics.runtime.recovery import StallConfig
        from lics.types import Path, Pose2D, Scan

        local_goal(Path(np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]])), Pose2D(), 2.0)
        scan_input(np.full(720, 1.0), 0.1, 30.0, InputSpec())  # the network's scan
        BlindSideMemory(StallConfig()).remember(Scan(np.full(720, 1.0)), Pose2D(), 0.0)  # points, cells
        from lics.runtime.motion import braking_hits, cone_clearance, predict_through

        par = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.05, 0.1, 0.1, 4.9, 25.0, 0.25, 0.2, 0.02, 3.0])
        braking_hits(np.array([[2.0, 0.0]]), par, 1.0, 0.0)  # the motion layer's braking rollout
        cone_clearance(np.array([[2.0, 0.0]]), 0.7)  # its speed by clearance
        predict_through(1.0, 0.0, 0.03, 1.0, np.zeros((3, 2)), 1, 0.03, 0.05, 1.5, 4.9, 11.3, np.zeros(5))  # prediction
        from lics.runtime.lag_estimate import replay_errors

        t = np.array([0.0, 0.05])
        one = np.ones(1)
        replay_errors(t, t, t, t, one, one, one, 4.9, 0.01, np.zeros((1, 1, 1)))  # its measured response
        _warmed = True

"""The escape memory, the stall recovery and the blind-side memory, under the names FSMT and older callers import.

The code lives in :mod:`lics.runtime`: the guide in :mod:`lics.runtime.guide`, the stall recovery in
:mod:`lics.runtime.recovery`, the blind-side memory in :mod:`lics.runtime.blind`; this module keeps the names
FSMT and older callers import.
"""

from __future__ import annotations

from lics.runtime.blind import BlindSideMemory
from lics.runtime.guide import EscapeConfig, EscapeMemory
from lics.runtime.recovery import StallConfig, StallRecovery, _clearance

__all__ = ["BlindSideMemory", "EscapeConfig", "EscapeMemory", "StallConfig", "StallRecovery", "_clearance"]

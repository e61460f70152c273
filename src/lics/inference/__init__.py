"""The torch-free run time of a LiCS network: the exported artifact (ONNX + manifest) and its runners.

Everything a robot imports to run the network lives here and in :mod:`lics.learning.policy`; neither imports
torch. Training and export (torch) are in :mod:`lics.learning`.
"""

from __future__ import annotations

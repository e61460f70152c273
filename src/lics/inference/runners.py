"""Inference runners that need no torch: onnxruntime on the CPU.

A *runner* has ``run(scan, goal) -> action`` with ``scan`` (B, H) float32 metres (cleaned), ``goal`` (B, 2)
float32 unit vector, ``action`` (B, 2) float32 normalised ``(v, ω)``, and a ``name``. The torch back-ends
(eager, TorchScript) live in :mod:`lics.learning.export` and share this interface.
"""

from __future__ import annotations

from typing import Any, Optional, Sequence

import numpy as np

__all__ = ["Batch1Mixin", "OnnxRunner", "RunnerError", "onnxruntime_available"]


class RunnerError(RuntimeError):
    """A back-end that cannot be built (missing runtime, unloadable graph)."""


def onnxruntime_available() -> bool:
    """Whether onnxruntime can be imported here."""
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        return False
    return True


class Batch1Mixin:
    """Runs a batch-1-only graph row by row when given a larger batch."""

    batch1 = False

    def _one(self, scan: np.ndarray, goal: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def run(self, scan: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """``scan`` (B, H), ``goal`` (B, 2) float32 -> (B, 2) float32."""
        if self.batch1 and scan.shape[0] != 1:
            return np.concatenate([self._one(scan[i:i + 1], goal[i:i + 1]) for i in range(scan.shape[0])])
        return self._one(scan, goal)


class OnnxRunner(Batch1Mixin):
    """onnxruntime on the CPU, ``threads`` intra-op threads (1 by default), all graph optimisations.

    Args:
        onnx_bytes: the serialised ONNX model (inputs ``scan``, ``goal``; output ``action``).
        threads: intra-op threads; batch-1 inference of the ~5 MFLOP Transformer is fastest on one.
        inputs: the graph's input names (a network's are ``scan`` and ``goal``; the split form's encoder has
            ``scan`` only, :mod:`lics.inference.decoder`).
        output: the name of the output read (the first when ``None``).
    """

    name = "onnx"

    def __init__(self, onnx_bytes: bytes, threads: int = 1, inputs: Sequence[str] = ("goal", "scan"),
                 output: Optional[str] = None) -> None:
        try:
            import onnxruntime as ort
        except ImportError as exc:
            raise RunnerError("onnxruntime is not installed (%s): pip install 'onnxruntime>=1.19.2'" % exc) from None
        so = ort.SessionOptions()
        so.intra_op_num_threads = max(1, int(threads))
        so.inter_op_num_threads = 1
        so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        so.log_severity_level = 3
        try:
            self.session: Any = ort.InferenceSession(onnx_bytes, so, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types
            raise RunnerError("onnxruntime cannot load the model: %s" % exc) from None
        names = sorted(i.name for i in self.session.get_inputs())
        if names != sorted(inputs):
            raise RunnerError("the ONNX graph's inputs are %s, expected %s" % (names, " and ".join(sorted(inputs))))
        shape = [i for i in self.session.get_inputs() if i.name == "scan"][0].shape
        self.batch1 = shape[0] == 1
        outputs = [o.name for o in self.session.get_outputs()]
        if output is not None and output not in outputs:
            raise RunnerError("the ONNX graph's outputs are %s, expected %s" % (outputs, output))
        self._out = [output or outputs[0]]

    def _one(self, scan: np.ndarray, goal: np.ndarray) -> np.ndarray:
        return self.session.run(self._out, {"scan": scan, "goal": goal})[0]

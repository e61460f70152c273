"""Fused CPU kernels for training: dropout and ReLU + dropout in one memory pass (numba).

On a CPU a training step of the default Transformer is memory-bound, and ``nn.Dropout`` makes it worse: a
mask from torch's mt19937 ``bernoulli_``, a float mask, two multiplications. Here one numba pass reads the input,
draws each element's random byte inline from a counter-based hash (lowbias32 of the element index and a per-call
key; the loop vectorises) and writes the output; no mask is stored: backward recomputes it from the key (or, for
ReLU + dropout, reads it off the saved output). Masks are deterministic given :func:`seed` and the call order,
whatever the number of threads. 1.3 ms single-threaded for the 2.4 M-element FFN activation of a batch of 256
(the previous splitmix64 block kernel: 5.6 ms; ``F.dropout(F.relu(x))``: 36 ms).

Maths is that of inverted dropout: an element is kept with probability ``1 - p`` (``p`` rounded to a multiple
of 1/256) and scaled by ``1 / (1 - p)``. Without numba, or off the CPU, or for other dtypes, the same functions
fall back to plain torch.
"""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np
import torch
import torch.nn.functional as F

try:
    import numba as _nb
except ImportError:  # pragma: no cover
    _nb = None

__all__ = ["FusedError", "dropout", "has_numba", "relu_dropout", "seed", "set_threads", "warmup"]

BLOCK = 4096
_state = {"seed": 0, "calls": 0, "pool": False}


class FusedError(RuntimeError):
    """Raised only for internal inconsistencies (kernels fall back to torch rather than fail)."""


def seed(value: int) -> None:
    """Seeds every later mask (the trainer calls it once per epoch with ``seed * 100003 + epoch``)."""
    _state["seed"] = int(value) & 0x7FFFFFFFFFFFFFFF
    _state["calls"] = 0


def set_threads(n: int) -> None:
    """Threads of the numba kernels (the trainer matches torch's thread count)."""
    if _nb is not None:
        _ensure_pool()
        _nb.set_num_threads(max(1, min(int(n), _nb.config.NUMBA_NUM_THREADS)))


def _ensure_pool() -> None:
    # numba's OpenMP layer starts its pool with omp_set_num_threads(NUMBA_NUM_THREADS), which is also torch's
    # thread count (one libgomp): started lazily, it would silently undo torch.set_num_threads (``lics train
    # --threads 1`` ran on every core). Start it now and put torch's count back.
    if _nb is None or _state["pool"]:
        return
    saved = torch.get_num_threads()
    _nb.get_num_threads()  # launches the pool
    torch.set_num_threads(saved)
    _state["pool"] = True


def has_numba() -> bool:
    return _nb is not None


def _next_key() -> int:
    _state["calls"] += 1
    return (_state["seed"] * 0x9E3779B1 + _state["calls"] * 0x632BE5AB) & 0x7FFFFFFFFFFFFFFF


if _nb is not None:

    @_nb.njit(cache=True, inline="always")
    def _hash(i, key):  # pragma: no cover - compiled
        # lowbias32 (a full-avalanche 32-bit integer hash) of the element index mixed with the call's key: a
        # counter-based stream, so every element is independent of the thread that computes it and the loop
        # vectorises (8 lanes of 32-bit multiplies on AVX2).
        h = np.uint32(np.uint32(i) * np.uint32(0x9E3779B9)) ^ key
        h = np.uint32(h ^ (h >> np.uint32(16)))
        h = np.uint32(h * np.uint32(0x7FEB352D))
        h = np.uint32(h ^ (h >> np.uint32(15)))
        h = np.uint32(h * np.uint32(0x846CA68B))
        return np.uint32(h ^ (h >> np.uint32(16)))

    @_nb.njit(cache=True, parallel=True, fastmath=True, error_model="numpy")
    def _fwd(x, out, key, threshold, scale, relu):  # pragma: no cover - compiled
        k = np.uint32(key & 0xFFFFFFFF)
        thr = np.uint32(threshold << 24)
        for i in _nb.prange(x.shape[0]):
            v = x[i]
            keep = _hash(i, k) >= thr
            if relu:
                keep = keep and v > 0.0
            out[i] = v * scale if keep else np.float32(0.0)

    @_nb.njit(cache=True, parallel=True, fastmath=True, error_model="numpy")
    def _bwd(g, y, out, key, threshold, scale, relu):  # pragma: no cover - compiled
        # relu: an element passed iff its output is non-zero (kept and positive); plain dropout: the same mask
        # is recomputed from the key, so forward saves no mask at all.
        k = np.uint32(key & 0xFFFFFFFF)
        thr = np.uint32(threshold << 24)
        for i in _nb.prange(g.shape[0]):
            if relu:
                keep = y[i] != 0.0
            else:
                keep = _hash(i, k) >= thr
            out[i] = g[i] * scale if keep else np.float32(0.0)


def _threshold(p: float) -> Tuple[int, float]:
    t = int(round(p * 256))
    return t, (1.0 / (1.0 - t / 256.0) if t < 256 else 0.0)


class _FusedDropout(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x: torch.Tensor, p: float, relu: bool) -> torch.Tensor:  # type: ignore[override]
        _ensure_pool()
        threshold, scale = _threshold(p)
        xc = x.contiguous()
        out = torch.empty_like(xc)
        key = _next_key()
        _fwd(xc.view(-1).numpy(), out.view(-1).numpy(), key, threshold, np.float32(scale), relu)
        ctx.save_for_backward(out if relu else torch.empty(0))
        ctx.meta = (key, threshold, scale, relu)
        return out

    @staticmethod
    def backward(ctx, grad: torch.Tensor):  # type: ignore[override]
        (y,) = ctx.saved_tensors
        key, threshold, scale, relu = ctx.meta
        g = grad.contiguous()
        out = torch.empty_like(g)
        yv = y.view(-1).numpy() if relu else g.view(-1).numpy()
        _bwd(g.view(-1).numpy(), yv, out.view(-1).numpy(), key, threshold, np.float32(scale), relu)
        return out, None, None


def _fusable(x: torch.Tensor) -> bool:
    return (_nb is not None and x.device.type == "cpu" and x.dtype == torch.float32 and x.numel() >= BLOCK
            and not torch.jit.is_tracing() and not torch.jit.is_scripting() and not _compiling())


def _compiling() -> bool:
    compiler = getattr(torch, "compiler", None)
    return bool(compiler is not None and hasattr(compiler, "is_compiling") and compiler.is_compiling())


def dropout(x: torch.Tensor, p: float, training: bool = True) -> torch.Tensor:
    """Inverted dropout; any shape -> same shape."""
    if not training or p <= 0.0:
        return x
    if _fusable(x):
        return _FusedDropout.apply(x, p, False)
    return F.dropout(x, p, True)


def relu_dropout(x: torch.Tensor, p: float, training: bool = True) -> torch.Tensor:
    """``dropout(relu(x))`` in one pass; any shape -> same shape."""
    if not training or p <= 0.0:
        return F.relu(x)
    if _fusable(x):
        return _FusedDropout.apply(x, p, True)
    return F.dropout(F.relu(x), p, True)


def warmup(device: Optional[str] = None) -> None:
    """Compiles the kernels (numba caches them on disk; the first call in a fresh cache takes a few seconds)."""
    if _nb is None:
        return
    _ensure_pool()
    saved = dict(_state)
    x = torch.randn(BLOCK * 2, generator=torch.Generator().manual_seed(0)).requires_grad_(True)
    relu_dropout(x, 0.2).sum().backward()
    dropout(x, 0.2).sum().backward()
    _state.update(saved)  # warming up must not shift the mask streams

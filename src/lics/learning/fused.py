"""Fused CPU kernels for training: dropout and ReLU + dropout in one memory pass (numba).

On a CPU a training step of the default Transformer is memory-bound, and ``nn.Dropout`` makes it worse: a
mask from torch's mt19937 ``bernoulli_``, a float mask, two multiplications. Here one numba pass reads the input,
draws the random bytes inline (splitmix64, one 64-bit draw per 8 elements), writes the output and a one-byte
mask; backward is one pass over the gradient. Masks are deterministic given :func:`seed` and the call order,
whatever the number of threads (each block of 4096 elements has its own stream).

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
_state = {"seed": 0, "calls": 0}


class FusedError(RuntimeError):
    """Raised only for internal inconsistencies (kernels fall back to torch rather than fail)."""


def seed(value: int) -> None:
    """Seeds every later mask (the trainer calls it once per epoch with ``seed * 100003 + epoch``)."""
    _state["seed"] = int(value) & 0x7FFFFFFFFFFFFFFF
    _state["calls"] = 0


def set_threads(n: int) -> None:
    """Threads of the numba kernels (the trainer matches torch's thread count)."""
    if _nb is not None:
        _nb.set_num_threads(max(1, min(int(n), _nb.config.NUMBA_NUM_THREADS)))


def has_numba() -> bool:
    return _nb is not None


def _next_key() -> int:
    _state["calls"] += 1
    return (_state["seed"] * 0x9E3779B1 + _state["calls"] * 0x632BE5AB) & 0x7FFFFFFFFFFFFFFF


if _nb is not None:

    @_nb.njit(cache=True, inline="always")
    def _splitmix(z):  # pragma: no cover - compiled
        z = (z + np.uint64(0x9E3779B97F4A7C15)) & np.uint64(0xFFFFFFFFFFFFFFFF)
        r = z
        r = ((r ^ (r >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)) & np.uint64(0xFFFFFFFFFFFFFFFF)
        r = ((r ^ (r >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)) & np.uint64(0xFFFFFFFFFFFFFFFF)
        return z, r ^ (r >> np.uint64(31))

    @_nb.njit(cache=True, parallel=True, fastmath=True)
    def _fwd(x, out, mask, key, threshold, scale, relu):  # pragma: no cover - compiled
        n = x.shape[0]
        nblocks = (n + 4095) // 4096
        for b in _nb.prange(nblocks):
            z = np.uint64(key) ^ (np.uint64(b) * np.uint64(0xD1B54A32D192ED03))
            start = b * 4096
            stop = min(n, start + 4096)
            bits = np.uint64(0)
            for i in range(start, stop):
                if (i - start) % 8 == 0:
                    z, bits = _splitmix(z)
                byte = bits & np.uint64(0xFF)
                bits = bits >> np.uint64(8)
                v = x[i]
                keep = byte >= np.uint64(threshold)
                if relu and v <= 0.0:
                    keep = False
                if keep:
                    out[i] = v * scale
                    mask[i] = 1
                else:
                    out[i] = 0.0
                    mask[i] = 0

    @_nb.njit(cache=True, parallel=True, fastmath=True)
    def _bwd(g, mask, out, scale):  # pragma: no cover - compiled
        n = g.shape[0]
        nblocks = (n + 4095) // 4096
        for b in _nb.prange(nblocks):
            start = b * 4096
            stop = min(n, start + 4096)
            for i in range(start, stop):
                out[i] = g[i] * scale if mask[i] else 0.0


def _threshold(p: float) -> Tuple[int, float]:
    t = int(round(p * 256))
    return t, (1.0 / (1.0 - t / 256.0) if t < 256 else 0.0)


class _FusedDropout(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x: torch.Tensor, p: float, relu: bool) -> torch.Tensor:  # type: ignore[override]
        threshold, scale = _threshold(p)
        xc = x.contiguous()
        out = torch.empty_like(xc)
        mask = torch.empty(xc.shape, dtype=torch.uint8)
        _fwd(xc.view(-1).numpy(), out.view(-1).numpy(), mask.view(-1).numpy(), _next_key(), threshold,
             np.float32(scale), relu)
        ctx.save_for_backward(mask)
        ctx.scale = scale
        return out

    @staticmethod
    def backward(ctx, grad: torch.Tensor):  # type: ignore[override]
        (mask,) = ctx.saved_tensors
        g = grad.contiguous()
        out = torch.empty_like(g)
        _bwd(g.view(-1).numpy(), mask.view(-1).numpy(), out.view(-1).numpy(), np.float32(ctx.scale))
        return out, None, None


def _fusable(x: torch.Tensor) -> bool:
    return (_nb is not None and x.device.type == "cpu" and x.dtype == torch.float32 and x.numel() >= BLOCK
            and not torch.jit.is_tracing() and not torch.jit.is_scripting())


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
    saved = dict(_state)
    x = torch.randn(BLOCK * 2, generator=torch.Generator().manual_seed(0)).requires_grad_(True)
    relu_dropout(x, 0.2).sum().backward()
    dropout(x, 0.2).sum().backward()
    _state.update(saved)  # warming up must not shift the mask streams

"""The run time's numba kernels are compiled with one decorator: :func:`kernel`."""

from __future__ import annotations

__all__ = ["kernel"]


def kernel(fn):
    """``numba.njit(cache=True, nogil=True)(fn)``; ``fn`` itself where numba is missing (the run time installs
    numba; the plain Python function computes the same, slower)."""
    try:
        from numba import njit
    except ImportError:  # pragma: no cover
        return fn
    return njit(cache=True, nogil=True)(fn)

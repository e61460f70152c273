"""The split run-time form of a pre-norm LiCS Transformer: the encoder in onnxruntime, the decoder in numba.

For one sample the decoder is little arithmetic (one query token: about 0.1 M multiply-adds for three layers)
spread over some 36 graph nodes, and onnxruntime's cost per node (about 1 µs) is most of what it takes there.
Written as one numba kernel it costs a third of that; the encoder (36 tokens, 2.5 M multiply-adds in a few
large matrix products) stays in onnxruntime, whose kernels are faster than anything written here.

``lics export`` writes the form as ``NAME.runtime.npz`` beside ``NAME.onnx`` (the complete network, which stays
the portable artifact and the fallback): the encoder graph's bytes (``encoder.onnx``: input ``scan`` (1, H);
output ``encoded`` (N, d), the residual stream after the last encoder block, before its LayerNorm) and the
decoder's own weights as float32 arrays in PyTorch's ``(out, in)`` convention, keyed by module:

``enc_norm.g`` / ``.b``, ``goal_embed.w`` (d, 2) / ``.b``; per decoder layer ``dec{i}.``: ``norm1.g`` / ``.b``,
``q.w`` (d, d) / ``.b``, ``kv.w`` (2d, d) / ``.b`` (keys, then values), ``out.w`` (d, d) / ``.b``, ``norm2.g`` /
``.b``, ``fc1.w`` (F, d) / ``.b``, ``fc2.w`` (d, F) / ``.b``; then ``dec_norm.g`` / ``.b`` and ``head.w`` (2, d) /
``.b``; ``eps`` (the LayerNorms' epsilon, one for all).

The kernel never projects the memory to keys and values (:mod:`lics.learning.onnx_graph` does the same in the
complete graph, with the projections folded into its weights): per head the scaled query ``q_h`` becomes
``q_h Wk_h`` and is matched against the memory itself (the key bias adds the same to every score and drops out of
the softmax), and the softmax-weighted memory goes through ``Wv_h`` (the weights sum to 1, so the value bias is
added once). With the decoder's own weights rather than the folded ones it reads half as many bytes, which is
what one sample's decoder is bound by. The manifest records the file's sha256 and the dimensions;
:func:`lics.inference.artifact.load_runtime_model` verifies it and checks the probes on it as on the complete
graph.
"""

from __future__ import annotations

import io
import math
import threading
import zipfile
from typing import Any, Dict, List, Mapping, Tuple

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - the run-time set installs numba; without it the complete graph runs
    numba = None

from lics.inference.runners import Batch1Mixin, OnnxRunner, RunnerError

__all__ = ["ENCODER_KEY", "SplitRunner", "decoder_keys", "numba_available", "read_split", "write_split"]

ENCODER_KEY = "encoder.onnx"
ENCODER_OUTPUT = "encoded"


def numba_available() -> bool:
    """Whether the decoder kernel can be compiled here."""
    return numba is not None


def decoder_keys(layers: int) -> List[str]:
    """The decoder arrays of the split form, in the kernel's order."""
    keys = ["enc_norm.g", "enc_norm.b", "goal_embed.w", "goal_embed.b"]
    for i in range(layers):
        keys += ["dec%d.%s" % (i, k) for k in ("norm1.g", "norm1.b", "q.w", "q.b", "kv.w", "kv.b", "out.w", "out.b",
                                                "norm2.g", "norm2.b", "fc1.w", "fc1.b", "fc2.w", "fc2.b")]
    return keys + ["dec_norm.g", "dec_norm.b", "head.w", "head.b"]


def _shapes(layers: int, d: int, heads: int, ffn: int) -> Dict[str, Tuple[int, ...]]:
    shapes: Dict[str, Tuple[int, ...]] = {"enc_norm.g": (d,), "enc_norm.b": (d,), "goal_embed.w": (d, 2),
                                          "goal_embed.b": (d,), "dec_norm.g": (d,), "dec_norm.b": (d,),
                                          "head.w": (2, d), "head.b": (2,)}
    for i in range(layers):
        p = "dec%d." % i
        shapes.update({p + "norm1.g": (d,), p + "norm1.b": (d,), p + "q.w": (d, d), p + "q.b": (d,),
                       p + "kv.w": (2 * d, d), p + "kv.b": (2 * d,), p + "out.w": (d, d), p + "out.b": (d,),
                       p + "norm2.g": (d,), p + "norm2.b": (d,),
                       p + "fc1.w": (ffn, d), p + "fc1.b": (ffn,), p + "fc2.w": (d, ffn), p + "fc2.b": (d,)})
    return shapes


def write_split(encoder_onnx: bytes, arrays: Mapping[str, np.ndarray], eps: float) -> bytes:
    """The bytes of a ``NAME.runtime.npz``: the encoder graph and the decoder arrays (float32)."""
    buf = io.BytesIO()
    payload = {k: np.ascontiguousarray(np.asarray(v, dtype=np.float32)) for k, v in arrays.items()}
    payload[ENCODER_KEY] = np.frombuffer(encoder_onnx, dtype=np.uint8)
    payload["eps"] = np.array(eps, dtype=np.float64)
    np.savez(buf, **payload)
    return buf.getvalue()


def read_split(data: bytes, layers: int, d: int, heads: int, ffn: int) -> Tuple[bytes, np.ndarray, float]:
    """``(encoder graph bytes, the kernel's flat weight buffer, eps)`` of a ``NAME.runtime.npz``'s ``data``.

    Raises:
        RunnerError: not an npz of the split form, or arrays missing or of other shapes than the manifest's
            dimensions say.
    """
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise RunnerError("not a split run-time file (%s)" % exc) from None
    shapes = _shapes(layers, d, heads, ffn)
    missing = [k for k in [ENCODER_KEY, "eps"] + decoder_keys(layers) if k not in arrays]
    if missing:
        raise RunnerError("the split run-time file lacks %s" % ", ".join(missing[:4]))
    wrong = ["%s %s (expected %s)" % (k, arrays[k].shape, s) for k, s in shapes.items() if arrays[k].shape != s]
    if wrong:
        raise RunnerError("the split run-time file does not fit its manifest: %s" % "; ".join(wrong[:3]))
    parts = []
    for k in decoder_keys(layers):
        a = arrays[k].astype(np.float32)
        if k.endswith(("q.w", "fc1.w")):  # the kernel reads these input-major (one axpy per input feature)
            a = a.T
        parts.append(np.ascontiguousarray(a).ravel())
    return arrays[ENCODER_KEY].tobytes(), np.concatenate(parts), float(arrays["eps"])


def _layer_norm(x: np.ndarray, w: np.ndarray, o: int, d: int, eps: float, out: np.ndarray) -> int:
    """``out = LayerNorm(x)`` with the gain and bias at ``w[o:o + 2d]``; returns the next offset."""
    g = w[o:o + d]
    b = w[o + d:o + 2 * d]
    m = np.float32(0.0)
    for i in range(d):
        m += x[i]
    m /= np.float32(d)
    v = np.float32(0.0)
    for i in range(d):
        t = x[i] - m
        v += t * t
    r = np.float32(1.0) / np.sqrt(v / np.float32(d) + np.float32(eps))
    for i in range(d):
        out[i] = (x[i] - m) * r * g[i] + b[i]
    return o + 2 * d


def _dot_rows(w: np.ndarray, o: int, x: np.ndarray, n_out: int, n_in: int, out: np.ndarray) -> int:
    """``out = W x + b`` with ``W`` (n_out, n_in) row-major at ``w[o:]`` and ``b`` after it."""
    end = o + n_out * n_in
    m = w[o:end].reshape(n_out, n_in)
    b = w[end:end + n_out]
    for r in range(n_out):
        s = np.float32(0.0)
        for k in range(n_in):
            s += m[r, k] * x[k]
        out[r] = s + b[r]
    return end + n_out


def _axpy_cols(w: np.ndarray, o: int, x: np.ndarray, n_out: int, n_in: int, out: np.ndarray) -> int:
    """``out = W x + b`` with ``W`` stored transposed, (n_in, n_out) row-major at ``w[o:]``, and ``b`` after it."""
    end = o + n_out * n_in
    m = w[o:end].reshape(n_in, n_out)
    b = w[end:end + n_out]
    for r in range(n_out):
        out[r] = b[r]
    for k in range(n_in):
        xk = x[k]
        for r in range(n_out):
            out[r] += xk * m[k, r]
    return end + n_out


def _decode(w: np.ndarray, enc: np.ndarray, goal: np.ndarray, layers: int, heads: int, ffn: int,
            eps: float) -> np.ndarray:
    """The decoder on the encoder's output ``enc`` (N, d) and the goal (1, 2): the action (1, 2), float32."""
    n, d = enc.shape
    mem = np.empty((n, d), np.float32)
    for j in range(n):  # memory = enc_norm(enc)
        _layer_norm(enc[j], w, 0, d, eps, mem[j])
    o = 2 * d
    hd = d // heads
    scale = np.float32(1.0 / math.sqrt(hd))
    q = np.empty(d, np.float32)
    hq = np.empty(d, np.float32)
    a = np.empty(d, np.float32)
    qs = np.empty(d, np.float32)
    u = np.empty(d, np.float32)
    ctx = np.empty(d, np.float32)
    v = np.empty(d, np.float32)
    sc = np.empty(n, np.float32)
    f = np.empty(ffn, np.float32)
    ge = w[o:o + 2 * d].reshape(d, 2)
    gb = w[o + 2 * d:o + 3 * d]
    for i in range(d):  # goal_embed
        q[i] = ge[i, 0] * goal[0, 0] + ge[i, 1] * goal[0, 1] + gb[i]
    o += 3 * d
    for _ in range(layers):
        o = _layer_norm(q, w, o, d, eps, hq)
        o = _axpy_cols(w, o, hq, d, d, qs)  # the query projection
        wk = w[o:o + d * d].reshape(d, d)  # kv.w: the key rows, then the value rows
        wv = w[o + d * d:o + 2 * d * d].reshape(d, d)
        bv = w[o + 2 * d * d + d:o + 2 * d * d + 2 * d]  # kv.b's value half (the key bias drops out)
        o += 2 * d * d + 2 * d
        for h in range(heads):
            lo = h * hd
            for k in range(d):  # u = (scale q_h) Wk_h: the query matched against the memory itself
                u[k] = np.float32(0.0)
            for i in range(lo, lo + hd):
                qi = qs[i] * scale
                for k in range(d):
                    u[k] += qi * wk[i, k]
            top = np.float32(-np.inf)
            for j in range(n):
                s = np.float32(0.0)
                for k in range(d):
                    s += u[k] * mem[j, k]
                sc[j] = s
                top = max(top, s)
            tot = np.float32(0.0)
            for j in range(n):
                e = np.exp(sc[j] - top)
                sc[j] = e
                tot += e
            inv = np.float32(1.0) / tot
            for k in range(d):
                ctx[k] = np.float32(0.0)
            for j in range(n):  # the weighted memory, then this head's value projection of it
                p = sc[j] * inv
                for k in range(d):
                    ctx[k] += p * mem[j, k]
            for i in range(lo, lo + hd):
                s = np.float32(0.0)
                for k in range(d):
                    s += wv[i, k] * ctx[k]
                v[i] = s + bv[i]
        o = _dot_rows(w, o, v, d, d, a)  # the output projection
        for i in range(d):
            q[i] += a[i]
        o = _layer_norm(q, w, o, d, eps, hq)
        o = _axpy_cols(w, o, hq, ffn, d, f)
        for r in range(ffn):
            f[r] = max(f[r], np.float32(0.0))
        o = _dot_rows(w, o, f, d, ffn, a)
        for i in range(d):
            q[i] += a[i]
    o = _layer_norm(q, w, o, d, eps, hq)
    out = np.empty((1, 2), np.float32)
    _dot_rows(w, o, hq, 2, d, out[0])
    return out


if numba is not None:
    # fastmath's reordering (vectorised sums) but not its "no NaN / inf" assumptions: a network with NaN weights
    # must give a NaN action (which the policy stops on), and numpy's division rules instead of Python's
    _opts = {"cache": True, "nogil": True, "fastmath": {"reassoc", "contract", "nsz", "arcp"}, "error_model": "numpy"}
    _layer_norm = numba.njit(inline="always", **_opts)(_layer_norm)
    _dot_rows = numba.njit(inline="always", **_opts)(_dot_rows)
    _axpy_cols = numba.njit(inline="always", **_opts)(_axpy_cols)
    _decode = numba.njit(**_opts)(_decode)


class SplitRunner(Batch1Mixin):
    """The split form: the encoder graph in onnxruntime (one thread), the decoder in the numba kernel.

    Args:
        data: the bytes of ``NAME.runtime.npz``.
        dims: ``layers``, ``d_model``, ``heads``, ``ffn`` of the decoder (the manifest's ``split`` entry).
        threads: onnxruntime intra-op threads.

    Raises:
        RunnerError: no numba, a file that does not fit ``dims``, or an encoder graph onnxruntime cannot load.
    """

    name = "onnx+numba"
    batch1 = True

    def __init__(self, data: bytes, dims: Mapping[str, Any], threads: int = 1) -> None:
        if numba is None:
            raise RunnerError("numba is not installed: pip install 'numba>=0.58.1'")
        try:
            self.layers, d, self.heads, self.ffn = (int(dims[k]) for k in ("layers", "d_model", "heads", "ffn"))
        except (KeyError, TypeError, ValueError) as exc:
            raise RunnerError("the split entry's dimensions are invalid (%s)" % exc) from None
        if min(self.layers, d, self.heads, self.ffn) < 1 or d % self.heads:
            raise RunnerError("the split entry's dimensions layers=%d, d_model=%d, heads=%d, ffn=%d are not a "
                              "network's (all >= 1, heads dividing d_model)" % (self.layers, d, self.heads, self.ffn))
        encoder, self._w, self.eps = read_split(data, self.layers, d, self.heads, self.ffn)
        if not (math.isfinite(self.eps) and self.eps > 0):
            raise RunnerError("the split run-time file's eps=%r must be > 0" % self.eps)
        self.encoder = OnnxRunner(encoder, threads=threads, inputs=("scan",), output=ENCODER_OUTPUT)
        session = self.encoder.session
        shape_in = session.get_inputs()[0].shape
        shape_out = session.get_outputs()[0].shape
        if not all(isinstance(v, int) for v in list(shape_in) + list(shape_out)) or shape_out[1:] != [d]:
            raise RunnerError("the encoder graph's shapes %s -> %s are not (1, H) -> (N, %d)"
                              % (shape_in, shape_out, d))
        # bound buffers: each call copies the scan in and the kernel reads the encoder's output in place (no
        # arrays made per call); the lock keeps calls from several threads off each other's buffers
        self._scan = np.zeros(shape_in, np.float32)
        self._enc = np.zeros(shape_out, np.float32)
        import onnxruntime as ort  # OnnxRunner has imported it

        self._binding = session.io_binding()
        self._binding.bind_ortvalue_input("scan", ort.OrtValue.ortvalue_from_numpy(self._scan))
        self._binding.bind_ortvalue_output(ENCODER_OUTPUT, ort.OrtValue.ortvalue_from_numpy(self._enc))
        self._session = session
        self._lock = threading.Lock()

    def _one(self, scan: np.ndarray, goal: np.ndarray) -> np.ndarray:
        if scan.shape != self._scan.shape:
            raise RunnerError("scan has shape %s, the network takes %s" % (scan.shape, self._scan.shape))
        goal = np.asarray(goal, dtype=np.float32).reshape(1, 2)
        with self._lock:
            np.copyto(self._scan, scan)
            self._session.run_with_iobinding(self._binding)
            return _decode(self._w, self._enc, goal, self.layers, self.heads, self.ffn, self.eps)

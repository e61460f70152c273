"""The LiCS authors' released weights as a peer policy (``lics_release``), with their run-time rules.

The release (``../shared/peer/lics_release_transformer_99.pth``, the authors' BARN 2024 submission) is a plain
PyTorch ``state_dict`` of a 127,586-parameter Transformer that differs in detail from the package's own
(:mod:`lics.learning.models`): attention scores are scaled by 1/√32 (the model width, not the head width), the
decoder reads the normalised local goal as two tokens of one scalar each and has no self-attention, and the head
flattens the two decoder tokens (64 → 2). Two implementations of its forward pass are kept and tested against
each other: :class:`ReleaseTransformer` (torch, the state-dict key names of the release) and
:func:`numpy_forward` (plain numpy, what the policy runs by default: one observation per control step).

Loading is safe: ``torch.load(weights_only=True)`` (tensors only; a pickle is never executed) and every key and
shape is checked against the architecture before use.

The run-time rules of the submission (``../shared/peer/README.md``), the options of :func:`make_release`:
local goal from the plan smoothed by a Savitzky–Golay filter (window 19, order 3), the first point farther
than 2.0 m, normalised; ``v = clip(v̂ · v_scale · m, v_min, v_scale)`` with ``m = min(range over beams
253…466) / 2.5`` when that minimum is below 2.5 m, else 1; ``ω = clip(ŵ · 1.2, −1.2, 1.2)``. The submission
drove at 1.5 m/s; here ``v_scale`` is the trial's max speed unless given, so a speed sweep scales the release as
it scaled itself. No safety layer, no memory, no recovery: the submission had none.
"""

from __future__ import annotations

import logging
import math
import os
import threading
from dataclasses import dataclass
from typing import Any, Dict, Optional, Tuple

import numpy as np

from lics.geometry import clean_ranges, local_goal
from lics.types import STOP, Action, Observation, Path

__all__ = [
    "DEFAULT_RELEASE",
    "RELEASE_BEAMS",
    "ReleaseError",
    "ReleasePolicy",
    "ReleaseRules",
    "ReleaseTransformer",
    "load_release_state",
    "make_release",
    "numpy_forward",
    "savgol_smooth",
]

log = logging.getLogger(__name__)

DEFAULT_RELEASE = os.path.join("..", "shared", "peer", "lics_release_transformer_99.pth")
RELEASE_BEAMS = 720  # the release's input: 36 patches of 20 beams
PATCHES, PATCH, WIDTH, HEADS, FFN, LAYERS = 36, 20, 32, 4, 256, 3
LASER_CLIP = 5.0  # m

_cache_lock = threading.Lock()
_cache: Dict[Tuple[str, float], Dict[str, np.ndarray]] = {}


class ReleaseError(ValueError):
    """The released weights are missing, unreadable or of another shape, or an option is invalid."""


def _expected_shapes() -> Dict[str, Tuple[int, ...]]:
    """Every key of the release's state dict and its shape (the decoder's unused self-attention norms included)."""
    s: Dict[str, Tuple[int, ...]] = {
        "encoder.embedding.pos_embed": (PATCHES, WIDTH),
        "encoder.embedding.linear.weight": (WIDTH, PATCH),
        "encoder.embedding.linear.bias": (WIDTH,),
        "decoder.linear.weight": (WIDTH, 1),
        "decoder.linear.bias": (WIDTH,),
        "prediction_head.weight": (2, 2 * WIDTH),
        "prediction_head.bias": (2,),
    }

    def block(prefix: str, attn: str, norms: Tuple[str, ...]) -> None:
        for p in ("q", "k", "v", "out"):
            s["%s.%s.%s_proj.weight" % (prefix, attn, p)] = (WIDTH, WIDTH)
        for n in norms:
            s["%s.%s.weight" % (prefix, n)] = (WIDTH,)
            s["%s.%s.bias" % (prefix, n)] = (WIDTH,)
        s[prefix + ".PositionWiseFeedForward.w_1.weight"] = (FFN, WIDTH)
        s[prefix + ".PositionWiseFeedForward.w_1.bias"] = (FFN,)
        s[prefix + ".PositionWiseFeedForward.w_2.weight"] = (WIDTH, FFN)
        s[prefix + ".PositionWiseFeedForward.w_2.bias"] = (WIDTH,)

    for i in range(LAYERS):
        block("encoder.layers.%d" % i, "self_attn", ("self_attn_layer_norm", "final_layer_norm"))
        block("decoder.layers.%d" % i, "encoder_attn",
              ("self_attn_layer_norm", "encoder_attn_layer_norm", "final_layer_norm"))
    return s


def _check_state(state: Dict[str, Any], where: str) -> Dict[str, np.ndarray]:
    want = _expected_shapes()
    missing = sorted(set(want) - set(state))
    extra = sorted(set(state) - set(want))
    if missing or extra:
        raise ReleaseError("%s is not the released LiCS network: missing keys %s, unexpected keys %s"
                           % (where, missing[:5], extra[:5]))
    out = {}
    for k, shape in want.items():
        a = np.asarray(state[k].detach().cpu().numpy() if hasattr(state[k], "detach") else state[k], np.float32)
        if a.shape != shape:
            raise ReleaseError("%s: %s has shape %s, expected %s" % (where, k, a.shape, shape))
        if not np.all(np.isfinite(a)):
            raise ReleaseError("%s: %s holds non-finite values" % (where, k))
        out[k] = np.ascontiguousarray(a)
    return out


def load_release_state(path: str) -> Dict[str, np.ndarray]:
    """The released state dict as float32 numpy arrays, checked key by key (cached per file and mtime).

    Raises:
        ReleaseError: the file is missing, is not a tensors-only state dict, or has other keys or shapes.
    """
    path = os.path.abspath(path)
    try:
        key = (path, os.path.getmtime(path))
    except OSError:
        raise ReleaseError("released weights %s not found (the authors' lics_release_transformer_99.pth; pass "
                           "model=PATH)" % path) from None
    with _cache_lock:
        hit = _cache.get(key)
    if hit is not None:
        return hit
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a dependency of the package's learning part
        raise ReleaseError("reading %s needs torch (a .pth state dict)" % path) from None
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise ReleaseError("%s cannot be read as a tensors-only state dict (%s: %s)"
                           % (path, type(exc).__name__, exc)) from None
    if not isinstance(state, dict):
        raise ReleaseError("%s holds a %s, expected a state dict" % (path, type(state).__name__))
    arrays = _check_state(state, path)
    with _cache_lock:
        _cache[key] = arrays
    return arrays


# ------------------------------------------------------------------------------------------------ numpy forward
def _layer_norm(x: np.ndarray, w: np.ndarray, b: np.ndarray, eps: float = 1e-5) -> np.ndarray:
    mu = x.mean(axis=-1, keepdims=True)
    var = ((x - mu) ** 2).mean(axis=-1, keepdims=True)
    return (x - mu) / np.sqrt(var + eps) * w + b


def _attention(st: Dict[str, np.ndarray], prefix: str, q_in: np.ndarray, kv_in: np.ndarray) -> np.ndarray:
    """Multi-head attention of the release: ``q_in`` (B, Nq, D) to ``kv_in`` (B, Nk, D), scores / √D."""
    b, nq, d = q_in.shape
    nk = kv_in.shape[1]
    hd = d // HEADS
    q = (q_in @ st[prefix + ".q_proj.weight"].T).reshape(b, nq, HEADS, hd).transpose(0, 2, 1, 3)
    k = (kv_in @ st[prefix + ".k_proj.weight"].T).reshape(b, nk, HEADS, hd).transpose(0, 2, 1, 3)
    v = (kv_in @ st[prefix + ".v_proj.weight"].T).reshape(b, nk, HEADS, hd).transpose(0, 2, 1, 3)
    s = q @ k.transpose(0, 1, 3, 2) / math.sqrt(d)  # (B, heads, Nq, Nk)
    s = s - s.max(axis=-1, keepdims=True)
    p = np.exp(s)
    p /= p.sum(axis=-1, keepdims=True)
    o = (p @ v).transpose(0, 2, 1, 3).reshape(b, nq, d)
    return o @ st[prefix + ".out_proj.weight"].T


def _ffn(st: Dict[str, np.ndarray], prefix: str, x: np.ndarray) -> np.ndarray:
    p = prefix + ".PositionWiseFeedForward."
    h = np.maximum(x @ st[p + "w_1.weight"].T + st[p + "w_1.bias"], 0.0)
    return h @ st[p + "w_2.weight"].T + st[p + "w_2.bias"]


def numpy_forward(state: Dict[str, np.ndarray], scan: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The released network in numpy.

    Args:
        state: :func:`load_release_state`.
        scan: ``(B, 720)`` ranges clipped to [0, 5] m.
        goal: ``(B, 2)`` the normalised local goal in base_link.

    Returns:
        ``(B, 2)`` float32 ``(v̂, ŵ)``.
    """
    st = state
    x = np.asarray(scan, np.float32).reshape(-1, PATCHES, PATCH)  # (B, 36, 20)
    x = x @ st["encoder.embedding.linear.weight"].T + st["encoder.embedding.linear.bias"] + st[
        "encoder.embedding.pos_embed"]  # (B, 36, 32)
    for i in range(LAYERS):
        p = "encoder.layers.%d" % i
        x = _layer_norm(x + _attention(st, p + ".self_attn", x, x), st[p + ".self_attn_layer_norm.weight"],
                        st[p + ".self_attn_layer_norm.bias"])
        x = _layer_norm(x + _ffn(st, p, x), st[p + ".final_layer_norm.weight"], st[p + ".final_layer_norm.bias"])
    g = np.asarray(goal, np.float32).reshape(-1, 2, 1)  # two tokens of one scalar: (B, 2, 1)
    y = g @ st["decoder.linear.weight"].T + st["decoder.linear.bias"]  # (B, 2, 32)
    for i in range(LAYERS):
        p = "decoder.layers.%d" % i
        y = _layer_norm(y + _attention(st, p + ".encoder_attn", y, x), st[p + ".encoder_attn_layer_norm.weight"],
                        st[p + ".encoder_attn_layer_norm.bias"])
        y = _layer_norm(y + _ffn(st, p, y), st[p + ".final_layer_norm.weight"], st[p + ".final_layer_norm.bias"])
    out = y.reshape(-1, 2 * WIDTH) @ st["prediction_head.weight"].T + st["prediction_head.bias"]
    return out.astype(np.float32)


# ------------------------------------------------------------------------------------------------ torch module
def _torch_module() -> Any:
    import torch
    from torch import nn

    class _Attention(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.q_proj = nn.Linear(WIDTH, WIDTH, bias=False)
            self.k_proj = nn.Linear(WIDTH, WIDTH, bias=False)
            self.v_proj = nn.Linear(WIDTH, WIDTH, bias=False)
            self.out_proj = nn.Linear(WIDTH, WIDTH, bias=False)

        def forward(self, q_in, kv_in):  # (B, Nq, D), (B, Nk, D)
            b, nq, d = q_in.shape
            nk = kv_in.shape[1]
            q = self.q_proj(q_in).view(b, nq, HEADS, d // HEADS).transpose(1, 2)
            k = self.k_proj(kv_in).view(b, nk, HEADS, d // HEADS).transpose(1, 2)
            v = self.v_proj(kv_in).view(b, nk, HEADS, d // HEADS).transpose(1, 2)
            p = torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(d), dim=-1)
            return self.out_proj((p @ v).transpose(1, 2).reshape(b, nq, d))

    class _FFN(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.w_1 = nn.Linear(WIDTH, FFN)
            self.w_2 = nn.Linear(FFN, WIDTH)

        def forward(self, x):
            return self.w_2(torch.relu(self.w_1(x)))

    class _EncoderLayer(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.self_attn = _Attention()
            self.self_attn_layer_norm = nn.LayerNorm(WIDTH)
            self.PositionWiseFeedForward = _FFN()
            self.final_layer_norm = nn.LayerNorm(WIDTH)

        def forward(self, x):
            x = self.self_attn_layer_norm(x + self.self_attn(x, x))
            return self.final_layer_norm(x + self.PositionWiseFeedForward(x))

    class _DecoderLayer(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.self_attn_layer_norm = nn.LayerNorm(WIDTH)  # in the release, unused (no decoder self-attention)
            self.encoder_attn = _Attention()
            self.encoder_attn_layer_norm = nn.LayerNorm(WIDTH)
            self.PositionWiseFeedForward = _FFN()
            self.final_layer_norm = nn.LayerNorm(WIDTH)

        def forward(self, y, mem):
            y = self.encoder_attn_layer_norm(y + self.encoder_attn(y, mem))
            return self.final_layer_norm(y + self.PositionWiseFeedForward(y))

    class _Embedding(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.linear = nn.Linear(PATCH, WIDTH)
            self.pos_embed = nn.Parameter(torch.zeros(PATCHES, WIDTH))

        def forward(self, scan):
            return self.linear(scan.view(-1, PATCHES, PATCH)) + self.pos_embed

    class _Encoder(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.embedding = _Embedding()
            self.layers = nn.ModuleList([_EncoderLayer() for _ in range(LAYERS)])

        def forward(self, scan):
            x = self.embedding(scan)
            for layer in self.layers:
                x = layer(x)
            return x

    class _Decoder(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.linear = nn.Linear(1, WIDTH)
            self.layers = nn.ModuleList([_DecoderLayer() for _ in range(LAYERS)])

        def forward(self, goal, mem):
            y = self.linear(goal.view(-1, 2, 1))
            for layer in self.layers:
                y = layer(y, mem)
            return y

    class ReleaseTransformerModule(nn.Module):
        """The released network; ``forward(scan (B, 720), goal (B, 2)) -> (B, 2)``."""

        def __init__(self) -> None:
            super().__init__()
            self.encoder = _Encoder()
            self.decoder = _Decoder()
            self.prediction_head = nn.Linear(2 * WIDTH, 2)

        def forward(self, scan, goal):
            y = self.decoder(goal, self.encoder(scan))
            return self.prediction_head(y.reshape(y.shape[0], 2 * WIDTH))

    return ReleaseTransformerModule


def ReleaseTransformer(state: Optional[Dict[str, np.ndarray]] = None) -> Any:
    """The released network as a torch ``nn.Module`` (eval mode), with ``state`` (numpy or tensors) loaded."""
    import torch

    module = _torch_module()()
    if state is not None:
        module.load_state_dict({k: torch.as_tensor(np.asarray(v)) for k, v in state.items()}, strict=True)
    return module.eval()


# ------------------------------------------------------------------------------------------------ run-time rules
def savgol_smooth(points: np.ndarray, window: int = 19, order: int = 3) -> np.ndarray:
    """Savitzky–Golay smoothing of a plan ``(n, 2)`` along its index, as ``scipy.signal.savgol_filter(points,
    window, order, axis=0)`` (its default ``mode='interp'``: a polynomial fit over the first / last window at
    the ends). Plans shorter than the window are returned unchanged."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    n = len(pts)
    if window < 1 or window % 2 == 0 or order >= window:
        raise ReleaseError("savgol window=%r must be odd and > order=%r" % (window, order))
    if n < window:
        return pts.copy()
    half = window // 2
    t = np.arange(-half, half + 1, dtype=np.float64)
    vander = np.vander(t, order + 1, increasing=True)  # (window, order + 1)
    coeffs = np.linalg.pinv(vander)[0]  # value at the centre
    out = np.empty_like(pts)
    for d in range(2):
        out[half : n - half, d] = np.convolve(pts[:, d], coeffs[::-1], mode="valid")
    tw = np.arange(window, dtype=np.float64)
    for sl, rows in ((slice(0, window), np.arange(0, half)), (slice(n - window, n), np.arange(n - half, n))):
        seg = pts[sl]
        base = sl.start
        for d in range(2):
            poly = np.polyfit(tw, seg[:, d], order)
            out[rows, d] = np.polyval(poly, rows - base)
    return out


@dataclass(frozen=True)
class ReleaseRules:
    """The submission's run-time rules (defaults = the release at 1.5 m/s; ``v_scale`` 0 = the trial's max_v)."""

    v_scale: float = 0.0  # m/s per unit of v̂ and the forward limit; 0: the trial's max speed (release: 1.5)
    v_min: float = -0.5  # m/s, the reverse limit
    w_scale: float = 1.2  # rad/s per unit of ŵ, and the turn limit
    slow_distance: float = 2.5  # m: below this front range the speed scales with range / slow_distance
    slow_beams: Tuple[int, int] = (253, 466)  # the front beams the slow-down reads (inclusive)
    lookahead: float = 2.0  # m
    smooth_window: int = 19
    smooth_order: int = 3

    def check(self) -> ReleaseRules:
        for name in ("w_scale", "slow_distance", "lookahead"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ReleaseError("lics_release %s=%r must be a positive number" % (name, v))
        if not (math.isfinite(self.v_scale) and self.v_scale >= 0):
            raise ReleaseError("lics_release v_scale=%r must be >= 0 (0: the trial's max speed)" % (self.v_scale,))
        if not (math.isfinite(self.v_min) and self.v_min <= 0):
            raise ReleaseError("lics_release v_min=%r must be <= 0 m/s" % (self.v_min,))
        a, b = self.slow_beams
        if not (0 <= a <= b < RELEASE_BEAMS):
            raise ReleaseError("lics_release slow_beams=%r must lie in 0..%d" % (self.slow_beams, RELEASE_BEAMS - 1))
        if self.smooth_window % 2 == 0 or self.smooth_order >= self.smooth_window:
            raise ReleaseError("lics_release smooth_window=%r must be odd and > smooth_order=%r"
                               % (self.smooth_window, self.smooth_order))
        return self


class ReleasePolicy:
    """The released weights with the submission's run-time rules, as a :class:`lics.policies.Policy`.

    Args:
        state: :func:`load_release_state`.
        max_v, max_w: the trial's limits (the command is clipped to them as well).
        rules: :class:`ReleaseRules`.
        backend: ``numpy`` (default) or ``torch``.
    """

    name = "lics_release"

    def __init__(self, state: Dict[str, np.ndarray], max_v: float, max_w: float,
                 rules: Optional[ReleaseRules] = None, backend: str = "numpy") -> None:
        self.state = state
        self.max_v = float(max_v)
        self.max_w = float(max_w)
        self.rules = (rules or ReleaseRules()).check()
        self.v_scale = self.rules.v_scale or self.max_v
        if backend == "numpy":
            self._run = lambda s, g: numpy_forward(state, s, g)
        elif backend == "torch":
            import torch

            module = ReleaseTransformer(state)

            def run(s: np.ndarray, g: np.ndarray) -> np.ndarray:
                with torch.no_grad():
                    return module(torch.as_tensor(s, dtype=torch.float32),
                                  torch.as_tensor(g, dtype=torch.float32)).numpy()

            self._run = run
        else:
            raise ReleaseError("lics_release backend=%r must be numpy or torch" % (backend,))
        self.backend = backend
        self.errors = 0

    def reset(self) -> None:
        pass

    def _stop(self, msg: str, *args: Any) -> Action:
        self.errors += 1
        if self.errors == 1:
            log.warning("lics_release: " + msg + "; stopping (further problems counted in .errors)", *args)
        return STOP

    def inputs(self, obs: Observation) -> Optional[Tuple[np.ndarray, np.ndarray, float]]:
        """``(scan (720,), goal (2,), front_min)`` for ``obs``, or None when there is no usable plan."""
        spec = obs.scan.spec
        ranges = np.asarray(obs.scan.ranges, dtype=np.float64).reshape(-1)
        if ranges.shape[0] != RELEASE_BEAMS:
            raise ReleaseError("scan has %d beams, the release takes %d" % (ranges.shape[0], RELEASE_BEAMS))
        scan = np.clip(clean_ranges(ranges, spec.range_min, spec.range_max, LASER_CLIP), 0.0, LASER_CLIP)
        if obs.plan is None or len(obs.plan) == 0:
            return None
        pts = savgol_smooth(obs.plan.points, self.rules.smooth_window, self.rules.smooth_order)
        lg = local_goal(Path(pts, frame_id=obs.plan.frame_id), obs.pose, self.rules.lookahead)
        if not lg.valid:
            return None
        a, b = self.rules.slow_beams
        return scan, np.array(lg.unit), float(np.min(scan[a : b + 1]))

    def act(self, obs: Observation) -> Action:
        try:
            got = self.inputs(obs)
        except (ReleaseError, ValueError, TypeError, AttributeError) as exc:
            return self._stop("cannot build the input (%s)", exc)
        if got is None:
            return self._stop("no usable global plan (plan=%s)", None if obs.plan is None else len(obs.plan))
        scan, goal, front = got
        try:
            out = self._run(scan.reshape(1, -1).astype(np.float32), goal.reshape(1, 2).astype(np.float32))
            vh, wh = float(out[0, 0]), float(out[0, 1])
        except Exception as exc:  # noqa: BLE001 - an inference failure stops the robot
            return self._stop("inference failed (%s)", exc)
        if not (math.isfinite(vh) and math.isfinite(wh)):
            return self._stop("network output is not finite (%r, %r)", vh, wh)
        r = self.rules
        m = front / r.slow_distance if front < r.slow_distance else 1.0
        v = min(max(vh * self.v_scale * m, r.v_min), self.v_scale)
        w = min(max(wh * r.w_scale, -r.w_scale), r.w_scale)
        return Action(min(max(v, -self.max_v), self.max_v), min(max(w, -self.max_w), self.max_w))


def _resolve(path: str) -> str:
    if os.path.isabs(path) or os.path.exists(path):
        return path
    root = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
    alt = os.path.join(root, path)
    return alt if os.path.exists(alt) else path


def make_release(max_v: float, max_w: float, model: str = DEFAULT_RELEASE, backend: str = "numpy",
                 v_scale: Any = 0.0, v_min: Any = -0.5, w_scale: Any = 1.2, slow_distance: Any = 2.5,
                 lookahead: Any = 2.0, smooth_window: Any = 19, smooth_order: Any = 3,
                 **options: Any) -> ReleasePolicy:
    """Factory registered as ``lics_release``: the released weights at ``model`` with their run-time rules.

    Args:
        max_v, max_w: the trial's limits.
        model: the released ``.pth`` (default ``../shared/peer/lics_release_transformer_99.pth``, relative to the
            working directory or the package root).
        backend: ``numpy`` or ``torch``.
        v_scale, v_min, w_scale, slow_distance, lookahead, smooth_window, smooth_order: :class:`ReleaseRules`.

    Raises:
        ReleaseError: missing or wrong weights, an unknown option or a bad value.
    """
    if options:
        raise ReleaseError("unknown options for lics_release: %s" % ", ".join(sorted(options)))
    try:
        rules = ReleaseRules(v_scale=float(v_scale), v_min=float(v_min), w_scale=float(w_scale),
                             slow_distance=float(slow_distance), lookahead=float(lookahead),
                             smooth_window=int(smooth_window), smooth_order=int(smooth_order)).check()
    except (TypeError, ValueError) as exc:
        raise ReleaseError("lics_release options: %s" % exc) from None
    return ReleasePolicy(load_release_state(_resolve(str(model))), max_v, max_w, rules, backend=str(backend))

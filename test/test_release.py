"""The released LiCS weights as the peer policy ``lics_release``: safe loading, forward parity, run-time rules.

Tests that need the authors' files read ``../shared/peer/`` and skip, saying so, only when that folder is absent.
"""

from __future__ import annotations

import collections
import os

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from lics.barn import TrialConfig, run_trial  # noqa: E402
from lics.learning.release import (  # noqa: E402
    ReleaseError,
    ReleasePolicy,
    ReleaseRules,
    ReleaseTransformer,
    load_release_state,
    make_release,
    numpy_forward,
    savgol_smooth,
)
from lics.planning.base import make_planner  # noqa: E402
from lics.policies import make_policy  # noqa: E402
from lics.types import Action, Observation, Path, Pose2D, Scan, ScanSpec  # noqa: E402
from lics.world import generate_world  # noqa: E402

PEER = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "peer")
RELEASE = os.path.join(PEER, "lics_release_transformer_99.pth")
needs_peer = pytest.mark.skipif(not os.path.exists(RELEASE),
                                reason="the authors' release ../shared/peer/lics_release_transformer_99.pth is absent")


def _random_state(seed: int = 0):
    torch.manual_seed(seed)
    module = ReleaseTransformer()
    with torch.no_grad():
        module.encoder.embedding.pos_embed.normal_(0, 0.5)
    return collections.OrderedDict((k, v.detach().clone()) for k, v in module.state_dict().items())


def _inputs(n: int, seed: int = 1):
    rng = np.random.default_rng(seed)
    scan = rng.uniform(0.0, 5.0, (n, 720)).astype(np.float32)
    goal = rng.normal(size=(n, 2)).astype(np.float32)
    return scan, goal / np.linalg.norm(goal, axis=1, keepdims=True)


def test_numpy_and_torch_forwards_agree_on_random_weights(tmp_path):
    path = str(tmp_path / "w.pth")
    torch.save(_random_state(), path)
    state = load_release_state(path)
    scan, goal = _inputs(16)
    with torch.no_grad():
        ref = ReleaseTransformer(state)(torch.as_tensor(scan), torch.as_tensor(goal)).numpy()
    np.testing.assert_allclose(numpy_forward(state, scan, goal), ref, atol=2e-5)


@needs_peer
def test_the_release_loads_safely_and_both_forwards_agree():
    state = load_release_state(RELEASE)
    assert sum(v.size for v in state.values()) == 127586  # the release's parameter count
    scan, goal = _inputs(32, seed=3)
    with torch.no_grad():
        ref = ReleaseTransformer(state)(torch.as_tensor(scan), torch.as_tensor(goal)).numpy()
    out = numpy_forward(state, scan, goal)
    np.testing.assert_allclose(out, ref, atol=2e-5)
    assert np.std(out[:, 1]) > 0.05  # the weights do something: ŵ depends on the input


class _Payload:  # not a tensor: weights_only loading must refuse it
    def __reduce__(self):
        return (os.getcwd, ())


def test_loading_refuses_pickled_code_wrong_keys_and_missing_files(tmp_path):
    bad = str(tmp_path / "code.pth")
    torch.save({"x": _Payload()}, bad)
    with pytest.raises(ReleaseError, match="tensors-only"):
        load_release_state(bad)
    st = _random_state()
    del st["prediction_head.bias"]
    st["extra"] = torch.zeros(1)
    wrong = str(tmp_path / "wrong.pth")
    torch.save(st, wrong)
    with pytest.raises(ReleaseError, match="missing keys.*prediction_head.bias"):
        load_release_state(wrong)
    with pytest.raises(ReleaseError, match="not found"):
        load_release_state(str(tmp_path / "nothing.pth"))
    with pytest.raises(ReleaseError, match="unknown options"):
        make_release(1.5, 3.14, model=wrong, colour="red")


def _savgol_brute(pts, window, order):
    """scipy's savgol_filter(mode='interp') by definition: a least-squares polynomial per window."""
    n, half = len(pts), window // 2
    out = np.empty_like(pts)
    for i in range(n):
        lo = min(max(i - half, 0), n - window)
        t = np.arange(lo, lo + window, dtype=np.float64)
        for d in range(2):
            out[i, d] = np.polyval(np.polyfit(t, pts[lo : lo + window, d], order), i)
    return out


def test_savgol_is_a_least_squares_cubic_per_window():
    rng = np.random.default_rng(4)
    pts = np.cumsum(rng.normal(size=(60, 2)), axis=0)
    np.testing.assert_allclose(savgol_smooth(pts, 19, 3), _savgol_brute(pts, 19, 3), atol=1e-8)
    line = np.stack([np.linspace(0, 3, 40), 0.5 * np.linspace(0, 3, 40) ** 2], axis=1)
    np.testing.assert_allclose(savgol_smooth(line, 19, 3), line, atol=1e-9)  # a cubic fit keeps a parabola
    assert np.array_equal(savgol_smooth(pts[:10], 19, 3), pts[:10])  # shorter than the window: unchanged


def test_run_time_rules_scale_and_clip(tmp_path):
    path = str(tmp_path / "w.pth")
    torch.save(_random_state(), path)
    state = load_release_state(path)
    policy = ReleasePolicy(state, max_v=1.5, max_w=3.14, rules=ReleaseRules())
    policy._run = lambda s, g: np.array([[2.0, -3.0]], np.float32)  # a saturated network
    spec = ScanSpec(beams=720)
    plan = Path(np.stack([np.zeros(50), np.linspace(0, 10, 50)], axis=1))
    far = Observation(scan=Scan(np.full(720, np.inf), spec), pose=Pose2D(0, 0, 1.57), velocity=Action(0, 0),
                      plan=plan, goal=np.array([0.0, 10.0]), stamp=0.0)
    assert policy.act(far) == Action(1.5, -1.2)  # v ≤ v_scale, |ω| ≤ 1.2
    near = np.full(720, np.inf)
    near[300] = 1.0  # a return 1 m ahead: m = 1 / 2.5
    obs = Observation(scan=Scan(near, spec), pose=far.pose, velocity=far.velocity, plan=plan, goal=far.goal,
                      stamp=0.0)
    assert policy.act(obs).v == pytest.approx(min(2.0 * 1.5 * 0.4, 1.5))
    none = Observation(scan=far.scan, pose=far.pose, velocity=far.velocity, plan=None, goal=far.goal, stamp=0.0)
    assert policy.act(none) == Action(0.0, 0.0) and policy.errors == 1  # no plan: stop, never raise
    with pytest.raises(ReleaseError, match="v_min"):
        ReleaseRules(v_min=0.3).check()


@needs_peer
def test_lics_release_drives_a_generated_world_with_the_reference_plan():
    world = generate_world(8)
    policy = make_policy("lics_release", max_v=1.5, max_w=3.14, model=RELEASE)
    r = run_trial(world, policy, make_planner("reference", world=world), TrialConfig(max_v=1.5, seed=0))
    assert r.success, r.out_line()

"""``LicsPolicy``: the learned local planner behind the :class:`lics.policies.Policy` protocol.

Built from a model path alone (``models/NAME.pt``): by default from its run-time artifact, ``NAME.onnx`` +
``NAME.runtime.json`` (:mod:`lics.inference.artifact`, verified at load, no torch), which says which network it
is, how many beams it takes, the laser clip and lookahead it was trained with, and the action scales; the torch
back-ends (``backend=torch`` / ``torchscript``) load the ``.pt`` itself. ``act()`` builds the input with the
same code as the dataset (:func:`lics.data.features.model_input`), runs the network, de-normalises by the
model's scales and clips to the trial's limits. It never raises: bad input gives ``STOP`` and a log line; a
non-finite network output also sets :attr:`LicsPolicy.fault` until :meth:`LicsPolicy.reset`.

This module imports no torch (the run time on a robot has none).
"""

from __future__ import annotations

import logging
import math
import os
import threading
from typing import Any, Dict, Optional, Tuple

import numpy as np

from lics.data.features import FeatureError, InputSpec, model_input
from lics.inference.artifact import ArtifactError, RuntimeModel, load_runtime_model
from lics.types import STOP, Action, Observation, Path

__all__ = ["DEFAULT_MODEL", "LicsPolicy", "LicsPolicyError", "make_lics", "resolve_model_path"]

log = logging.getLogger(__name__)

DEFAULT_MODEL = "models/lics.pt"
ACTION_MODES = ("clip", "scale")

_cache_lock = threading.Lock()
_cache: Dict[Tuple[str, float, float, str, str], Tuple[RuntimeModel, Any]] = {}
BACKENDS = ("auto", "onnx", "torchscript", "torch")


class LicsPolicyError(ValueError):
    """Invalid options for the LiCS policy (the model file's own errors are
    :class:`lics.inference.artifact.ArtifactError`)."""


class LicsPolicy:
    """The LiCS network as a :class:`~lics.policies.Policy`.

    Args:
        checkpoint: the model's description (:class:`lics.inference.artifact.RuntimeModel`, or a torch
            :class:`lics.learning.checkpoint.Checkpoint`): ``input_spec``, ``max_v``, ``max_w``.
        runner: its inference back-end (``run(scan, goal)``; see :mod:`lics.inference.runners`).
        max_v: the trial's forward-speed limit, m/s.
        max_w: the trial's turn-rate limit, rad/s.
        lookahead: L in metres; ``None`` uses the checkpoint's (2 m in simulation, 1 m on the real Jackal).
        action_mode: ``clip`` de-normalises with the checkpoint's scales and clips to the trial limits;
            ``scale`` de-normalises with the trial limits (a slower trial then scales the whole action).
        escape: run the expert's escape memory (:class:`lics.experts.escape.EscapeMemory`, FSMT's settings):
            when the robot makes no progress toward the plan's end for its progress window, the local goal comes
            from an A* path on a costmap of the scans seen so far for a while, exactly as the FSMT expert did
            while it was recorded (the bags carry that guide). ``False``: the purely reactive network.
        recovery: :class:`lics.experts.escape.StallRecovery`: after 1 s without getting anywhere (the network
            commands nothing, dithers, or its command is held back downstream), a recovery of up to 1.2 s (see
            ``guided_recovery``; unguided: rotate in place the way the footprint can turn, toward the more open
            side if both are free, else back up if that is free), then the network again; each recovery is also
            a stuck event of the escape memory, which then guides at once, as FSMT's recoveries make it do. The
            network's own reversals are dropped where they would sweep into what the laser saw behind the
            robot (it is blind there), keeping their turn when turning in place is free.
        guided_recovery: with the escape memory, a recovery asks it for the way out at once (A* on the memory
            costmap) and drives the free motion primitive (in place or backing up first, forward only when
            neither helps) that ends nearest that path 1 m ahead; when nothing gets nearer, the one that leaves
            the most room; the unguided rotation when there is no path. A second stall in the same trap, or
            circling at speed, chains such primitives for up to 4 s (see :class:`StallConfig`).
        background_replan: the escape memory searches in a worker thread (``lics_node`` sets it: the control
            step never waits for an A* search); off in simulation, where it must be deterministic.
    """

    name = "lics"

    def __init__(self, checkpoint: Any, runner: Any, max_v: float, max_w: float,
                 lookahead: Optional[float] = None, action_mode: str = "clip", escape: bool = True,
                 recovery: bool = True, background_replan: bool = False, guided_recovery: bool = True) -> None:
        if action_mode not in ACTION_MODES:
            raise LicsPolicyError("action_mode=%r must be one of %s" % (action_mode, ", ".join(ACTION_MODES)))
        self.checkpoint = checkpoint
        self.runner = runner
        self.max_v = float(max_v)
        self.max_w = float(max_w)
        spec = checkpoint.input_spec
        self.spec = InputSpec(spec.beams, spec.laser_clip, float(lookahead) if lookahead else spec.lookahead).check()
        if action_mode == "scale":
            self._scale = (self.max_v, self.max_w)
        else:
            self._scale = (checkpoint.max_v, checkpoint.max_w)
        self.backend = getattr(runner, "name", "?")
        self.errors = 0
        self.fault: Optional[str] = None  # set when the network's output is not finite; cleared by reset()
        self._warned = set()
        self.escape: Optional[Any] = None
        if escape:
            from lics.experts.escape import EscapeMemory
            from lics.experts.fsmt import FsmtConfig

            self.escape = EscapeMemory(FsmtConfig().escape_config(), background=background_replan)
        self.guide_plan: Optional[np.ndarray] = None
        self.recovery: Optional[Any] = None
        if recovery:
            from lics.experts.escape import StallConfig, StallRecovery

            self.recovery = StallRecovery(StallConfig(guided=bool(guided_recovery)))
        self.recovering = False

    def reset(self) -> None:
        self.fault = None
        self.guide_plan = None
        self.recovering = False
        if self.escape is not None:
            self.escape.reset()
        if self.recovery is not None:
            self.recovery.reset()

    def _plan(self, obs: Observation) -> Any:
        """The plan to take the local goal from: the given one, or the escape memory's path while it guides."""
        self.guide_plan = None
        self._escape_ran = False
        plan = obs.plan
        if self.escape is None or plan is None or len(plan) == 0 or not math.isfinite(float(obs.stamp)):
            return plan
        pts = np.asarray(plan.points, dtype=np.float64).reshape(-1, 2)
        if not np.all(np.isfinite(pts)):
            return plan
        guide, guided = self.escape.guide(obs.scan, obs.pose, pts, float(obs.stamp))
        self._escape_ran = True
        if not guided:
            return plan
        self.guide_plan = guide
        return Path(guide, frame_id=plan.frame_id)

    def _warn(self, key: str, msg: str, *args: Any) -> None:
        self.errors += 1
        if key not in self._warned:  # once per kind of problem, not 20 times a second
            self._warned.add(key)
            log.warning(msg + " (further occurrences counted in LicsPolicy.errors)", *args)

    def act(self, obs: Observation) -> Action:
        try:
            scan = obs.scan
            plan = self._plan(obs)
            x = model_input(scan.ranges, scan.spec.range_min, scan.spec.range_max, plan, obs.pose, self.spec)
        except (FeatureError, ValueError, TypeError, AttributeError) as exc:
            self._warn("input", "LiCS: cannot build the model input (%s); stopping", exc)
            return STOP
        if not x.valid:
            self._warn("plan", "LiCS: no usable global plan yet (plan=%s); stopping",
                       None if obs.plan is None else "%d points" % len(obs.plan))
            return STOP
        try:
            out = self.runner.run(x.scan.reshape(1, -1), x.goal.reshape(1, 2))
            vn, wn = float(out[0, 0]), float(out[0, 1])
        except Exception as exc:  # a back-end failure must stop the robot, not crash the node
            self._warn("infer", "LiCS: inference failed on back-end %s (%s); stopping", self.backend, exc)
            return STOP
        if not (math.isfinite(vn) and math.isfinite(wn)):
            self.fault = "the network's output is not finite (%r, %r)" % (vn, wn)
            self._warn("nan", "LiCS: %s; stopping", self.fault)
            return STOP
        action = self._clip(vn * self._scale[0], wn * self._scale[1])
        if self.recovery is not None and math.isfinite(float(obs.stamp)):
            mv, mw = (float(obs.velocity.v), float(obs.velocity.w)) if obs.velocity is not None else (0.0, 0.0)
            now = float(obs.stamp)
            before = self.recovery.recoveries
            asked = []

            def way_out() -> Optional[np.ndarray]:  # called only when a recovery starts: a stuck event + its path
                asked.append(True)
                if self.escape is None:
                    return None
                if not self._escape_ran:  # no usable plan this step: no memory path either
                    self.escape.stuck(now)
                    return None
                return self.escape.way_out(obs.pose, now)

            v, w, self.recovering = self.recovery.filter(action.v, action.w, obs.scan, mv, now, mw, obs.pose,
                                                         guide=way_out)
            if self.escape is not None and self.recovery.recoveries > before and not asked:
                self.escape.stuck(now)  # as FSMT reports its recoveries: guide from now on
            # a reversal into something the laser saw a moment ago but cannot see now: turn in place, or stop
            v, w = self.recovery.blind_safe(v, w, obs.pose)
            action = self._clip(v, w)
        return action

    def _clip(self, v: float, w: float) -> Action:
        """``(v, w)`` clipped to the trial's limits."""
        return Action(min(self.max_v, max(-self.max_v, v)), min(self.max_w, max(-self.max_w, w)))

    def act_batch(self, scans: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """Raw network on prepared inputs ``scans`` (B, H), ``goals`` (B, 2) -> SI actions (B, 2), unclipped."""
        out = self.runner.run(np.ascontiguousarray(scans, np.float32), np.ascontiguousarray(goals, np.float32))
        return out * np.array(self._scale, dtype=np.float32)


_PACKAGE_ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))


def resolve_model_path(path: str) -> str:
    """``path`` as given when it exists; a relative path missing from the working directory is looked up in the
    package root (so ``models/lics.pt`` works from any directory, e.g. under roslaunch)."""
    if os.path.isabs(path) or os.path.exists(path):
        return path
    alt = os.path.join(_PACKAGE_ROOT, path)
    return alt if os.path.exists(alt) else path


def _load_cached(path: str, backend: str, expect_arch: Optional[str]) -> Tuple[Any, Any]:
    """Loads a model and builds its runner once per process (a benchmark builds a policy per trial).

    ``auto`` / ``onnx``: the run-time artifact (no torch). ``torch`` / ``torchscript``: the checkpoint itself,
    with torch (a training environment).
    """
    if backend not in BACKENDS:
        raise LicsPolicyError("backend=%r must be one of %s" % (backend, ", ".join(BACKENDS)))
    stamps = []
    for f in (path, os.path.splitext(path)[0] + ".onnx"):
        try:
            stamps.append(os.path.getmtime(f))
        except OSError:
            stamps.append(-1.0)
    key = (os.path.abspath(path), stamps[0], stamps[1], backend, expect_arch or "")
    with _cache_lock:
        hit = _cache.get(key)
    if hit is not None:
        return hit
    if backend in ("auto", "onnx"):
        model, runner = load_runtime_model(path, expect_arch=expect_arch)
    else:
        try:
            from lics.learning.checkpoint import load_checkpoint
            from lics.learning.export import ExportError, make_runner
        except ImportError as exc:
            raise ArtifactError("backend=%s needs torch (%s); the run time uses backend=onnx"
                                % (backend, exc)) from None
        model = load_checkpoint(path, expect_arch=expect_arch)
        try:
            runner = make_runner(model.model, model.config.beams, backend=backend)
        except ExportError as exc:
            raise ArtifactError("%s: inference back-end %r: %s" % (path, backend, exc)) from None
    with _cache_lock:
        _cache[key] = (model, runner)
    return model, runner


def make_lics(max_v: float, max_w: float, model: str = DEFAULT_MODEL, backend: str = "auto",
              lookahead: Optional[float] = None, action_mode: str = "clip", arch: Optional[str] = None,
              escape: Any = True, recovery: Any = True, background_replan: Any = False,
              guided_recovery: Any = True, **options: Any) -> LicsPolicy:
    """Factory registered as ``lics`` in :func:`lics.policies.make_policy`.

    Args:
        max_v: the trial's speed limit, m/s.
        max_w: the trial's turn-rate limit, rad/s.
        model: checkpoint path.
        backend: ``auto`` or ``onnx`` (the run-time artifact ``NAME.onnx`` + ``NAME.runtime.json``, onnxruntime,
            no torch), ``torchscript`` or ``torch`` (the ``.pt`` with torch).
        lookahead: override of the checkpoint's L, m.
        action_mode: ``clip`` or ``scale`` (see :class:`LicsPolicy`).
        arch: when given, the checkpoint must be of this architecture.
        escape: the escape memory (see :class:`LicsPolicy`); ``false`` for the purely reactive network.
        recovery: the stall recovery (see :class:`LicsPolicy`); ``false`` turns it off.
        background_replan: escape searches in a worker thread (see :class:`LicsPolicy`).
        guided_recovery: recoveries follow the escape memory's way out (see :class:`LicsPolicy`); ``false``: the
            unguided rotation only.

    Raises:
        ArtifactError: the model is missing, stale, corrupt, tampered, of another architecture or not finite (a
            :class:`lics.learning.checkpoint.CheckpointError` for the torch back-ends).
        LicsPolicyError: unknown options.
    """
    if options:
        raise LicsPolicyError("unknown options for the lics policy: %s" % ", ".join(sorted(options)))
    ckpt, runner = _load_cached(resolve_model_path(str(model)), backend, arch)
    flags = {"escape": escape, "recovery": recovery, "background_replan": background_replan,
             "guided_recovery": guided_recovery}
    for name, value in flags.items():
        if isinstance(value, str):
            if value.lower() not in ("true", "false", "1", "0", "on", "off"):
                raise LicsPolicyError("%s=%r: use true or false" % (name, value))
            flags[name] = value.lower() in ("true", "1", "on")
    return LicsPolicy(ckpt, runner, max_v, max_w, lookahead=lookahead, action_mode=action_mode,
                      escape=bool(flags["escape"]), recovery=bool(flags["recovery"]),
                      background_replan=bool(flags["background_replan"]),
                      guided_recovery=bool(flags["guided_recovery"]))

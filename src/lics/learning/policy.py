"""``LicsPolicy``: the learned local planner behind the :class:`lics.policies.Policy` protocol.

Built from a model path alone (``models/NAME.pt``): by default from its run-time artifact, ``NAME.onnx`` +
``NAME.runtime.json`` (+ its split form ``NAME.runtime.npz``; :mod:`lics.inference.artifact`, verified at load, no
torch), which says which network it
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
from lics.inference.artifact import ArtifactError, RuntimeModel, artifact_paths, load_runtime_model
from lics.runtime.layers import StepContext
from lics.types import STOP, Action, Observation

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
        chain: a named composition of the run-time layers (:data:`lics.runtime.chains.CHAINS`: ``shipped``,
            ``paper``, ``paper_safety``, ...) instead of the three flags above; the layers run around the
            network in the chain's order (:mod:`lics.runtime.layers`).
    """

    name = "lics"

    def __init__(self, checkpoint: Any, runner: Any, max_v: float, max_w: float,
                 lookahead: Optional[float] = None, action_mode: str = "clip", escape: bool = True,
                 recovery: bool = True, background_replan: bool = False, guided_recovery: bool = True,
                 chain: Optional[str] = None, motion: bool = True, dynamics: Any = None,
                 motion_options: Optional[dict] = None) -> None:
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
        from lics.runtime.chains import Chain, build_layers, get_chain

        if chain:
            self.chain = get_chain(str(chain))
            self.chain_name = str(chain)
        else:  # the flags: the shipped chain or one of its ablations
            self.chain = Chain(bool(escape), bool(recovery), bool(guided_recovery), None, "from flags",
                               motion=bool(motion))
            self.chain_name = "shipped" if (escape and recovery and guided_recovery and motion) else "custom"
        self.layers = build_layers(self.chain, background_replan=bool(background_replan), dynamics=dynamics,
                                   motion_options=motion_options)
        self.guide_plan: Optional[np.ndarray] = None
        from lics.runtime.warm import warm_kernels

        warm_kernels()  # the first act() does not wait for numba

    @property
    def escape(self) -> Optional[Any]:
        """The guide's escape memory (:class:`lics.runtime.guide.EscapeMemory`), or None without a guide."""
        return next((layer.memory for layer in self.layers if layer.name == "guide"), None)

    @property
    def recovery(self) -> Optional[Any]:
        """The stall recovery (:class:`lics.runtime.recovery.StallRecovery`), or None without one."""
        return next((layer.recovery for layer in self.layers if layer.name == "recovery"), None)

    @property
    def recovering(self) -> bool:
        """Whether a layer drives a recovery now."""
        return any(layer.recovering for layer in self.layers)

    def reset(self) -> None:
        self.fault = None
        self.guide_plan = None
        for layer in self.layers:
            layer.reset()

    def _warn(self, key: str, msg: str, *args: Any) -> None:
        self.errors += 1
        if key not in self._warned:  # once per kind of problem, not 20 times a second
            self._warned.add(key)
            log.warning(msg + " (further occurrences counted in LicsPolicy.errors)", *args)

    def act(self, obs: Observation) -> Action:
        ctx = StepContext(self.max_v)
        self.guide_plan = None
        try:
            scan = obs.scan
            plan = obs.plan
            for layer in self.layers:  # before the network: the plan the local goal comes from
                plan = layer.plan(obs, plan, ctx)
            self.guide_plan = ctx.guide_plan
            pose = obs.pose if ctx.pose is None else ctx.pose
            x = model_input(scan.ranges, scan.spec.range_min, scan.spec.range_max, plan, pose, self.spec)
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
        for layer in self.layers:  # after the network: recovery, blind-side memory, safety check
            try:
                out = layer.command(obs, action, ctx)
                action = self._clip(out.v, out.w)
            except Exception as exc:  # noqa: BLE001 - a failing layer stops the robot, never the loop
                self._warn("layer-" + layer.name, "LiCS: run-time layer %s failed (%s: %s); stopping",
                           layer.name, type(exc).__name__, exc)
                return STOP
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
    for f in artifact_paths(path)[:2]:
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
              guided_recovery: Any = True, chain: Optional[str] = None, motion: Any = True,
              dynamics: Optional[str] = None, pace: Any = None, pace_standoff: Any = None, pace_floor: Any = None,
              pace_min: Any = None, pace_cone: Any = None,
              pace_turn: Any = None, govern: Any = None, adapt: Any = None, pace_lag: Any = None,
              **options: Any) -> LicsPolicy:
    """Factory registered as ``lics`` in :func:`lics.policies.make_policy`.

    Args:
        max_v: the trial's speed limit, m/s.
        max_w: the trial's turn-rate limit, rad/s.
        model: checkpoint path.
        backend: ``auto`` or ``onnx`` (the run-time artifact ``NAME.onnx`` + ``NAME.runtime.json``, in its split
            form ``NAME.runtime.npz`` when there is one; onnxruntime and numba, no torch), ``torchscript`` or
            ``torch`` (the ``.pt`` with torch).
        lookahead: override of the checkpoint's L, m.
        action_mode: ``clip`` or ``scale`` (see :class:`LicsPolicy`).
        arch: when given, the checkpoint must be of this architecture.
        escape: the escape memory (see :class:`LicsPolicy`); ``false`` for the purely reactive network.
        recovery: the stall recovery (see :class:`LicsPolicy`); ``false`` turns it off.
        background_replan: escape searches in a worker thread (see :class:`LicsPolicy`).
        guided_recovery: recoveries follow the escape memory's way out (see :class:`LicsPolicy`); ``false``: the
            unguided rotation only.
        chain: a named composition of the run-time layers instead of the four flags (``shipped``, ``nomotion``,
            ``paper``, ``paper_safety``, ``norecovery``, ``reactive``, ``unguided``;
            :data:`lics.runtime.chains.CHAINS`).
        motion: the motion layer (:mod:`lics.runtime.motion`: the local goal from the pose predicted through the
            latency, and the braking governor); ``false`` turns it off.
        dynamics: the robot the motion layer assumes, a :mod:`lics.sim.dynamics` profile (default ``gazebo``).
        pace, pace_standoff, pace_floor, pace_min, pace_cone, pace_turn, govern: the motion layer's speed by
            clearance and braking governor (:class:`lics.runtime.motion.MotionLayer`: ``pace`` s of headway, 0
            turns it off; ``pace_standoff`` m; ``pace_floor`` a fraction of ``max_v``; ``pace_min`` m/s;
            ``pace_cone`` degrees; ``pace_turn`` ``scale`` or ``keep``; ``govern`` true or false; ``pace_lag`` s
            of headway per s of measured response); ``adapt`` true
            or false: the latency, lags and turn gain measured while driving replace the profile's; unset: the
            layer's defaults.

    Raises:
        ArtifactError: the model is missing, stale, corrupt, tampered, of another architecture or not finite (a
            :class:`lics.learning.checkpoint.CheckpointError` for the torch back-ends).
        LicsPolicyError: unknown options.
    """
    if options:
        raise LicsPolicyError("unknown options for the lics policy: %s" % ", ".join(sorted(options)))
    ckpt, runner = _load_cached(resolve_model_path(str(model)), backend, arch)
    flags = {"escape": escape, "recovery": recovery, "background_replan": background_replan,
             "guided_recovery": guided_recovery, "motion": motion}
    for name, value in flags.items():
        if isinstance(value, str):
            if value.lower() not in ("true", "false", "1", "0", "on", "off"):
                raise LicsPolicyError("%s=%r: use true or false" % (name, value))
            flags[name] = value.lower() in ("true", "1", "on")
    if chain:
        from lics.runtime.chains import get_chain

        get_chain(str(chain))  # an unknown name fails here, before the model is loaded
        if not all(flags[k] is True for k in ("escape", "recovery", "guided_recovery", "motion")):
            raise LicsPolicyError("chain=%r sets the layers; leave escape, recovery, guided_recovery and motion out"
                                  % chain)
    if dynamics is not None:
        from lics.sim.dynamics import DynamicsError, resolve_dynamics

        try:
            resolve_dynamics(str(dynamics))
        except DynamicsError as exc:
            raise LicsPolicyError("dynamics=%r: %s" % (dynamics, exc)) from None
    motion_options = _motion_options(pace=pace, pace_standoff=pace_standoff, pace_floor=pace_floor,
                                     pace_min=pace_min,
                                     pace_cone=pace_cone, pace_turn=pace_turn,
                                     govern=govern, adapt=adapt, pace_lag=pace_lag)
    return LicsPolicy(ckpt, runner, max_v, max_w, lookahead=lookahead, action_mode=action_mode,
                      escape=bool(flags["escape"]), recovery=bool(flags["recovery"]),
                      background_replan=bool(flags["background_replan"]),
                      guided_recovery=bool(flags["guided_recovery"]), chain=chain or None,
                      motion=bool(flags["motion"]), dynamics=dynamics, motion_options=motion_options)


def _motion_options(**given: Any) -> dict:
    """The motion layer's options that were given, checked and converted (strings from ``--policy-opt``)."""
    out = {}
    for key, value in given.items():
        if value is None:
            continue
        if key == "pace_turn":
            if str(value) not in ("keep", "scale"):
                raise LicsPolicyError("pace_turn=%r: use keep or scale" % (value,))
            out[key] = str(value)
        elif key in ("govern", "adapt"):
            text = str(value).lower()
            if text not in ("true", "false", "1", "0", "on", "off"):
                raise LicsPolicyError("%s=%r: use true or false" % (key, value))
            out[key] = text in ("true", "1", "on")
        else:
            try:
                number = float(value)
            except (TypeError, ValueError):
                number = float("nan")
            if not (math.isfinite(number) and number >= 0):
                raise LicsPolicyError("%s=%r must be a number >= 0" % (key, value))
            out[key] = number
    return out

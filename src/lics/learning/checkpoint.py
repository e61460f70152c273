"""Self-describing LiCS checkpoints: weights plus everything needed to rebuild and feed the network.

A checkpoint is one ``torch.save`` file holding only tensors and plain containers, so it loads with
``torch.load(weights_only=True)`` (never executed as an arbitrary pickle)::

    format          "lics-checkpoint"
    format_version  1
    model_config    ModelConfig.to_dict()
    state_dict      {name: float32 tensor}
    input_spec      {"beams": H, "laser_clip": m, "lookahead": m}
    action_scale    {"max_v": m/s, "max_w": rad/s}    network output (v, ω) = action / scale
    normalisation   human-readable description of every input/output normalisation
    data            training data summary (bags, samples, worlds, experts, noise σ)
    training        epochs, best epoch, losses, optimiser settings
    git_commit      commit of the code that trained it ("+dirty" when the tree had changes)
    created, lics_version
    digest          sha256 over everything above: a changed byte in weights or metadata is detected

The training-state file written each epoch for ``--resume`` uses the same loader (it adds the optimiser and
scheduler state and the RNG state under ``resume``).
"""

from __future__ import annotations

import datetime
import hashlib
import json
import os
import pickle
import subprocess
import zipfile
from dataclasses import dataclass
from typing import Any, Dict, Optional

import torch
from torch import nn

import lics
from lics.data.features import InputSpec
from lics.inference.artifact import ArtifactError
from lics.learning.models import ModelConfig, ModelError, build_model

__all__ = [
    "CHECKPOINT_FORMAT",
    "Checkpoint",
    "CheckpointError",
    "checkpoint_digest",
    "git_commit",
    "load_checkpoint",
    "save_checkpoint",
    "atomic_torch_save",
    "read_resume_state",
]

CHECKPOINT_FORMAT = "lics-checkpoint"
FORMAT_VERSION = 1
_HASHED_KEYS = (
    "format", "format_version", "model_config", "input_spec", "action_scale", "normalisation", "data", "training",
    "git_commit", "created", "lics_version",
)


class CheckpointError(ArtifactError):
    """A checkpoint that is missing, unreadable, tampered with, of another architecture or with non-finite weights
    (names the file). An :class:`lics.inference.artifact.ArtifactError`, so one ``except`` serves both formats."""


@dataclass(frozen=True)
class Checkpoint:
    """A loaded checkpoint: the network (eval mode, CPU) and its description."""

    path: str
    model: nn.Module
    config: ModelConfig
    input_spec: InputSpec
    max_v: float  # m/s, action scale
    max_w: float  # rad/s, action scale
    meta: Dict[str, Any]  # the whole file minus the state dict
    digest: str


def git_commit(root: Optional[str] = None) -> str:
    """The commit of the package source (``+dirty`` with uncommitted changes), or ``"unknown"``."""
    root = root or os.path.dirname(os.path.abspath(lics.__file__))
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], cwd=root, capture_output=True, text=True,
            timeout=5,
        ).stdout.strip()
        return sha + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _plain(obj: Any) -> Any:
    """A JSON round trip: only dict/list/str/float/int/bool/None survive (what ``weights_only`` accepts)."""
    return json.loads(json.dumps(obj, sort_keys=True, default=str))


def checkpoint_digest(payload: Dict[str, Any]) -> str:
    """sha256 over the metadata (canonical JSON) and every tensor's name, dtype, shape and bytes."""
    h = hashlib.sha256()
    meta = {k: payload.get(k) for k in _HASHED_KEYS}
    h.update(json.dumps(meta, sort_keys=True).encode())
    for group in ("state_dict",):
        tensors = payload.get(group) or {}
        for name in sorted(tensors):
            t = tensors[name]
            if not isinstance(t, torch.Tensor):
                raise CheckpointError("state_dict entry %r is a %s, not a tensor" % (name, type(t).__name__))
            t = t.detach().cpu().contiguous()
            h.update(name.encode())
            h.update(str(t.dtype).encode())
            h.update(str(tuple(t.shape)).encode())
            h.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def atomic_torch_save(obj: Any, path: str) -> None:
    """``torch.save`` to ``path + ".tmp"``, fsync, then rename: a crash leaves the old file or the new one."""
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        torch.save(obj, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def save_checkpoint(
    path: str,
    model: nn.Module,
    config: ModelConfig,
    input_spec: InputSpec,
    max_v: float,
    max_w: float,
    data: Optional[Dict[str, Any]] = None,
    training: Optional[Dict[str, Any]] = None,
    resume: Optional[Dict[str, Any]] = None,
) -> str:
    """Writes a self-describing checkpoint atomically; returns its digest.

    Args:
        path: output file (``.pt``).
        model: the network (its weights are stored as float32 on CPU).
        config: its :class:`ModelConfig`.
        input_spec: beams, laser clip and lookahead the network was trained with.
        max_v: action scale for v, m/s (network output 1.0 = ``max_v``).
        max_w: action scale for ω, rad/s.
        data: training data summary (plain values).
        training: training summary (plain values).
        resume: optional training state for ``--resume`` (tensors and plain values only).
    """
    state = {k: v.detach().to("cpu", torch.float32).clone() for k, v in model.state_dict().items()}
    payload: Dict[str, Any] = {
        "format": CHECKPOINT_FORMAT,
        "format_version": FORMAT_VERSION,
        "model_config": config.to_dict(),
        "input_spec": {"beams": int(input_spec.beams), "laser_clip": float(input_spec.laser_clip),
                       "lookahead": float(input_spec.lookahead)},
        "action_scale": {"max_v": float(max_v), "max_w": float(max_w)},
        "normalisation": {
            "scan": "ranges cleaned (no return -> laser_clip), resampled to beams (min-pooling), clipped to "
                    "laser_clip; the network divides by laser_clip",
            "goal": "unit vector of lics.geometry.local_goal(plan, pose, lookahead) in base_link",
            "action": "network output = (v / max_v, w / max_w)",
        },
        "data": _plain(data or {}),
        "training": _plain(training or {}),
        "git_commit": git_commit(),
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "lics_version": lics.__version__,
        "state_dict": state,
    }
    payload["digest"] = checkpoint_digest(payload)
    if resume is not None:
        payload["resume"] = resume
    atomic_torch_save(payload, path)
    return payload["digest"]


def _read(path: str) -> Dict[str, Any]:
    if not os.path.exists(path):
        raise CheckpointError(
            "checkpoint %s does not exist (train one with `lics train --data DIR --out %s`)" % (path, path)
        )
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise CheckpointError(
            "%s holds objects other than tensors and plain containers; refusing to unpickle it "
            "(torch.load weights_only=True): %s" % (path, str(exc).splitlines()[0] if str(exc) else exc)
        ) from None
    except (RuntimeError, zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
        raise CheckpointError(
            "%s is not a readable torch checkpoint (truncated or corrupt?): %s" % (path, exc)
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError("%s is not a LiCS checkpoint (no format=%r entry)" % (path, CHECKPOINT_FORMAT))
    if payload.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            "%s has checkpoint format version %r; this code reads version %d"
            % (path, payload.get("format_version"), FORMAT_VERSION)
        )
    return payload


def load_checkpoint(path: str, expect_arch: Optional[str] = None) -> Checkpoint:
    """Loads and verifies a checkpoint and rebuilds its network (eval mode, CPU).

    Args:
        path: the ``.pt`` file.
        expect_arch: when given, a checkpoint of another architecture is an error.

    Raises:
        CheckpointError: missing file, unreadable or non-plain file, digest mismatch (tampered), another
            architecture, or weights that do not fit the stored config. The message names the file.
    """
    payload = _read(path)
    try:
        digest = checkpoint_digest(payload)
    except CheckpointError as exc:
        raise CheckpointError("%s: %s" % (path, exc)) from None
    if digest != payload.get("digest"):
        raise CheckpointError(
            "%s was modified after it was written (sha256 %s..., recorded %s...): refusing a tampered or "
            "corrupted checkpoint" % (path, digest[:12], str(payload.get("digest"))[:12])
        )
    try:
        config = ModelConfig.from_dict(payload["model_config"])
        spec = InputSpec(**payload["input_spec"]).check()
        max_v = float(payload["action_scale"]["max_v"])
        max_w = float(payload["action_scale"]["max_w"])
    except (KeyError, TypeError, ValueError, ModelError) as exc:
        raise CheckpointError("%s has an invalid description: %s" % (path, exc)) from None
    bad = sorted(name for name, t in payload["state_dict"].items() if not bool(torch.isfinite(t).all()))
    if bad:
        raise CheckpointError(
            "%s has non-finite weights (NaN or inf in %s%s); refusing it"
            % (path, ", ".join(bad[:3]), " and %d more" % (len(bad) - 3) if len(bad) > 3 else "")
        )
    if expect_arch is not None and config.arch != expect_arch:
        raise CheckpointError(
            "%s is a %r checkpoint, expected architecture %r" % (path, config.arch, expect_arch)
        )
    if spec.beams != config.beams:
        raise CheckpointError("%s: input_spec.beams=%d but the model takes %d" % (path, spec.beams, config.beams))
    model = build_model(config)
    try:
        model.load_state_dict(payload["state_dict"], strict=True)
    except RuntimeError as exc:
        first = str(exc).splitlines()
        raise CheckpointError(
            "%s: weights do not fit architecture %r (%s)" % (path, config.arch, " ".join(first[:3]))
        ) from None
    model.eval()
    meta = {k: v for k, v in payload.items() if k not in ("state_dict", "resume")}
    return Checkpoint(path, model, config, spec, max_v, max_w, meta, digest)


def read_resume_state(path: str) -> Dict[str, Any]:
    """The raw payload of a training-state file (``resume`` entry included), verified like a checkpoint."""
    payload = _read(path)
    if checkpoint_digest(payload) != payload.get("digest"):
        raise CheckpointError("%s: digest mismatch, the training state file is corrupt" % path)
    if "resume" not in payload:
        raise CheckpointError("%s is a checkpoint without training state; cannot --resume from it" % path)
    return payload

"""The run-time model artifact: what a robot needs to run a LiCS network, readable without torch.

``lics export --model models/NAME.pt`` (training environment, torch) writes two files beside the checkpoint:

``NAME.onnx``
    the network as an ONNX graph (inputs ``scan`` (B, H) float32 cleaned ranges in metres, ``goal`` (B, 2)
    float32 unit vector; output ``action`` (B, 2) normalised (v, ω)); run by onnxruntime.
``NAME.runtime.json``
    the manifest: architecture, input spec (beams, laser clip, lookahead), action scales, the sha256 of the
    ONNX bytes, the sha256 and the digest of the checkpoint it was exported from, and *probes*: deterministic
    inputs (:func:`probe_inputs`) with the outputs eager torch gave for them at export time.

:func:`load_runtime_model` reads the pair with plain numpy + onnxruntime and refuses, with one message that
names the file and the command to run:

- a missing manifest or ONNX file (``lics export --model NAME.pt``);
- ONNX bytes whose sha256 is not the manifest's (a tampered or replaced network);
- a manifest exported from another ``NAME.pt`` than the one beside it (stale: the checkpoint was retrained);
- a network whose probe outputs are not finite (NaN/inf weights) or differ from eager torch's by more than
  the manifest's tolerance (a broken runtime or a corrupt graph).

For a pre-norm Transformer the export also writes ``NAME.runtime.npz``, the *split form* the run time prefers
(:mod:`lics.inference.decoder`: the encoder in onnxruntime, the decoder in a numba kernel, the same network and
the same probes, faster for one sample); the manifest's ``split`` entry records its sha256. A tampered split file
is refused like a tampered graph; a missing one (or no numba) runs the complete graph ``NAME.onnx``, with one log
line that names the export command.

The ``.pt`` stays the training and export format; a robot may ship only ``NAME.onnx`` + ``NAME.runtime.json``
(+ ``NAME.runtime.npz``): the check against the checkpoint is then skipped, the other checks are not.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
from dataclasses import dataclass, field
from typing import Any, Dict, Optional, Tuple

import numpy as np

from lics.data.features import InputSpec

__all__ = [
    "MANIFEST_FORMAT",
    "ArtifactError",
    "RuntimeModel",
    "artifact_paths",
    "check_probes",
    "export_command",
    "file_sha256",
    "load_runtime_model",
    "probe_inputs",
    "read_manifest",
    "split_path",
]

log = logging.getLogger(__name__)

MANIFEST_FORMAT = "lics-runtime"
MANIFEST_VERSION = 1
PROBE_COUNT = 4
PROBE_ATOL = 1e-4  # normalised action units: what onnxruntime may differ from eager torch


class ArtifactError(RuntimeError):
    """A run-time artifact that is missing, stale, tampered with or unusable (the message names the file)."""


@dataclass(frozen=True)
class RuntimeModel:
    """A LiCS network's description, as the run time needs it (no torch objects).

    Attributes:
        path: the checkpoint path the model was asked for (``NAME.pt``; it need not exist on a robot).
        arch: architecture name (``transformer``, ``mlp``, ``rnn``, ``lstm``).
        input_spec: beams H, laser clip (m), lookahead L (m) the network was trained with.
        max_v: action scale of v, m/s (network output 1.0 = ``max_v``).
        max_w: action scale of ω, rad/s.
        digest: the checkpoint's own digest (:func:`lics.learning.checkpoint.checkpoint_digest`).
        meta: the manifest (or the checkpoint's metadata when loaded from the ``.pt`` with torch).
    """

    path: str
    arch: str
    input_spec: InputSpec
    max_v: float
    max_w: float
    digest: str
    meta: Dict[str, Any] = field(default_factory=dict)


def artifact_paths(model: str) -> Tuple[str, str, str]:
    """``(checkpoint, onnx, manifest)`` of a model named by any of its files (``.pt``, ``.onnx``, ``.runtime.json``)."""
    stem = model
    for suffix in (".runtime.json", ".onnx", ".pt"):
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
            break
    return stem + ".pt", stem + ".onnx", stem + ".runtime.json"


def split_path(model: str) -> str:
    """The split run-time form ``NAME.runtime.npz`` of a model named by any of its files."""
    return artifact_paths(model)[1][: -len(".onnx")] + ".runtime.npz"


def export_command(model: str) -> str:
    """The command that (re)writes the run-time artifact of ``model``."""
    return "lics export --model %s" % artifact_paths(model)[0]


def file_sha256(path: str) -> str:
    """sha256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def probe_inputs(beams: int, count: int = PROBE_COUNT) -> Tuple[np.ndarray, np.ndarray]:
    """Deterministic network inputs ``scan`` (count, beams) in [0.1, 5] m and ``goal`` (count, 2) unit vectors.

    Built from sines of integer multiples (no random generator), so torch at export time and any numpy at run
    time produce the same float32 values.
    """
    j = np.arange(beams, dtype=np.float64)
    rows = [0.1 + 4.9 * (0.5 + 0.5 * np.sin(0.013 * (i + 1) * j + 0.7 * i)) for i in range(count)]
    scan = np.asarray(rows, dtype=np.float32)
    ang = np.array([0.3 + 1.9 * i for i in range(count)], dtype=np.float64)
    goal = np.stack([np.cos(ang), np.sin(ang)], axis=1).astype(np.float32)
    return scan, goal


def read_manifest(path: str) -> Dict[str, Any]:
    """Reads and checks the shape of a ``NAME.runtime.json``.

    Raises:
        ArtifactError: missing, unreadable or not a LiCS run-time manifest of this version.
    """
    if not os.path.exists(path):
        raise ArtifactError(
            "%s is missing: the run time needs the exported model; run `%s` where torch is installed"
            % (path, export_command(path))
        )
    try:
        with open(path, encoding="utf-8") as f:
            man = json.load(f)
    except (OSError, ValueError) as exc:
        raise ArtifactError("%s is not readable JSON (%s); rewrite it with `%s`"
                            % (path, exc, export_command(path))) from None
    if not isinstance(man, dict) or man.get("format") != MANIFEST_FORMAT:
        raise ArtifactError("%s is not a LiCS run-time manifest (no format=%r entry)" % (path, MANIFEST_FORMAT))
    if man.get("format_version") != MANIFEST_VERSION:
        raise ArtifactError(
            "%s has manifest version %r; this code reads version %d: rewrite it with `%s`"
            % (path, man.get("format_version"), MANIFEST_VERSION, export_command(path))
        )
    for key in ("arch", "input_spec", "action_scale", "onnx", "checkpoint", "probes"):
        if key not in man:
            raise ArtifactError("%s lacks the %r entry; rewrite it with `%s`" % (path, key, export_command(path)))
    return man


def _model_from_manifest(path: str, man: Dict[str, Any]) -> RuntimeModel:
    try:
        spec = InputSpec(**{k: man["input_spec"][k] for k in ("beams", "laser_clip", "lookahead")}).check()
        max_v = float(man["action_scale"]["max_v"])
        max_w = float(man["action_scale"]["max_w"])
        arch = str(man["arch"])
        digest = str(man["checkpoint"]["digest"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ArtifactError("%s has an invalid description: %s" % (path, exc)) from None
    if not (math.isfinite(max_v) and max_v > 0 and math.isfinite(max_w) and max_w > 0):
        raise ArtifactError("%s: action scales max_v=%r, max_w=%r must be finite and > 0" % (path, max_v, max_w))
    return RuntimeModel(path, arch, spec, max_v, max_w, digest, man)


def check_probes(runner: Any, man: Dict[str, Any], where: str) -> float:
    """Runs the manifest's probes through ``runner``; returns the largest difference from eager torch.

    Raises:
        ArtifactError: non-finite outputs (NaN/inf weights) or a difference above the manifest's tolerance.
    """
    probes = man["probes"]
    try:
        beams = int(man["input_spec"]["beams"])
        expected = np.asarray(probes["outputs"], dtype=np.float64)
        atol = float(probes.get("atol", PROBE_ATOL))
        scan, goal = probe_inputs(beams, int(probes["count"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise ArtifactError("%s: invalid probes entry (%s)" % (where, exc)) from None
    got = np.concatenate([np.asarray(runner.run(scan[i:i + 1], goal[i:i + 1]), dtype=np.float64)
                          for i in range(scan.shape[0])])
    if not np.all(np.isfinite(got)):
        raise ArtifactError(
            "%s: the network's output is not finite (%s) on the probe inputs: NaN or inf weights; refusing it"
            % (where, np.array2string(got.ravel()[:4], precision=3))
        )
    if expected.shape != got.shape:
        raise ArtifactError("%s: probe outputs have shape %s, the network gives %s"
                            % (where, expected.shape, got.shape))
    err = float(np.max(np.abs(got - expected)))
    if err > atol:
        raise ArtifactError(
            "%s: the network's outputs differ from the exported ones by %.3g (tolerance %.1g): a corrupt graph or "
            "a broken onnxruntime; refusing it" % (where, err, atol)
        )
    return err


def load_runtime_model(model: str, expect_arch: Optional[str] = None, threads: int = 1, split: bool = True
                       ) -> Tuple[RuntimeModel, Any]:
    """Loads and verifies the run-time artifact of ``model``; returns the description and a runner: the split
    form's (``onnx+numba``) when the manifest names one, else the complete graph's (``onnx``).

    Args:
        model: ``NAME.pt`` (or ``NAME.onnx`` / ``NAME.runtime.json``).
        expect_arch: when given, a model of another architecture is an error.
        threads: onnxruntime intra-op threads (1 on the robot: batch-1 inference is overhead-bound).
        split: use the split form when there is one (``False``: always the complete graph).

    Raises:
        ArtifactError: see the module docstring; every message names the file and what to run.
    """
    from lics.inference.runners import OnnxRunner, RunnerError

    ckpt_path, onnx_path, man_path = artifact_paths(model)
    man = read_manifest(man_path)
    desc = _model_from_manifest(ckpt_path, man)
    if expect_arch is not None and desc.arch != expect_arch:
        raise ArtifactError("%s is a %r model, expected architecture %r" % (man_path, desc.arch, expect_arch))
    if not os.path.exists(onnx_path):
        raise ArtifactError("%s is missing (named by %s); run `%s`" % (onnx_path, man_path, export_command(model)))
    data = _read_verified(onnx_path, man["onnx"], man_path, model)
    if os.path.exists(ckpt_path):
        ck_sha = file_sha256(ckpt_path)
        if ck_sha != str(man["checkpoint"].get("sha256", "")):
            raise ArtifactError(
                "%s and %s were exported from another version of %s (stale run-time artifact); run `%s`"
                % (onnx_path, man_path, ckpt_path, export_command(model))
            )
    if split and man.get("split"):
        runner = _split_runner(model, man, man_path, threads)
        if runner is not None:
            return desc, runner
    try:
        runner = OnnxRunner(data, threads=threads)
    except RunnerError as exc:
        raise ArtifactError("%s: %s" % (onnx_path, exc)) from None
    check_probes(runner, man, onnx_path)
    return desc, runner


def _read_verified(path: str, entry: Dict[str, Any], man_path: str, model: str) -> bytes:
    """The bytes of ``path``, whose sha256 must be the manifest ``entry``'s.

    Raises:
        ArtifactError: another sha256 (a replaced or tampered file).
    """
    with open(path, "rb") as f:
        data = f.read()
    recorded = str(entry.get("sha256", ""))
    actual = hashlib.sha256(data).hexdigest()
    if actual != recorded:
        raise ArtifactError(
            "%s does not match its manifest %s (sha256 %s..., recorded %s...): a replaced or tampered network; "
            "refusing it. Re-export the genuine model with `%s`"
            % (path, man_path, actual[:12], recorded[:12], export_command(model))
        )
    return data


def _split_runner(model: str, man: Dict[str, Any], man_path: str, threads: int) -> Any:
    """The verified split-form runner the manifest names, or ``None`` (logged) when its file is missing or numba
    is not installed (the complete graph runs instead).

    Raises:
        ArtifactError: a split file that does not match the manifest's sha256 (tampered) or fails its probes.
    """
    from lics.inference.decoder import SplitRunner, numba_available
    from lics.inference.runners import RunnerError

    path = split_path(model)
    if not os.path.exists(path):
        log.warning("%s is missing (named by %s): running the complete graph, about 25 us slower a step; `%s` "
                    "writes it", path, man_path, export_command(model))
        return None
    if not numba_available():
        log.warning("numba is not installed: %s runs the complete graph instead of %s (pip install "
                    "'numba>=0.58.1')", model, path)
        return None
    data = _read_verified(path, man["split"], man_path, model)
    try:
        runner = SplitRunner(data, man["split"], threads=threads)
    except RunnerError as exc:
        raise ArtifactError("%s: %s; rewrite it with `%s`" % (path, exc, export_command(model))) from None
    check_probes(runner, man, path)
    return runner

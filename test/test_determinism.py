"""The same trial is the same trial: every registered policy, twice on one seed, in one process and in another,
gives the same result line and the same trajectory (bit for bit); the distance transform under DWA's and the A*
planner's costmaps gives the same value on every call."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys

import numpy as np

from lics.cli import main
from lics.distance_transform import distance_cells
from lics.policies import policy_names

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# lics_release needs the authors' weights, which the package does not ship (../shared/peer beside the checkout);
# without them it is left out here and test_release.py says why.
RELEASE = os.path.join(ROOT, "..", "shared", "peer", "lics_release_transformer_99.pth")
# A generated world (the second of `make bench`'s), a short trial at the top speed, execution noise on: the
# DWA timeout that used to differ between runs set in after about 7.5 s of this world.
WORLD, SEED, MAX_V, TIMEOUT = 1, 5000, 2.0, 8.0
CASES = [(p, "static") for p in policy_names() if p != "lics_release" or os.path.exists(RELEASE)] + [("fsmt", "astar")]


def _argv(policy: str, planner: str):
    return ["sim", "--world", str(WORLD), "--seed", str(SEED), "--policy", policy, "--planner", planner,
            "--max-v", str(MAX_V), "--timeout", str(TIMEOUT), "--exec-noise", "0.05", "--json", "--no-png"]


def _summaries(capsys):
    out = []
    for policy, planner in CASES:
        assert main(_argv(policy, planner)) == 0
        out.append(json.loads(capsys.readouterr().out))
    return out


def test_every_policy_twice_in_one_process_and_once_in_another(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("LICS_CACHE", str(tmp_path / "cache"))
    first = _summaries(capsys)
    second = _summaries(capsys)
    code = (
        "import json, sys\n"
        "from lics.cli import main\n"
        "from test_determinism import CASES, _argv\n"
        "for case in CASES:\n"
        "    assert main(_argv(*case)) == 0\n"
    )
    env = dict(os.environ, LICS_CACHE=str(tmp_path / "cache2"), PYTHONHASHSEED="12345",
               PYTHONPATH=os.pathsep.join([os.path.dirname(__file__), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    other = [json.loads(ln) for ln in proc.stdout.splitlines() if ln.startswith("{")]
    assert len(first) == len(second) == len(other) == len(CASES) >= 5
    for case, a, b, c in zip(CASES, first, second, other):
        assert a["line"] == b["line"] == c["line"], (case, a["line"], b["line"], c["line"])
        assert a["trajectory_sha1"] == b["trajectory_sha1"] == c["trajectory_sha1"], case
        assert a["steps"] > 20, case  # a trial that drove, not one that stopped at once


def test_distance_transform_is_exact_and_repeatable():
    rng = np.random.default_rng(0)
    occupied = (rng.random((120, 120)) < 0.01).astype(np.uint8)
    digests = {hashlib.sha1(distance_cells(occupied).tobytes()).hexdigest() for _ in range(40)}
    assert len(digests) == 1
    ys, xs = np.nonzero(occupied)
    gy, gx = np.mgrid[0:120, 0:120]
    exact = np.sqrt(((gy[..., None] - ys) ** 2 + (gx[..., None] - xs) ** 2).min(-1)).astype(np.float32)
    assert np.array_equal(distance_cells(occupied), exact)

"""The torch-free run time: the shipped model's artifact loads, drives and is verified at load.

Runs under the training interpreter and in the Python 3.8 job of ``make test`` (no torch installed there):
nothing here may import torch.
"""

from __future__ import annotations

import json
import os
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest

from lics.barn import TrialConfig, run_trial
from lics.inference.artifact import (
    ArtifactError,
    artifact_paths,
    check_probes,
    file_sha256,
    load_runtime_model,
    probe_inputs,
    read_manifest,
)
from lics.planning.base import make_planner
from lics.policies import make_policy
from lics.safety import SafetyCheck
from lics.types import Observation, Path, Pose2D, Scan
from lics.world import generate_world

ROOT = pathlib.Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "lics.pt"


def _copy_model(tmp_path, name="lics", with_pt=True):
    """The shipped artifact (and checkpoint) copied into ``tmp_path``; returns the ``.pt`` path there."""
    for suffix in (".onnx", ".runtime.json", ".runtime.npz") + ((".pt",) if with_pt else ()):
        shutil.copy(str(ROOT / "models" / ("lics" + suffix)), str(tmp_path / (name + suffix)))
    return str(tmp_path / (name + ".pt"))


def test_the_shipped_artifact_describes_its_network():
    desc, runner = load_runtime_model(str(MODEL), expect_arch="transformer")
    assert desc.arch == "transformer" and runner.name == "onnx+numba"  # the split form
    spec = desc.input_spec
    assert (spec.beams, spec.laser_clip, spec.lookahead) == (720, 5.0, 2.0)
    assert (desc.max_v, desc.max_w) == (2.0, 3.14)
    man = read_manifest(artifact_paths(str(MODEL))[2])
    assert man["checkpoint"]["sha256"] == file_sha256(str(MODEL))  # exported from the shipped .pt
    assert man["onnx"]["sha256"] == file_sha256(str(MODEL.with_suffix(".onnx")))
    assert man["split"]["sha256"] == file_sha256(str(MODEL.with_suffix(".runtime.npz")))
    assert check_probes(runner, man, "shipped") < 1e-4


@pytest.mark.parametrize("name", ["lics", "lics_sigma0", "lics_mlp", "lics_rnn", "lics_lstm"])
def test_every_shipped_model_has_a_current_artifact(name):
    desc, _ = load_runtime_model(str(ROOT / "models" / (name + ".pt")))
    assert desc.input_spec.beams == 720


def test_probe_inputs_are_deterministic_and_in_range():
    scan, goal = probe_inputs(720)
    again, _ = probe_inputs(720)
    assert scan.dtype == np.float32 and scan.shape == (4, 720) and np.array_equal(scan, again)
    assert scan.min() >= 0.1 and scan.max() <= 5.0
    assert np.allclose(np.linalg.norm(goal, axis=1), 1.0, atol=1e-6)


def test_the_run_time_imports_no_torch():
    """The shipped policy is built and drives a trial through the safety check with torch made unimportable."""
    code = (
        "import sys\n"
        "class NoTorch:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'torch' or name.startswith('torch.'):\n"
        "            raise ImportError('torch is blocked in this test')\n"
        "sys.meta_path.insert(0, NoTorch())\n"
        "from lics.policies import make_policy\n"
        "from lics.barn import TrialConfig, run_trial\n"
        "from lics.planning.base import make_planner\n"
        "from lics.world import generate_world\n"
        "import lics.ros.lics_node, lics.sim, lics.experts.fsmt\n"
        "from lics.safety import SafetyCheck\n"
        "p = make_policy('lics', max_v=1.4, max_w=3.14, model=%r)\n"
        "r = run_trial(generate_world(11), p, make_planner('astar'), TrialConfig(max_v=1.4, seed=11),\n"
        "              safety=SafetyCheck())\n"
        "assert 'torch' not in sys.modules\n"
        "print(r.out_line(), p.backend)\n" % str(MODEL)
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "src")] + sys.path))
    out = subprocess.run([sys.executable, "-c", code], cwd=str(ROOT), env=env, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    line = out.stdout.split()
    assert line[1] == "1" and line[2] == "0" and line[-1] == "onnx+numba", out.stdout  # success, no collision


def test_shipped_policy_drives_a_generated_world_through_the_safety_check():
    policy = make_policy("lics", max_v=1.4, max_w=3.14, model=str(MODEL))
    result = run_trial(generate_world(12), policy, make_planner("astar"), TrialConfig(max_v=1.4, seed=12),
                       safety=SafetyCheck())
    assert result.success and not result.collided, result.out_line()


def test_missing_artifact_names_the_export_command(tmp_path):
    pt = _copy_model(tmp_path)
    os.unlink(str(tmp_path / "lics.runtime.json"))
    with pytest.raises(ArtifactError, match=r"lics.runtime.json is missing.*run `lics export --model .*lics.pt`"):
        load_runtime_model(pt)
    pt = _copy_model(tmp_path)
    os.unlink(str(tmp_path / "lics.onnx"))
    with pytest.raises(ArtifactError, match=r"lics.onnx is missing .*lics export --model"):
        make_policy("lics", max_v=1.0, max_w=1.0, model=pt)


def test_a_replaced_network_is_refused(tmp_path):
    """Another network in place of ``lics.onnx`` (the checkpoint genuine): its sha256 is not the manifest's."""
    pt = _copy_model(tmp_path)
    shutil.copy(str(ROOT / "models" / "lics_sigma0.onnx"), str(tmp_path / "lics.onnx"))
    with pytest.raises(ArtifactError, match="a replaced or tampered network; refusing it"):
        load_runtime_model(pt)


def test_a_flipped_byte_is_refused(tmp_path):
    pt = _copy_model(tmp_path)
    data = bytearray((tmp_path / "lics.onnx").read_bytes())
    data[len(data) // 2] ^= 0x01
    (tmp_path / "lics.onnx").write_bytes(bytes(data))
    with pytest.raises(ArtifactError, match="tampered"):
        load_runtime_model(pt)


def test_a_stale_artifact_names_the_export_command(tmp_path):
    """The checkpoint beside the artifact is not the one it was exported from (retrained, or another model)."""
    pt = _copy_model(tmp_path)
    shutil.copy(str(ROOT / "models" / "lics_sigma0.pt"), pt)
    with pytest.raises(ArtifactError, match=r"stale run-time artifact\); run `lics export --model .*lics.pt`"):
        load_runtime_model(pt)


def test_the_artifact_alone_runs_without_its_checkpoint(tmp_path):
    pt = _copy_model(tmp_path, with_pt=False)
    desc, runner = load_runtime_model(pt)
    assert desc.arch == "transformer" and runner.name == "onnx+numba"


def test_manifest_probes_catch_a_network_that_gives_other_numbers(tmp_path):
    pt = _copy_model(tmp_path)
    man_path = tmp_path / "lics.runtime.json"
    man = json.loads(man_path.read_text())
    man["probes"]["outputs"][0][0] += 0.01
    man_path.write_text(json.dumps(man))
    with pytest.raises(ArtifactError, match="differ from the exported ones"):
        load_runtime_model(pt)


class _NanRunner:
    name = "fake"

    def run(self, scan, goal):
        return np.full((scan.shape[0], 2), np.nan, dtype=np.float32)


def test_non_finite_outputs_are_refused_at_load():
    man = read_manifest(artifact_paths(str(MODEL))[2])
    with pytest.raises(ArtifactError, match="not finite .* NaN or inf weights; refusing it"):
        check_probes(_NanRunner(), man, "m.onnx")


def test_a_non_finite_output_at_run_time_sets_the_policy_fault():
    from lics.learning.policy import LicsPolicy

    desc, _ = load_runtime_model(str(MODEL))
    policy = LicsPolicy(desc, _NanRunner(), 1.4, 3.14, escape=False, recovery=False)
    plan = Path(np.stack([np.zeros(50), np.linspace(0.0, 10.0, 50)], 1))
    obs = Observation(scan=Scan(np.full(720, 3.0)), pose=Pose2D(0.0, 0.0, np.pi / 2), plan=plan)
    a = policy.act(obs)
    assert (a.v, a.w) == (0.0, 0.0)
    assert policy.fault is not None and "not finite" in policy.fault
    policy.reset()
    assert policy.fault is None


def test_an_unknown_backend_is_one_clear_error():
    from lics.learning.policy import LicsPolicyError

    with pytest.raises(LicsPolicyError, match="backend='tensorrt' must be one of"):
        make_policy("lics", max_v=1.0, max_w=1.0, model=str(MODEL), backend="tensorrt")


# ------------------------------------------------------------------------------ the split run-time form ---
def test_the_split_form_computes_what_the_complete_graph_does():
    """The shipped model's encoder graph + decoder kernel against its complete graph, on scans from 0 to beyond
    the laser clip, one sample at a time and as a batch."""
    _, split = load_runtime_model(str(MODEL))
    _, whole = load_runtime_model(str(MODEL), split=False)
    assert (split.name, whole.name) == ("onnx+numba", "onnx")
    rng = np.random.default_rng(5)
    scan = (rng.random((40, 720)) * 6.0).astype(np.float32)
    ang = rng.uniform(-np.pi, np.pi, 40)
    goal = np.stack([np.cos(ang), np.sin(ang)], 1).astype(np.float32)
    got, ref = split.run(scan, goal), whole.run(scan, goal)
    assert got.shape == (40, 2) and got.dtype == np.float32
    assert float(np.max(np.abs(got - ref))) < 2e-6
    one = np.concatenate([split.run(scan[i:i + 1], goal[i:i + 1]) for i in range(3)])
    assert np.array_equal(one, got[:3])


def test_the_decoder_kernel_is_its_python_form():
    """The numba kernel computes what its plain-Python source does (fastmath only reorders float sums)."""
    from lics.inference import decoder

    _, split = load_runtime_model(str(MODEL))
    scan, goal = probe_inputs(720, 1)
    enc = split.encoder.session.run(["encoded"], {"scan": scan})[0]
    args = (split._w, enc, goal, split.layers, split.heads, split.ffn, split.eps)
    fast = decoder._decode(*args)
    slow = decoder._decode.py_func(*args)
    assert float(np.max(np.abs(fast - slow))) < 1e-6


def test_a_tampered_split_form_is_refused(tmp_path):
    pt = _copy_model(tmp_path)
    data = bytearray((tmp_path / "lics.runtime.npz").read_bytes())
    data[len(data) // 2] ^= 0x01
    (tmp_path / "lics.runtime.npz").write_bytes(bytes(data))
    with pytest.raises(ArtifactError, match=r"lics.runtime.npz does not match its manifest .*tampered network; "
                                            r"refusing it\. Re-export the genuine model with `lics export"):
        load_runtime_model(pt)


def test_a_split_form_that_does_not_fit_its_manifest_is_refused(tmp_path):
    pt = _copy_model(tmp_path)
    man_path = tmp_path / "lics.runtime.json"
    man = json.loads(man_path.read_text())
    man["split"]["ffn"] = 128
    man_path.write_text(json.dumps(man))
    with pytest.raises(ArtifactError, match=r"lics.runtime.npz: the split run-time file does not fit its manifest: "
                                            r"dec0.fc1.w \(256, 32\) \(expected \(128, 32\)\)"):
        load_runtime_model(pt)


def test_without_the_split_file_or_numba_the_complete_graph_runs(tmp_path, monkeypatch, caplog):
    import logging

    from lics.inference import decoder

    pt = _copy_model(tmp_path)
    os.unlink(str(tmp_path / "lics.runtime.npz"))
    with caplog.at_level(logging.WARNING, logger="lics.inference.artifact"):
        _, runner = load_runtime_model(pt)
    assert runner.name == "onnx"
    assert "lics.runtime.npz is missing" in caplog.text and "lics export --model" in caplog.text
    pt = _copy_model(tmp_path)
    monkeypatch.setattr(decoder, "numba", None)
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="lics.inference.artifact"):
        _, runner = load_runtime_model(pt)
    assert runner.name == "onnx" and "numba is not installed" in caplog.text


def test_the_split_runner_is_safe_to_share_between_threads():
    """One runner (the policy cache shares it) called from several threads at once: each call gets its own
    answer, and a scan of the wrong size is an error that names both shapes."""
    import threading

    from lics.inference.runners import RunnerError

    _, split = load_runtime_model(str(MODEL))
    rng = np.random.default_rng(9)
    scans = (rng.random((8, 1, 720)) * 5.0).astype(np.float32)
    goal = np.array([[0.6, 0.8]], np.float32)
    want = [split.run(s, goal) for s in scans]
    bad = []

    def work(k):
        for i in range(200):
            j = (i + k) % 8
            if not np.array_equal(split.run(scans[j], goal), want[j]):
                bad.append(j)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert bad == []
    with pytest.raises(RunnerError, match=r"scan has shape \(1, 360\), the network takes \(1, 720\)"):
        split.run(np.ones((1, 360), np.float32), goal)


def test_lics_perf_measures_the_shipped_run_time():
    """``lics perf --only lics.inference.perf`` (quick): every cost it reports, on the shipped split form, with the
    versions and the processor it was measured on (the numbers themselves belong to ``lics perf``, not here)."""
    from lics.commands.perf import measure_all

    r = measure_all(quick=True, modules=["lics.inference.perf"], model=str(MODEL))
    assert r["modules"] == ["lics.inference.perf"], r
    assert r["lics_runtime_backend"] == "onnx+numba"
    for k in ("lics_features_infer_us_p50", "lics_features_infer_us_p99", "lics_act_us_p50", "lics_act_us_p99",
              "lics_features_infer_cpu_us_p50", "lics_act_cpu_us_p50", "lics_network_us_p50_split",
              "lics_network_us_p50_complete", "lics_act_us_p50_nomotion"):
        assert isinstance(r[k], float) and 0 < r[k] < 1e6, (k, r[k])
    # the motion layer's cost, paired with a shadow chain without it on the same observations
    assert 0.5 < r["lics_motion_cost_ratio"] < 5.0 and 0.5 < r["lics_motion_cost_ratio_of_p50s"] < 5.0, r
    assert r["lics_features_infer_us_p50"] <= r["lics_features_infer_us_p99"]
    assert r["lics_act_steps"] > 50
    for k in ("lics_features_infer_us_p50_fast_host", "lics_act_us_p50_fast_host"):  # the same costs, fast host
        assert isinstance(r[k], float) and 0 < r[k] < 1e6, (k, r[k])
    assert 0 < r["host_probe_ms_p25"] <= r["host_probe_ms_p50"] <= r["host_probe_ms_p75"]
    assert r["host_probe_count"] >= r["lics_act_steps"] // 25
    assert r["runtime_python"] == "%d.%d.%d" % sys.version_info[:3]
    assert r["runtime_numpy"] == np.__version__
    assert isinstance(r["cpu"], str) and r["cpu"]
    assert isinstance(r["cpu_count"], int) and r["cpu_count"] >= 1
    json.dumps(r)  # what lics perf --json prints


def test_fast_host_p50_takes_the_blocks_of_the_fastest_probes():
    """The blocks are chosen by their probe alone: the samples of the fastest quartile of probes, whatever the
    samples' own values; a block without its probe, or samples without blocks, are refused."""
    from lics.inference.perf import HostProbe, fast_host_p50

    # 8 blocks of 3 samples; blocks 1 and 6 (the two fastest probes) hold 10s, the slow blocks 20s, except that
    # block 3 (a slow probe) holds the smallest samples of all, which must not be picked
    probe = [2.0, 1.0, 2.1, 2.2, 1.9, 2.3, 1.1, 2.4]
    values = {1: 10.0, 6: 11.0, 3: 1.0}
    blocks = [b for b in range(8) for _ in range(3)]
    us = [values.get(b, 20.0) for b in blocks]
    assert fast_host_p50(us, blocks, probe) == 10.5
    assert fast_host_p50([], [], probe) is None
    with pytest.raises(ValueError, match="3 samples but 2 block indices"):
        fast_host_p50([1.0, 2.0, 3.0], [0, 0], probe)
    with pytest.raises(ValueError, match="block indices run 0..8 but there are 8 probes"):
        fast_host_p50([1.0, 2.0], [0, 8], probe)
    p = HostProbe()
    assert p() > 0 and len(p.ms) == 1
    # a probe closes every 25 calls; close() adds one only for a block still open
    p = HostProbe()
    blocks = [p.block(n) for n in range(1, 51)]
    assert blocks == [0] * 25 + [1] * 25 and len(p.ms) == 2
    p.close(blocks)
    assert len(p.ms) == 2
    blocks.append(p.block(51))
    p.close(blocks)
    assert blocks[-1] == 2 and len(p.ms) == 3

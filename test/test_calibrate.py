"""``lics calibrate``: harness logs, the per-world comparison, and the simulator's fidelity to Gazebo.

The fidelity test runs the authors' released weights in the simulator in the setting of their own Gazebo log
(A* at 1.5 m/s, their run-time rules) on 8 worlds spread over the log's times, 1 trial each, and fails when a
change to the simulator or the trial protocol moves the median sim/Gazebo time ratio outside 0.93-1.07 or the
per-world time correlation below 0.9. It needs ``../shared/barn`` and ``../shared/peer`` and skips, saying so,
only when they are absent.
"""

from __future__ import annotations

import json
import os

import pytest

from lics.calibrate import (
    CalibrationConfig,
    CalibrationError,
    HarnessTrial,
    calibrate,
    compare,
    parse_harness_log,
    plot_calibration,
    render_markdown,
    subset_worlds,
)

SHARED = os.path.join(os.path.dirname(__file__), "..", "..", "shared")
BARN = os.path.join(SHARED, "barn")
LOG = os.path.join(SHARED, "peer", "gazebo_out_lics_release.txt")
WEIGHTS = os.path.join(SHARED, "peer", "lics_release_transformer_99.pth")


def T(w, ok, time, col=False):
    return HarnessTrial(w, ok, col, not ok and not col, time, 0.0)


def test_parse_harness_log_reads_lines_and_names_a_bad_one(tmp_path):
    p = tmp_path / "out.txt"
    p.write_text("# comment\n0 1 0 0 7.0 0.5\n\n6 0 1 0 3.5 0.0\n")
    log = parse_harness_log(str(p))
    assert log == [HarnessTrial(0, True, False, False, 7.0, 0.5), HarnessTrial(6, False, True, False, 3.5, 0.0)]
    p.write_text("0 1 0 0 7.0 0.5\n0 1 0 0 seven 0.5\n")
    with pytest.raises(CalibrationError, match="out.txt:2"):
        parse_harness_log(str(p))
    with pytest.raises(CalibrationError, match="cannot read"):
        parse_harness_log(str(tmp_path / "none.txt"))


def test_compare_by_hand():
    gazebo = [T(0, True, 10.0), T(0, True, 12.0), T(1, True, 20.0), T(2, True, 30.0), T(2, False, 0, col=True),
              T(3, True, 8.0)]
    sim = [T(0, True, 10.5), T(1, True, 19.0), T(2, False, 0.0), T(9, True, 5.0)]  # world 9: not in the log
    rep = compare(sim, gazebo)
    assert rep["worlds"] == [0, 1, 2]
    rows = {r["world_idx"]: r for r in rep["per_world"]}
    assert rows[0]["gazebo_time"] == 11.0 and rows[0]["time_ratio"] == round(10.5 / 11.0, 4)
    assert rows[2]["sim_time"] is None and rows[2]["gazebo_collision"] == 0.5
    assert rep["time_ratio"]["n"] == 2 and rep["time_ratio"]["median"] == round((10.5 / 11 + 19 / 20) / 2, 4)
    assert rep["time_correlation"] is None  # fewer than 3 worlds with times on both sides
    assert rep["gazebo"]["success_pct"] == 80.0 and rep["sim"]["success_pct"] == round(200 / 3, 2)
    assert [d["world_idx"] for d in rep["disagree"]] == [2] and "success 0 % vs 50 %" in rep["disagree"][0]["why"]
    rep["config"] = {"policy": "p", "planner": "astar", "max_v": 1.5, "log": "out.txt"}
    md = render_markdown(rep)
    assert "| simulator | 3 | 66.67 | 0.0 |" in md and "2 (success 0 % vs 50 %)" in md and "calibration.png" in md
    with pytest.raises(CalibrationError, match="share no world"):
        compare([T(7, True, 1.0)], gazebo)


def test_subset_spans_the_times_and_the_plot_is_written(tmp_path):
    log = [T(w, True, 5.0 + w) for w in range(20)] + [T(99, False, 0.0)]
    picks = subset_worlds(log, 5)
    assert picks == [0, 5, 10, 14, 19] and 99 not in picks
    assert subset_worlds(log, 50) == list(range(20))
    rep = compare([T(w, True, 5.0 + w * 1.01) for w in range(20)], log)
    assert rep["time_correlation"] > 0.99
    assert os.path.getsize(plot_calibration(rep, str(tmp_path / "c.png"))) > 5000


@pytest.mark.skipif(not (os.path.isdir(BARN) and os.path.exists(LOG) and os.path.exists(WEIGHTS)),
                    reason="needs ../shared/barn and the authors' release and Gazebo log in ../shared/peer")
def test_simulator_agrees_with_the_authors_gazebo_log(tmp_path):
    pytest.importorskip("torch")  # the release is a torch state dict
    cfg = CalibrationConfig(log=LOG, worlds=BARN, policy="lics_release", policy_options={"model": WEIGHTS},
                            planner="astar", max_v=1.5, trials=1, count=8)
    rep = calibrate(cfg)
    (tmp_path / "calibration.json").write_text(json.dumps(rep))
    tr = rep["time_ratio"]
    assert len(rep["worlds"]) == 8 and tr["n"] >= 6, rep["per_world"]
    assert 0.93 <= tr["median"] <= 1.07, rep["per_world"]
    assert rep["time_correlation"] >= 0.9, rep["per_world"]

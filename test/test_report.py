"""``lics report``: tables and report.json on a hand-made results.json, checked against a hand computation;
model-card section replacement; the trajectory grid's re-run of a recorded trial."""

from __future__ import annotations

import json
import os

import pytest

from lics.report import (
    ReportConfig,
    ReportError,
    build_report,
    load_results,
    parse_labels,
    record_from_dict,
    render_markdown,
    replace_section,
    write_report,
)


def _t(policy, v, w, k, outcome, time, score, safety=False, planner="reference", model=None):
    d = {
        "policy": policy,
        "planner": planner,
        "max_v": v,
        "world_idx": w,
        "trial": k,
        "seed": 100 * w + k,
        "success": outcome == "S",
        "collided": outcome == "C",
        "timeout": outcome == "T",
        "time": time,
        "nav_metric": score,
        "optimal_time": 5.0,
        "safety": safety,
    }
    if model:
        d["options"] = {"model": model}
    return d


# 2 policies x 2 speeds x 2 worlds x 2 trials (static plan), + lics with safety at 1.4 and fsmt/lics with A* at 1.4
TRIALS = [
    _t("lics", 1.2, 0, 0, "S", 10, 0.4), _t("lics", 1.2, 0, 1, "S", 12, 0.3),
    _t("lics", 1.2, 6, 0, "S", 8, 0.5), _t("lics", 1.2, 6, 1, "C", 3, 0),
    _t("lics", 1.4, 0, 0, "S", 9, 0.45), _t("lics", 1.4, 0, 1, "S", 9, 0.45),
    _t("lics", 1.4, 6, 0, "T", 100, 0), _t("lics", 1.4, 6, 1, "C", 2, 0),
    _t("fsmt", 1.2, 0, 0, "S", 11, 0.35), _t("fsmt", 1.2, 0, 1, "S", 13, 0.25),
    _t("fsmt", 1.2, 6, 0, "S", 9, 0.45), _t("fsmt", 1.2, 6, 1, "S", 11, 0.35),
    _t("fsmt", 1.4, 0, 0, "S", 10, 0.4), _t("fsmt", 1.4, 0, 1, "C", 1, 0),
    _t("fsmt", 1.4, 6, 0, "C", 1, 0), _t("fsmt", 1.4, 6, 1, "C", 1, 0),
    _t("lics", 1.4, 0, 0, "S", 10, 0.4, True), _t("lics", 1.4, 0, 1, "S", 10, 0.4, True),
    _t("lics", 1.4, 6, 0, "S", 12, 0.3, True), _t("lics", 1.4, 6, 1, "C", 3, 0, True),
    _t("lics", 1.4, 0, 0, "S", 7, 0.5, planner="astar"), _t("lics", 1.4, 6, 0, "S", 9, 0.4, planner="astar"),
    _t("fsmt", 1.4, 0, 0, "S", 8, 0.45, planner="astar"), _t("fsmt", 1.4, 6, 0, "T", 100, 0, planner="astar"),
]  # fmt: skip


def _write(folder, trials, command="lics bench --policy lics,fsmt"):
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, "results.json"), "w") as f:
        json.dump({"command": command, "trials": trials}, f)
    return str(folder)


def _cell(row, speed):
    m = row["cells"][speed]
    return m["success_pct"], m["avg_time_s"], m["avg_score"]


def test_tables_match_hand_computation(tmp_path):
    a = _write(tmp_path / "a", TRIALS)
    b = _write(
        tmp_path / "b",
        [_t("lics", 1.2, w, k, "S", 10, 0.4, model="m2.pt") for w in (0, 6) for k in (0, 1)],
        "lics bench --policy lics --opt model=m2.pt",
    )
    records, sources = load_results([a, b], parse_labels(["%s=lics_mlp" % b]))
    assert len(records) == len(TRIALS) + 4
    rep = build_report(records, ReportConfig(hard_count=1), sources)

    t1 = {r["label"]: r for r in rep["table1"]["rows"]}
    assert [r["label"] for r in rep["table1"]["rows"]] == ["lics", "fsmt"]  # lics_mlp is an ablation row
    assert rep["table1"]["speeds"] == [1.2, 1.4]
    # lics 1.2: world 0 -> 1.0 success, T 11, score .35; world 6 -> .5, T 8, score .25
    assert _cell(t1["lics"], "1.2") == (75.0, 9.5, 0.3)
    # lics 1.4: world 0 -> 1.0, T 9, .45; world 6 -> 0 (timeout + collision)
    assert _cell(t1["lics"], "1.4") == (50.0, 9.0, 0.225)
    assert _cell(t1["fsmt"], "1.2") == (100.0, 11.0, 0.35)
    assert _cell(t1["fsmt"], "1.4") == (25.0, 10.0, 0.1)
    assert t1["lics"]["safety"] is False  # the safety-on trials are not mixed into Table I
    assert rep["aggregates"]["lics|reference|1.4|safety-off"]["collision_pct"] == 25.0
    assert rep["aggregates"]["lics|reference|1.4|safety-off"]["timeout_pct"] == 25.0

    t2 = {r["label"]: r for r in rep["table2"]["rows"]}
    assert (t2["lics"]["success_pct"], t2["lics"]["avg_time_s"], t2["lics"]["avg_score"]) == (100.0, 8.0, 0.45)
    assert (t2["fsmt"]["success_pct"], t2["fsmt"]["timeout_pct"], t2["fsmt"]["avg_score"]) == (50.0, 50.0, 0.225)

    # hardest world by fsmt over all its runs: world 0 -> 4/5 success, world 6 -> 2/5 -> world 6
    t3 = rep["table3"]
    assert [h["world_idx"] for h in t3["worlds"]] == [6]
    assert t3["worlds"][0]["expert_success_pct"] == 40.0
    assert t3["planner"] == "astar"
    t3r = {r["label"]: r for r in t3["rows"]}
    assert (t3r["lics"]["success_pct"], t3r["lics"]["avg_time_s"], t3r["lics"]["avg_score"]) == (100.0, 9.0, 0.4)
    assert t3r["fsmt"]["success_pct"] == 0.0 and t3r["fsmt"]["avg_time_s"] is None
    assert t3["per_world"]["6"] == {"lics": "1/1", "fsmt": "0/1"}

    ab = {r["label"]: r for r in rep["ablation"]["rows"]}
    assert list(ab) == ["lics", "lics_mlp", "fsmt"] and ab["fsmt"]["reference"]
    assert _cell(ab["lics_mlp"], "1.2") == (100.0, 10.0, 0.4)
    assert ab["lics_mlp"]["cells"]["1.4"] is None and ab["lics_mlp"]["model"] == "m2.pt"

    sf = rep["safety"]
    assert sf["speeds"] == [1.4]
    on = [r for r in sf["rows"] if r["safety"]][0]
    off = [r for r in sf["rows"] if not r["safety"]][0]
    assert _cell(on, "1.4") == (75.0, 11.0, 0.275) and _cell(off, "1.4") == (50.0, 9.0, 0.225)

    md = render_markdown(rep, ["lics report --results a b"])
    assert "| **lics** (shipped chain) | 75.00 / 9.50 / 0.3000 | 50.00 / 9.00 / 0.2250 |" in md
    assert "| fsmt | 100.00 / 11.00 / 0.3500 | 25.00 / 10.00 / 0.1000 |" in md
    assert "lics bench --policy lics --opt model=m2.pt" not in md  # commands come only from the caller
    assert "lics report --results a b" in md


def test_write_report_json_and_model_card(tmp_path):
    a = _write(tmp_path / "a", TRIALS)
    card = tmp_path / "MODEL_CARD.md"
    head, tail = "# LiCS model card\n\nData: ...\n\n", "\n## Limitations\n\ntext after\n"
    card.write_text(head + "<!-- BEGIN results -->\nold numbers\n<!-- END results -->" + tail)
    records, sources = load_results([a])
    rep = write_report(
        records, sources, str(tmp_path / "out"), ReportConfig(), command="lics report --results a", grid=None,
        model_card=str(card), section="results",
    )  # fmt: skip
    on_disk = json.loads((tmp_path / "out" / "report.json").read_text())
    assert on_disk["table1"] == json.loads(json.dumps(rep["table1"]))
    assert on_disk["table1"]["rows"][0]["cells"]["1.2"]["success_pct"] == 75.0
    assert (tmp_path / "out" / "speed_sweep.png").stat().st_size > 10000
    text = card.read_text()
    assert text.startswith(head + "<!-- BEGIN results -->\n") and text.endswith("<!-- END results -->" + tail)
    assert "old numbers" not in text
    assert "75.00 / 9.50 / 0.3000" in text and "lics bench --policy lics,fsmt" in text
    assert "lics report --results a" in text
    # the card links to copies next to it (not into the build folder)
    assert "](results/speed_sweep.png)" in text and "`results/report.json`" in text
    assert json.loads((tmp_path / "results" / "report.json").read_text())["table1"] == on_disk["table1"]
    assert (tmp_path / "results" / "speed_sweep.png").stat().st_size > 10000
    # the README's headline: Table I only, same section name, linked to the same copies
    (tmp_path / "doc").mkdir()
    readme = tmp_path / "doc" / "README.md"
    readme.write_text("# LiCS\n\n## Results\n<!-- BEGIN results -->\n<!-- END results -->\n\n## Layout\n")
    write_report(records, sources, str(tmp_path / "out"), grid=None, model_card=str(card), readme=str(readme))
    rd = readme.read_text()
    assert rd.startswith("# LiCS\n\n## Results\n<!-- BEGIN results -->\n") and rd.endswith("\n\n## Layout\n")
    assert "Table I " in rd and "Table II" not in rd and "](../results/speed_sweep.png)" in rd
    with pytest.raises(ReportError, match="unknown table"):
        write_report(records, sources, str(tmp_path / "out"), grid=None, model_card=str(card), card_tables=("x",))
    # a second run replaces the section again and keeps the rest
    write_report(records, sources, str(tmp_path / "out"), grid=None, model_card=str(card))
    text2 = card.read_text()
    assert text2.count("<!-- BEGIN results -->") == 1 and text2.startswith(head) and text2.endswith(tail)


def test_replace_section_markers():
    assert replace_section("# card\n", "results", "T") == "# card\n\n<!-- BEGIN results -->\nT\n<!-- END results -->\n"
    assert replace_section("", "x", "T\n") == "<!-- BEGIN x -->\nT\n<!-- END x -->\n"
    txt = "a\n<!-- BEGIN s -->\nold\n<!-- END s -->\nb\n<!-- BEGIN t -->\nkeep\n<!-- END t -->\n"
    assert replace_section(txt, "s", "new") == txt.replace("old", "new")
    with pytest.raises(ReportError):
        replace_section("<!-- END s -->\n<!-- BEGIN s -->\n", "s", "x")
    with pytest.raises(ReportError):
        replace_section("<!-- BEGIN s -->\n", "s", "x")


def test_rows_run_otherwise_than_the_main_safety_setting_say_which_way(monkeypatch, tmp_path):
    """Tables and the speed-sweep legend name the safety setting of a row that differs from the main one."""
    from lics import report as rep
    from lics.report import tables

    assert tables._row_name("lics", True, True) == "**lics** (shipped chain)"
    assert tables._row_name("fsmt", False, True) == "fsmt (safety off)"
    assert tables._row_name("lics", True, False) == "**lics** (shipped chain) (safety on)"
    labels = []
    import matplotlib.axes

    real = matplotlib.axes.Axes.plot

    def spy(self, *args, **kw):
        labels.append(kw.get("label"))
        return real(self, *args, **kw)

    monkeypatch.setattr(matplotlib.axes.Axes, "plot", spy)
    cell = {"success_pct": 100.0, "avg_time_s": 5.0, "avg_score": 0.5, "n_worlds": 1}
    report = {"config": {"safety_main": True, "experts": ["fsmt"]},
              "table1": {"speeds": [1.4], "rows": [{"label": "lics", "safety": True, "cells": {"1.4": cell}},
                                                   {"label": "fsmt", "safety": False, "cells": {"1.4": cell}}]}}
    rep.plot_speed_sweep(report, str(tmp_path / "s.png"))
    assert "fsmt (safety off)" in labels and "lics" in labels and not any("safety on" in str(x) for x in labels)


def test_labels_and_schema_errors(tmp_path):
    a = _write(tmp_path / "a", TRIALS)
    b = _write(tmp_path / "b", [_t("lics", 1.2, 0, 0, "S", 10, 0.4, model="other.pt")])
    with pytest.raises(ReportError, match="several policies"):
        load_results([a], parse_labels(["%s=x" % a]))
    recs, _ = load_results([a], parse_labels(["%s:fsmt=expert" % a]))
    assert {r.label for r in recs} == {"lics", "expert"}
    a2 = _write(tmp_path / "a2", [_t("lics", 1.2, 0, 0, "S", 10, 0.4, model="m1.pt")])
    with pytest.raises(ReportError, match="2 models"):
        load_results([a2, b])
    with pytest.raises(ReportError, match="matched no trials"):
        load_results([a], parse_labels(["%s:dwa=x" % a]))
    with pytest.raises(ReportError, match="cannot read"):
        load_results([str(tmp_path / "missing")])
    # run-wide fields as defaults, aliases, a time limit called "timeout" is not an outcome
    r = record_from_dict({"world": 3, "success": 0, "collision": 1, "time": 2.5, "score": 0}, {"policy": "dwa",
                         "planner": "astar", "speed": 1.6, "timeout": 100.0, "options": {"model": "x.pt"}})  # fmt: skip
    assert (r.policy, r.planner, r.max_v, r.world_idx, r.outcome, r.options) == (
        "dwa", "astar", 1.6, 3, "collision", {"model": "x.pt"}
    )  # fmt: skip
    with pytest.raises(ReportError, match="no policy"):
        record_from_dict({"world_idx": 0, "success": True, "time": 1.0, "max_v": 1.0})


def test_trajectory_grid_reruns_recorded_trial(tmp_path):
    from lics.barn import TrialConfig, run_trial
    from lics.planning.base import make_planner
    from lics.policies import make_policy
    from lics.report import trajectory_grid
    from lics.world import generate_world

    worlds = {i: generate_world(40 + i, index=i) for i in (0, 1)}
    trials = []
    for w in (0, 1):
        for k in (0, 1):
            res = run_trial(
                worlds[w], make_policy("goal", max_v=1.0), make_planner("reference", world=worlds[w]),
                TrialConfig(max_v=1.0, seed=7 + k),
            )
            d = _t("goal", 1.0, w, k, "S" if res.success else "C" if res.collided else "T", res.time, res.nav_metric)
            d["seed"] = 7 + k
            if w == 1:  # a bench that stored the trajectory: drawn as is
                d["trajectory"] = res.trajectory.tolist()
            trials.append(d)
    recs, sources = load_results([_write(tmp_path / "g", trials)])
    assert recs[2].trajectory is not None and recs[2].trajectory.shape[1] == 3
    rep = build_report(recs, ReportConfig(policies=("goal",), experts=("goal",)), sources)
    g = trajectory_grid(recs, rep, str(tmp_path / "grid.png"), world_loader=worlds.__getitem__)
    assert g is not None and os.path.getsize(g["path"]) > 10000
    assert sorted((p["world_idx"], p["rerun"]) for p in g["panels"]) == [(0, True), (1, True)]
    assert all(p["reproduced"] for p in g["panels"])  # deterministic from the recorded seed
    assert all(p["time_s"] == p["recorded_time_s"] for p in g["panels"])
    g = trajectory_grid(recs, rep, str(tmp_path / "grid2.png"), world_loader=worlds.__getitem__, rerun=False)
    assert sorted((p["world_idx"], p["rerun"]) for p in g["panels"]) == [(0, True), (1, False)]
    assert os.path.getsize(g["path"]) > 10000


def test_reference_table_straight_table_paper_rows_and_the_human_slot(tmp_path):
    """Table I is the reference path; the straight segment (also read from the old name 'static') has its own
    table; the paper's rows and the release come in their order; the LiCS-man row says what it needs."""
    trials = []
    for pol in ("lics_release", "fsmt", "lics_paper_safety", "lics", "lics_paper"):
        trials += [_t(pol, 1.4, 0, 0, "S", 10, 0.4), _t(pol, 1.4, 6, 0, "S", 8, 0.5)]
    trials += [_t("lics_paper", 1.4, 0, 0, "C", 3, 0, planner="static"),  # an old results folder
               _t("lics_paper", 1.4, 6, 0, "S", 9, 0.45, planner="straight")]
    recs, sources = load_results([_write(tmp_path / "r", trials)])
    assert {r.planner for r in recs} == {"reference", "straight"}
    rep = build_report(recs, ReportConfig(), sources)
    assert [r["label"] for r in rep["table1"]["rows"]] == ["lics", "lics_paper", "lics_paper_safety", "lics_release",
                                                           "fsmt"]
    assert rep["table1"]["planner"] == "reference" and rep["straight"]["planner"] == "straight"
    assert [r["label"] for r in rep["straight"]["rows"]] == ["lics_paper"]
    assert rep["straight"]["rows"][0]["cells"]["1.4"]["success_pct"] == 50.0
    assert rep["human"] == {"label": "lics_human", "present": False, "note": rep["human"]["note"]}
    md = render_markdown(rep)
    assert "Table I — the world's reference path" in md and "harder than the paper's setting" in md
    assert "lics_paper (network alone, the paper's configuration)" in md
    assert "lics_paper_safety (network + the paper's safety check, no steering)" in md
    assert "lics_release (the authors' released weights" in md
    assert md.count("lics_human (LiCS-man: needs a person's demonstrations") == 2  # Table I and the straight one
    assert "docs/human-demonstrations.md" in md
    recs2, _ = load_results([_write(tmp_path / "h", trials + [_t("lics_human", 1.4, 0, 0, "S", 10, 0.4)])])
    rep2 = build_report(recs2, ReportConfig(policies=("lics", "lics_human")), [])
    assert rep2["human"]["present"] and "LiCS-man:" not in render_markdown(rep2)


def test_every_table_names_the_robot_dynamics_and_mixed_dynamics_are_refused(tmp_path):
    gz = {"name": "gazebo", "latency": 0.03, "tau_v": 0.1, "tau_w": 0.1, "w_gain": 1.0, "scan_latency": 0.02}
    lagged = [dict(t, dynamics=gz) for t in TRIALS]
    recs, src = load_results([_write(tmp_path / "g", lagged)])
    assert {r.dynamics for r in recs} == {"gazebo"}
    md = render_markdown(build_report(recs, sources=src))
    headings = [line for line in md.splitlines() if line.startswith("#### ")]
    assert headings and all("robot dynamics `gazebo` (latency 0.03, tau_v 0.1" in h for h in headings), headings
    # results written before the simulator had dynamics ran on the ideal robot
    old, _ = load_results([_write(tmp_path / "i", TRIALS)])
    assert {r.dynamics for r in old} == {"ideal"}
    with pytest.raises(ReportError, match="mix robot dynamics .*gazebo, ideal.*--dynamics"):
        build_report(recs + old)

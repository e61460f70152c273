"""CLI smoke tests: ``lics worlds``, ``lics sim`` (with a PNG) and ``lics perf --quick``."""

from __future__ import annotations

import json
import re

import pytest

from lics.cli import main
from lics.commands.perf import cpu_name
from lics.commands.sim import parse_options

LINE = re.compile(r"^\d+ [01] [01] [01] \d+\.\d{4} \d+\.\d{4}$")


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    """``lics sim`` writes generated worlds and pictures to the cache folder: keep it in tmp_path."""
    monkeypatch.setenv("LICS_CACHE", str(tmp_path / "cache"))


def test_worlds_generate_info_list_and_sim(tmp_path, capsys):
    out = tmp_path / "worlds"
    assert main(["worlds", "generate", "--out", str(out), "--count", "2", "--seed", "4"]) == 0
    assert (out / "world_files" / "world_1.world").is_file() and (out / "path_files" / "path_1.npy").is_file()
    capsys.readouterr()
    assert main(["worlds", "info", "--worlds", str(out), "--world", "1"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["world"] == 1 and info["cylinders"] > 96 and info["optimal_time_s"] > 5.0
    assert main(["worlds", "list", "--worlds", str(out), "--split", "all"]) == 0
    assert capsys.readouterr().out.split() == ["0", "1"]

    png = tmp_path / "trial.png"
    txt = tmp_path / "out.txt"
    argv = ["sim", "--worlds", str(out), "--world", "1", "--policy", "goal", "--max-v", "1.4", "--png", str(png)]
    assert main(argv + ["--out", str(txt)]) == 0
    line = capsys.readouterr().out.strip()
    assert LINE.match(line) and line.startswith("1 ")
    assert txt.read_text().strip() == line
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20000

    # the same world without the folder: generate_world(seed + N)
    assert main(["sim", "--world", "1", "--seed", "4", "--policy", "goal", "--max-v", "1.4", "--no-png"]) == 0
    assert capsys.readouterr().out.strip() == line


def test_sim_errors(tmp_path, capsys):
    assert main(["sim", "--worlds", str(tmp_path), "--world", "3", "--policy", "goal"]) == 2
    assert "unknown world index 3" in capsys.readouterr().err
    assert main(["sim", "--policy", "nope"]) == 2
    assert "unknown policy" in capsys.readouterr().err
    assert main(["sim", "--policy", "goal", "--max-v", "3.0"]) == 2
    assert "exceed" in capsys.readouterr().err


def test_sim_json(capsys):
    assert main(["sim", "--world", "0", "--policy", "goal", "--json", "--max-v", "1.0", "--timeout", "3",
                 "--no-png"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["world_idx"] == 0 and res["outcome"] in ("success", "collision", "timeout")
    assert res["line"].startswith("0 ") and len(res["trajectory_sha1"]) == 40 and res["safety"] is False


def test_parse_options():
    assert parse_options(["model=a.pt", "k=3", "x=0.5", "flag=true"]) == {
        "model": "a.pt",
        "k": 3,
        "x": 0.5,
        "flag": True,
    }
    with pytest.raises(ValueError):
        parse_options(["nokey"])


def test_perf_quick(capsys):
    assert main(["perf", "--json", "--quick", "--only", "lics.sim.perf"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["cpu"] == cpu_name() and res["modules"] == ["lics.sim.perf"]
    assert res["scan_us_p50"] > 0 and res["sim_realtime_factor"] > 0 and res["scan_beams"] == 720

"""The BARN Challenge submission: the Singularity definition, the launch file that run.py starts, the document.

No Singularity and no container registry are reachable in CI, so this checks what can be checked: the definition
parses (spython's Singularity recipe parser), builds on ROS Noetic with the Jackal packages' noetic branches,
copies only paths that exist, installs exactly the run-time requirement set that the Python 3.8 job of
``make test`` installs at its floor (no torch), builds with the venv's interpreter, and names a launch file that
exists and passes roslaunch-check's own check.
"""

from __future__ import annotations

import pathlib
import re

from packaging.requirements import Requirement
from spython.main.parse.parsers import SingularityParser

ROOT = pathlib.Path(__file__).resolve().parents[1]
DEF = ROOT / "submission" / "Singularityfile.def"
DOC = ROOT / "docs" / "barn-submission.md"
FORK = "/jackal_ws/src/the-barn-challenge"  # where the def copies the fork; the lics package is its lics/ folder


def _recipe():
    recipes = SingularityParser(str(DEF)).recipe
    assert len(recipes) == 1
    return next(iter(recipes.values()))


def _post() -> str:
    return "\n".join(_recipe().install)


def _in_repo(container_path: str) -> pathlib.Path:
    """A path inside the image's copy of the fork, as a path of this repository (the fork's lics/ folder)."""
    assert container_path.startswith(FORK + "/lics/"), container_path
    return ROOT / container_path[len(FORK + "/lics/"):]


def _requirement_lines(path: pathlib.Path):
    return [ln.split("#")[0].strip() for ln in path.read_text().splitlines() if ln.split("#")[0].strip()]


def test_the_definition_builds_on_noetic_with_the_jackal_noetic_branches():
    text = DEF.read_text()
    assert re.search(r"^Bootstrap: docker$", text, re.M) and re.search(r"^From: ros:noetic$", text, re.M)
    assert _recipe().fromHeader == "ros:noetic"
    post = _post()
    for repo in ("jackal", "jackal_simulator", "jackal_desktop"):
        assert re.search(r"git clone https://github.com/jackal/%s.git --branch noetic-devel" % repo, post), repo
    assert "eband_local_planner" in post
    assert "rosdep install -y --from-paths src --ignore-src --rosdistro=noetic" in post
    assert "catkin_make -DPYTHON_EXECUTABLE=/venv/bin/python3" in post  # node wrappers use the venv


def test_every_copied_path_exists():
    files = _recipe().files
    assert files, "the definition copies the fork into the image"
    for entry in files:
        src, dst = entry.split() if isinstance(entry, str) else entry
        assert dst == FORK
        assert src == "." and (ROOT / "package.xml").is_file()
    post = _post()
    ignored = (ROOT / ".gitignore").read_text(encoding="utf-8").split()
    for path in re.findall(r"%s/lics/[\w./-]+" % re.escape(FORK), post):
        if re.search(r"test -f %s \|\|" % re.escape(path), post):
            # data the user places before building (the harness's, not the package's): git ignores it and the
            # build stops with a message when it is missing
            assert path[len(FORK + "/lics/"):] in ignored, path
            continue
        assert _in_repo(path).exists(), path


def test_the_pip_line_is_the_run_time_set_the_python38_job_tests():
    lines = [ln.strip() for ln in _post().splitlines() if re.match(r"\s*pip3? install", ln)]
    req = [ln for ln in lines if " -r " in ln]
    assert len(req) == 1, lines
    path = _in_repo(req[0].split(" -r ", 1)[1].strip())
    assert path == ROOT / "requirements-runtime.txt" and path.is_file()
    assert not any("torch" in ln for ln in lines), "the run time installs no torch"
    # the floor that the 3.8 job installs lies inside the ranges the image installs, at their lower ends
    ranges = {r.name: r for r in (Requirement(x) for x in _requirement_lines(path))}
    floor = {r.name: r for r in (Requirement(x) for x in _requirement_lines(ROOT / "requirements-runtime-floor.txt"))}
    for name, r in ranges.items():
        assert name in floor, "the floor file pins %s" % name
        pinned = str(floor[name].specifier).lstrip("=")
        assert r.specifier.contains(pinned), (name, pinned, str(r.specifier))
        assert ">=%s" % pinned in str(r.specifier), "%s: the range starts at the tested floor" % name


def test_the_definition_checks_the_shipped_model_without_torch():
    assert "make_policy('lics')" in _post()
    for suffix in (".pt", ".onnx", ".runtime.json", ".runtime.npz"):
        assert (ROOT / "models" / ("lics" + suffix)).is_file()


def test_the_submission_launch_file_passes_roslaunch_check(monkeypatch):
    """``roslaunch-check``'s own check (Debian ships its module, ``roslaunch.rlutil.check_roslaunch``, not the
    script): every node's package and executable resolves, every included file and argument exists."""
    import roslaunch.config
    import roslaunch.rlutil

    launch = ROOT / "launch" / "barn_submission.launch"
    assert launch.is_file()
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(ROOT))
    error = roslaunch.rlutil.check_roslaunch(str(launch))
    assert error is None, error
    cfg = roslaunch.config.load_config_default([str(launch)], None, verbose=False)
    assert {n.name for n in cfg.nodes} == {"global_planner", "lics_node", "safety_check"}
    params = {k: p.value for k, p in cfg.params.items()}
    assert params["/lics_node/policy"] == "lics" and params["/lics_node/use_safety"] is True
    assert params["/global_planner/planner"] == "astar"


def test_the_document_gives_the_exact_steps():
    text = DOC.read_text()
    for needle in ("Singularityfile.def", "singularity build", "singularity_run.sh", "run.py",
                   "barn_submission.launch", "lics export", "--world_idx"):
        assert needle in text, needle

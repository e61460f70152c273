"""The whole Python tree must parse as Python 3.8 (ROS Noetic on Ubuntu 20.04 runs 3.8)."""

from __future__ import annotations

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _python_files():
    files = [p for d in ("src", "test", "tools") for p in (ROOT / d).rglob("*.py")]
    files += [p for p in (ROOT / "nodes").glob("*") if p.is_file()] + [ROOT / "setup.py"]
    return files


def test_tree_parses_as_python38():
    files = _python_files()
    assert len(files) > 5
    for path in files:
        ast.parse(path.read_text(encoding="utf-8"), filename=str(path), feature_version=(3, 8))


def test_every_module_uses_postponed_annotations():
    missing = [
        str(p.relative_to(ROOT))
        for p in _python_files()
        if p.suffix == ".py" and p.name != "setup.py" and p.stat().st_size > 0
        and "from __future__ import annotations" not in p.read_text(encoding="utf-8")
    ]
    assert not missing, "add 'from __future__ import annotations' to: %s" % missing

"""Sorting recorded human demonstrations: only collision-free successful trials train (DESIGN §5).

``record_joystick.launch sim:=true`` writes one bag per trial with ``barn_trial``'s ``/lics/metadata`` (world,
outcome); a person also crashes and times out. This reads the metadata only (fast: one message per bag) and moves
the bags of failed or unfinished trials out of the training folder::

    python -m lics.teleop.sessions data/human --move-failed data/human_failed

It prints one JSON object: per outcome the bags, and the totals. A bag without metadata (recorded on a robot, or
the recording stopped before the trial ended) counts as ``unknown`` and stays unless ``--move-unknown``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from typing import Dict, List, Optional

from rosbags.rosbag1 import Reader

from lics.data.schema import TOPIC_META, BagMeta, SchemaError

__all__ = ["SessionError", "bag_outcome", "main", "sort_bags"]


class SessionError(RuntimeError):
    """A folder that cannot be sorted (names it and the problem)."""


def bag_outcome(path: str) -> str:
    """``success``, ``collided``, ``timeout``, ``unknown`` (no metadata or no outcome) or ``unreadable``."""
    try:
        with Reader(path) as reader:
            conns = [c for c in reader.connections if c.topic == TOPIC_META]
            # (an empty connection list would mean every topic to rosbags)
            raw = next((raw for _, _, raw in reader.messages(connections=conns)), None) if conns else None
    except Exception:  # rosbags raises several kinds on a damaged or still-open (.active) file
        return "unreadable"
    if raw is None:
        return "unknown"
    from lics.data.writer import typestore

    try:
        meta = BagMeta.from_json(typestore().deserialize_ros1(raw, "std_msgs/msg/String").data)
    except (SchemaError, TypeError, ValueError):
        return "unknown"
    if meta.success:
        return "success"
    if meta.collided:
        return "collided"
    if meta.timeout:
        return "timeout"
    return "unknown"


def sort_bags(folder: str, move_failed: Optional[str] = None, move_unknown: bool = False) -> Dict[str, List[str]]:
    """Outcome -> bag paths of ``folder`` (recursively); failed ones moved under ``move_failed`` when given.

    Raises:
        SessionError: ``folder`` is not a directory, or ``move_failed`` lies inside it.
    """
    if not os.path.isdir(folder):
        raise SessionError("%s is not a directory of bags" % folder)
    if move_failed and os.path.abspath(move_failed).startswith(os.path.abspath(folder) + os.sep):
        raise SessionError("--move-failed %s lies inside %s: the moved bags would still be read for training"
                           % (move_failed, folder))
    out: Dict[str, List[str]] = {}
    for root, _, files in os.walk(folder):
        for name in sorted(files):
            if name.endswith(".bag"):
                path = os.path.join(root, name)
                out.setdefault(bag_outcome(path), []).append(path)
    if move_failed:
        drop = ["collided", "timeout", "unreadable"] + (["unknown"] if move_unknown else [])
        for kind in drop:
            moved = []
            for path in out.get(kind, []):
                dest = os.path.join(move_failed, os.path.relpath(path, folder))
                os.makedirs(os.path.dirname(dest), exist_ok=True)
                shutil.move(path, dest)
                moved.append(dest)
            if kind in out:
                out[kind] = moved
    return out


def main(argv: Optional[List[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m lics.teleop.sessions", description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", help="folder of recorded bags")
    parser.add_argument("--move-failed", default=None, help="move bags of failed trials here (outside FOLDER)")
    parser.add_argument("--move-unknown", action="store_true", help="move bags without an outcome too")
    args = parser.parse_args(argv)
    try:
        sorted_bags = sort_bags(args.folder, args.move_failed, args.move_unknown)
    except SessionError as exc:
        print("lics.teleop.sessions: %s" % exc, file=sys.stderr)
        return 2
    summary = {"bags": sorted_bags, "counts": {k: len(v) for k, v in sorted(sorted_bags.items())},
               "moved_to": args.move_failed}
    print(json.dumps(summary, indent=1, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())

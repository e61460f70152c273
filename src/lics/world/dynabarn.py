"""DynaBARN: the BARN harness's worlds 300-359 with moving cylinders, read, written and generated.

The harness (``run.py --world_idx 300+k``) loads ``DynaBARN/world_k.world``: a ground plane, the sun, 5-24
cylinders of radius 0.5 m that a model plugin moves along key frames (Gazebo's ``PoseAnimation``:
:mod:`lics.world.moving`), and three static walls around the 20 m field (``back_wall`` at x = -10,
``top_wall`` and ``bottom_wall`` at y = +/-10; the side at x = +10 is open and the robot spawns outside it).
The plugins are compiled, so the key frames come from ``keyframes.json``
(``{"worlds": {"k": [{"model", "radius", "loop_s", "keyframes": [[t, x, y], ...]}, ...]}}``).

A DynaBARN folder is any folder with the world files and a ``keyframes.json``:

- ``DIR/world_files/world_k.world[.gz]`` + ``DIR/keyframes.json`` (the layout of ``shared/dynabarn``);
- ``DIR/world_k.world[.gz]`` + ``DIR/keyframes.json``, or the harness's ``.../worlds/DynaBARN/world_k.world``
  with ``keyframes.json`` beside the ``DynaBARN`` folder (``.../worlds/keyframes.json``).

:func:`lics.world.load_world` and :func:`lics.world.find_world_indices` read such a folder by its harness indices
``300 + k``; a folder without ``keyframes.json`` is a static BARN folder and is read as before.

The world files are not well-formed XML (the wall models write ``<pose frame=>`` and the first one has a stray
``\\`` after ``<static>1</static>``); :func:`repair_sdf` repairs exactly these two defects before parsing.

The trial protocol (spawn, goal, timeout, the harness's score and the intended one) is data here:
:data:`START_WORLD`, :data:`GOAL_WORLD`, :data:`GOAL_RADIUS`, :data:`TIMEOUT`, :func:`harness_nav_metric`,
:func:`intended_nav_metric`. :func:`generate_dynabarn_world` draws new worlds like the 60.
"""

from __future__ import annotations

import json
import math
import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from lics.world.model import SUCCESS_SPEED, PathLike, World, WorldError
from lics.world.moving import MovingObstacle

__all__ = [
    "DYNABARN_FIRST_INDEX",
    "DYNABARN_INDICES",
    "GOAL_RADIUS",
    "GOAL_WORLD",
    "START_WORLD",
    "TIMEOUT",
    "DynaBarnGeneratorConfig",
    "DynaBarnWorld",
    "SdfModel",
    "box_segments",
    "dynabarn_sdf",
    "find_dynabarn_indices",
    "find_keyframes",
    "generate_dynabarn_world",
    "generate_dynabarn_worlds",
    "harness_nav_metric",
    "intended_nav_metric",
    "is_dynabarn_folder",
    "keyframe_statistics",
    "load_dynabarn_world",
    "load_keyframes",
    "parse_dynabarn_sdf",
    "repair_sdf",
    "write_dynabarn_folder",
]

# ----------------------------------------------------------------------------------------------------------
# The harness's indices and trial protocol (run.py), world frame

DYNABARN_FIRST_INDEX = 300
"""``run.py --world_idx 300 + k`` loads ``DynaBARN/world_k.world``."""
DYNABARN_COUNT = 60
DYNABARN_INDICES = tuple(range(DYNABARN_FIRST_INDEX, DYNABARN_FIRST_INDEX + DYNABARN_COUNT))
"""The harness's DynaBARN indices, 300..359 (the split ``dynabarn``)."""

START_WORLD = (11.0, 0.0, 3.14)
"""Spawn pose ``(x, y, yaw)``: outside the open side of the field, facing the back wall."""
GOAL_RELATIVE = (-20.0, 0.0)
"""The goal as run.py gives it: relative to the spawn."""
GOAL_WORLD = (START_WORLD[0] + GOAL_RELATIVE[0], START_WORLD[1] + GOAL_RELATIVE[1])
"""``(-9, 0)``: 0.75 m in front of the back wall's face."""
GOAL_RADIUS = 1.0
"""m: the trial succeeds when the robot is within this distance of :data:`GOAL_WORLD`."""
TIMEOUT = 100.0
"""s, counted from the moment the robot has moved :data:`START_DISTANCE` from the spawn."""
START_DISTANCE = 0.1
"""m: the trial's clock starts when the robot is this far from the spawn."""

HARNESS_PATH_LENGTH = GOAL_RELATIVE[0] - START_WORLD[0]
"""-31 m: run.py's ``GOAL_POSITION[0] - INIT_POSITION[0]`` mixes the relative goal with the absolute spawn."""
HARNESS_OPTIMAL_TIME = HARNESS_PATH_LENGTH / SUCCESS_SPEED
"""-15.5 s: run.py's ``optimal_time`` for these worlds (negative)."""
HARNESS_SUCCESS_SCORE = 0.125
"""run.py's ``nav_metric`` of every success here: ``-15.5 / clip(T, -31, -124)`` = ``-15.5 / -124``."""
PATH_LENGTH = 20.0
"""m: the straight line from the field's open side to the goal, the intended reference length."""
OPTIMAL_TIME = PATH_LENGTH / SUCCESS_SPEED
"""10 s: the intended T* (20 m at the 2 m/s the score assumes)."""

HALF_FIELD = 10.0
"""m: the field is ``[-10, 10]^2``."""
WALL_BOXES: Tuple[Tuple[str, float, float, float, float], ...] = (
    ("back_wall", -10.0, 0.0, 0.5, 20.0),
    ("top_wall", 0.0, 10.0, 20.0, 0.5),
    ("bottom_wall", 0.0, -10.0, 20.0, 0.5),
)
"""The three static walls ``(name, x, y, size_x, size_y)``, the same in all 60 worlds (1 m high, yaw 0)."""
OBSTACLE_RADIUS = 0.5

# Statistics of the 60 worlds' keyframes.json (keyframe_statistics; a test checks them against the file)
OBSTACLE_COUNT_RANGE = (5, 24)
"""Moving obstacles per world, fewest and most (median 17, 963 in all)."""
KEYFRAME_COUNT_RANGE = (3, 16)
"""Key frames per obstacle, fewest and most."""
SEGMENT_SPEED_RANGE = (0.49, 1.95)
"""m/s: the slowest and fastest straight-line speed between two key frames (0.4946 and 1.9470, rounded
outward to 0.01 m/s; median 1.40)."""
LOOP_S_RANGE = (12.42, 88.01)
"""s: the shortest and longest animation."""
CLOSED_FRACTION = 67.0 / 963.0
"""Share of the obstacles whose path ends where it starts (a closed spline: smooth at the loop's wrap)."""

KEYFRAMES_NAME = "keyframes.json"
KEYFRAMES_FORMAT = "lics-dynabarn-keyframes/1"


# ----------------------------------------------------------------------------------------------------------
# Scores


def harness_nav_metric(success: bool, time: float) -> float:
    """run.py's ``nav_metric`` for a DynaBARN trial, as it computes it: 0.125 for every success, else 0.

    ``int(success) * optimal_time / np.clip(time, 2 * optimal_time, 8 * optimal_time)`` with the negative
    :data:`HARNESS_OPTIMAL_TIME`; numpy's clip with ``a_min > a_max`` returns ``a_max``.
    """
    t_star = HARNESS_OPTIMAL_TIME
    return float(int(bool(success)) * t_star / np.clip(float(time), 2.0 * t_star, 8.0 * t_star)) + 0.0


def intended_nav_metric(success: bool, time: float) -> float:
    """The score with the intended T* (:data:`OPTIMAL_TIME`, 10 s): BARN's ``1[success] · T* / clip(T, 2T*, 8T*)``
    (:func:`lics.barn.score`)."""
    from lics.barn import score  # lics.barn builds on lics.world: imported when called

    return score(success, float(time), OPTIMAL_TIME)


# ----------------------------------------------------------------------------------------------------------
# The world value


@dataclass(frozen=True, eq=False)
class DynaBarnWorld(World):
    """A DynaBARN world: the static walls as :class:`World` holds walls (segments), the moving cylinders in
    :attr:`moving`, and the harness's protocol (spawn, goal, timeout, T*).

    ``cylinders`` holds static cylinders (none in the 60), ``grid`` and ``path_cells`` are ``None``.
    """

    @property
    def k(self) -> int:
        """The file number: ``DynaBARN/world_k.world`` for the harness index ``300 + k``."""
        return int(self.index if self.index is not None else DYNABARN_FIRST_INDEX) - DYNABARN_FIRST_INDEX

    @property
    def start(self) -> Tuple[float, float, float]:
        return START_WORLD

    @property
    def goal(self) -> Tuple[float, float]:
        return GOAL_WORLD

    @property
    def goal_radius(self) -> float:
        return GOAL_RADIUS

    @property
    def timeout(self) -> float:
        return TIMEOUT

    def optimal_path_length(self) -> float:
        """The intended reference length, 20 m (the field's width; run.py's own value is -31 m)."""
        return PATH_LENGTH

    def optimal_time(self) -> float:
        """The intended T*, 10 s (:data:`OPTIMAL_TIME`; run.py's own is :data:`HARNESS_OPTIMAL_TIME`)."""
        return OPTIMAL_TIME

    def path_points(self) -> np.ndarray:
        """The straight line spawn -> goal ``(2, 2)``, world frame."""
        return np.array([START_WORLD[:2], GOAL_WORLD], dtype=np.float64)

    @property
    def field_cylinders(self) -> np.ndarray:
        return self.cylinders

    def obstacle_positions(self, t: float) -> np.ndarray:
        """Centres ``(m, 2)`` of the moving obstacles at animation time ``t`` (s since the world loaded)."""
        if not self.moving:
            return np.zeros((0, 2))
        return np.array([o.position(t) for o in self.moving], dtype=np.float64)


# ----------------------------------------------------------------------------------------------------------
# Folders


def find_keyframes(folder: PathLike) -> Optional[str]:
    """The ``keyframes.json`` that makes ``folder`` a DynaBARN folder, or ``None`` (a static BARN folder).

    ``folder/keyframes.json``, or, for a folder named ``DynaBARN`` (the harness's ``worlds/DynaBARN``), a
    ``keyframes.json`` beside it.
    """
    folder = os.path.normpath(os.fspath(folder))
    p = os.path.join(folder, KEYFRAMES_NAME)
    if os.path.isfile(p):
        return p
    if os.path.basename(folder) == "DynaBARN":
        p = os.path.join(os.path.dirname(folder), KEYFRAMES_NAME)
        if os.path.isfile(p):
            return p
    return None


def is_dynabarn_folder(folder: PathLike) -> bool:
    """True when ``folder`` exists and has a key-frames file (:func:`find_keyframes`)."""
    return os.path.isdir(os.fspath(folder)) and find_keyframes(folder) is not None


def _world_file(folder: str, k: int) -> Optional[str]:
    for sub in ("world_files", ""):
        for ext in (".world", ".world.gz"):
            p = os.path.join(folder, sub, "world_%d%s" % (k, ext))
            if os.path.isfile(p):
                return p
    return None


def find_dynabarn_indices(folder: PathLike) -> List[int]:
    """Sorted harness indices ``300 + k`` of every ``world_k.world[.gz]`` in either layout of ``folder``."""
    folder = os.fspath(folder)
    if not os.path.isdir(folder):
        raise WorldError("world folder %s does not exist" % folder)
    found = set()
    for sub in ("world_files", ""):
        d = os.path.join(folder, sub)
        if not os.path.isdir(d):
            continue
        for name in os.listdir(d):
            m = re.fullmatch(r"world_(\d+)\.world(\.gz)?", name)
            if m:
                found.add(DYNABARN_FIRST_INDEX + int(m.group(1)))
    return sorted(found)


# ----------------------------------------------------------------------------------------------------------
# keyframes.json

_KEYFRAME_CACHE: Dict[str, Tuple[Tuple[int, ...], Dict[int, List[Dict[str, Any]]]]] = {}


def _number(v: Any, what: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise ValueError("%s must be a finite number, got %r" % (what, v))
    return float(v)


def _check_keyframe_data(data: Any) -> Dict[int, List[Dict[str, Any]]]:
    if not isinstance(data, dict) or not isinstance(data.get("worlds"), dict):
        raise ValueError('expected an object {"worlds": {"k": [obstacle, ...]}}')
    fmt = data.get("format", KEYFRAMES_FORMAT)
    if not (isinstance(fmt, str) and fmt.startswith("lics-dynabarn-keyframes/")):
        raise ValueError("unknown format %r (expected %s)" % (fmt, KEYFRAMES_FORMAT))
    out: Dict[int, List[Dict[str, Any]]] = {}
    for key, obs in data["worlds"].items():
        if not re.fullmatch(r"\d+", str(key)):
            raise ValueError("world key %r is not a file number k" % (key,))
        if not isinstance(obs, list):
            raise ValueError("world %s: expected a list of obstacles" % key)
        rows = []
        for j, o in enumerate(obs):
            where = "world %s obstacle %d" % (key, j)
            if not isinstance(o, dict):
                raise ValueError("%s: expected an object" % where)
            name = o.get("model")
            if not isinstance(name, str) or not name:
                raise ValueError("%s: 'model' must be a model name" % where)
            kf = o.get("keyframes")
            if not isinstance(kf, list) or not kf or not all(isinstance(r, list) and len(r) == 3 for r in kf):
                raise ValueError("%s (%s): 'keyframes' must be a non-empty list of [t, x, y]" % (where, name))
            rows.append({
                "model": name,
                "radius": _number(o.get("radius"), "%s (%s): radius" % (where, name)),
                "loop_s": _number(o.get("loop_s"), "%s (%s): loop_s" % (where, name)),
                "keyframes": [[_number(v, "%s (%s): key frame" % (where, name)) for v in r] for r in kf],
            })
        out[int(key)] = rows
    return out


def _keyframe_data(path: str) -> Dict[int, List[Dict[str, Any]]]:
    try:
        st = os.stat(path)
    except OSError as exc:
        raise WorldError("%s: cannot read key frames: %s" % (path, exc)) from None
    stamp = (st.st_ino, st.st_mtime_ns, st.st_ctime_ns, st.st_size)
    hit = _KEYFRAME_CACHE.get(path)
    if hit is not None and hit[0] == stamp:
        return hit[1]
    try:
        with open(path, "rb") as f:
            data = json.loads(f.read().decode("utf-8"))
        worlds = _check_keyframe_data(data)
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise WorldError("%s: malformed key frames: %s" % (path, exc)) from None
    _KEYFRAME_CACHE[path] = (stamp, worlds)
    return worlds


def _obstacles(rows: Sequence[Mapping[str, Any]]) -> List[MovingObstacle]:
    return [MovingObstacle(radius=r["radius"], keyframes=np.array(r["keyframes"], dtype=np.float64),
                           loop_s=r["loop_s"], name=r["model"]) for r in rows]


def load_keyframes(path: PathLike) -> Dict[int, List[MovingObstacle]]:
    """Every world's moving obstacles in a ``keyframes.json``: ``{k: [MovingObstacle, ...]}`` (file order)."""
    return {k: _obstacles(rows) for k, rows in _keyframe_data(os.fspath(path)).items()}


def keyframe_statistics(path: PathLike) -> Dict[str, float]:
    """What the generator's defaults are drawn from: counts, segment speeds, loop lengths of a key-frames file.

    Segment speed = straight-line distance / time between two successive key frames (pairs less than 1e-6 s
    apart are left out).
    """
    worlds = _keyframe_data(os.fspath(path))
    counts = [len(v) for v in worlds.values()]
    speeds: List[float] = []
    nkf: List[int] = []
    loops: List[float] = []
    closed = 0
    for rows in worlds.values():
        for r in rows:
            kf = np.array(r["keyframes"], dtype=np.float64)
            nkf.append(kf.shape[0])
            loops.append(r["loop_s"])
            closed += bool(np.all(np.abs(kf[0, 1:] - kf[-1, 1:]) <= 1e-3))
            dt = np.diff(kf[:, 0])
            d = np.hypot(*np.diff(kf[:, 1:], axis=0).T)
            ok = dt > 1e-6
            speeds.extend((d[ok] / dt[ok]).tolist())
    total = int(sum(counts))
    return {
        "worlds": len(worlds),
        "obstacles": total,
        "obstacles_min": int(min(counts)),
        "obstacles_max": int(max(counts)),
        "obstacles_median": float(np.median(counts)),
        "keyframes_min": int(min(nkf)),
        "keyframes_max": int(max(nkf)),
        "speed_min": float(min(speeds)),
        "speed_max": float(max(speeds)),
        "speed_median": float(np.median(speeds)),
        "loop_min": float(min(loops)),
        "loop_max": float(max(loops)),
        "closed": closed,
        "closed_fraction": closed / total if total else 0.0,
    }


# ----------------------------------------------------------------------------------------------------------
# World files

_REPAIRS = (
    ("<pose frame=>", "<pose frame=''>"),  # an attribute without a value (the three walls)
    ("</static>\\", "</static>"),  # a stray backslash after the back wall's <static>
)


def repair_sdf(text: str) -> str:
    """The text with exactly the two defects of the DynaBARN world files repaired (a no-op on well-formed SDF)."""
    for bad, good in _REPAIRS:
        text = text.replace(bad, good)
    return text


@dataclass(frozen=True)
class SdfModel:
    """One ``<model>`` of a world file (world frame; the link's pose composed with the model's).

    Attributes:
        name: the model's name.
        shape: ``"cylinder"``, ``"box"`` or ``""`` (no collision geometry of these kinds).
        x, y, yaw: its pose, m and rad.
        radius: cylinder radius, m (0 for a box).
        size: box size ``(x, y)``, m (``(0, 0)`` for a cylinder).
        plugin: the ``filename`` of its model plugin (``easylibobs_N.so``), or ``""``.
    """

    name: str
    shape: str
    x: float
    y: float
    yaw: float
    radius: float = 0.0
    size: Tuple[float, float] = (0.0, 0.0)
    plugin: str = ""


def _pose(text: Optional[str], where: str) -> List[float]:
    try:
        v = [float(s) for s in (text or "0 0 0 0 0 0").split()]
    except ValueError:
        raise WorldError("%s: malformed <pose> %r" % (where, text)) from None
    if len(v) != 6 or not all(math.isfinite(a) for a in v):
        raise WorldError("%s: <pose> must be 6 finite numbers, got %r" % (where, text))
    return v


def parse_dynabarn_sdf(text: str, where: str = "<world>") -> List[SdfModel]:
    """The models that are direct children of ``<world>`` in a DynaBARN world text (repaired first).

    ``<include>`` elements (the ground plane, the sun) are not models and are skipped.

    Raises:
        WorldError: the text is not XML even after :func:`repair_sdf`, has no ``<world>``, or a pose, radius or
            size is malformed.
    """
    try:
        root = ET.fromstring(repair_sdf(text))
    except ET.ParseError as exc:
        raise WorldError("%s: malformed world file (XML error after the DynaBARN repairs: %s)" % (where, exc)) from None
    world = root if root.tag == "world" else root.find("world")
    if world is None:
        raise WorldError("%s: no <world> element (is this a Gazebo SDF .world file?)" % where)
    out: List[SdfModel] = []
    for model in world.findall("model"):
        name = model.get("name", "?")
        here = "%s: model %r" % (where, name)
        pose = _pose(model.findtext("pose"), here)
        link = _pose(model.findtext("link/pose"), here)
        yaw = pose[5]
        c, s = math.cos(yaw), math.sin(yaw)
        x, y = pose[0] + c * link[0] - s * link[1], pose[1] + s * link[0] + c * link[1]
        yaw_all = yaw + link[5]
        plugin = model.find("plugin")
        pname = plugin.get("filename", "") if plugin is not None else ""
        cyl = model.find("link/collision/geometry/cylinder")
        box = model.find("link/collision/geometry/box")
        try:
            if cyl is not None:
                r = float(cyl.findtext("radius") or "nan")
                if not (r > 0 and math.isfinite(r)):
                    raise ValueError
                out.append(SdfModel(name, "cylinder", x, y, yaw_all, radius=r, plugin=pname))
            elif box is not None:
                size = [float(v) for v in (box.findtext("size") or "").split()]
                if len(size) != 3 or not all(v > 0 and math.isfinite(v) for v in size):
                    raise ValueError
                out.append(SdfModel(name, "box", x, y, yaw_all, size=(size[0], size[1]), plugin=pname))
            else:
                out.append(SdfModel(name, "", x, y, yaw_all, plugin=pname))
        except ValueError:
            raise WorldError("%s has a malformed cylinder <radius> or box <size>" % here) from None
    return out


def box_segments(x: float, y: float, yaw: float, size_x: float, size_y: float) -> np.ndarray:
    """The outline ``(4, 4)`` ``x0, y0, x1, y1`` of a box footprint centred at ``(x, y)``, counter-clockwise."""
    hx, hy = 0.5 * size_x, 0.5 * size_y
    c, s = math.cos(yaw), math.sin(yaw)
    corners = [(x + c * dx - s * dy, y + s * dx + c * dy) for dx, dy in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))]
    return np.array([corners[i] + corners[(i + 1) % 4] for i in range(4)], dtype=np.float64)


def _walls_of(boxes: Iterable[Tuple[float, float, float, float, float]]) -> np.ndarray:
    segs = [box_segments(*b) for b in boxes]
    return np.vstack(segs) if segs else np.zeros((0, 4))


def standard_walls() -> np.ndarray:
    """The wall segments ``(12, 4)`` of the three boxes of :data:`WALL_BOXES` (what every DynaBARN world holds)."""
    return _walls_of((x, y, 0.0, sx, sy) for _, x, y, sx, sy in WALL_BOXES)


def _read_text(path: str) -> str:
    from lics.world.barn_files import _read_text as read  # lazily: barn_files imports this module

    return read(path)


def load_dynabarn_world(folder: PathLike, index: int, keyframes: Optional[PathLike] = None) -> DynaBarnWorld:
    """Loads the DynaBARN world of harness index ``index`` (``300 + k``: ``world_k.world``) from ``folder``.

    Args:
        folder: a DynaBARN folder (either layout, plain or gzipped ``.world``).
        index: the harness index, 300..359 for the 60.
        keyframes: the key-frames file; by default :func:`find_keyframes` of ``folder``.

    Returns:
        The world: the walls' box outlines as segments, static cylinders (none in the 60), and one
        :class:`MovingObstacle` per animated cylinder in key-frame file order.

    Raises:
        WorldError: a file is missing or malformed, the index is not ``300 + k`` of a file here, or the world
            file's animated cylinders and the key frames do not name the same models with the same radius.
    """
    folder = os.fspath(folder)
    if not os.path.isdir(folder):
        raise WorldError("world folder %s does not exist" % folder)
    try:
        index = int(index)
    except (TypeError, ValueError):
        raise WorldError("world index %r is not an integer" % (index,)) from None
    kpath = os.fspath(keyframes) if keyframes is not None else find_keyframes(folder)
    if kpath is None:
        raise WorldError("%s is not a DynaBARN folder: no %s in it (or beside a DynaBARN folder)"
                         % (folder, KEYFRAMES_NAME))
    k = index - DYNABARN_FIRST_INDEX
    wpath = _world_file(folder, k) if k >= 0 else None
    if wpath is None:
        known = find_dynabarn_indices(folder)
        span = "%d..%d (%d worlds)" % (known[0], known[-1], len(known)) if known else "none"
        raise WorldError(
            "unknown DynaBARN world index %d: the harness's DynaBARN indices are 300 + k for world_k.world, and %s "
            "has no world_files/world_%d.world[.gz] or world_%d.world[.gz] (found: %s)"
            % (index, folder, k, k, span)
        )
    models = parse_dynabarn_sdf(_read_text(wpath), wpath)
    worlds = _keyframe_data(kpath)
    if k not in worlds:
        raise WorldError("%s: no key frames for world %d (%s)" % (kpath, k, wpath))
    rows = worlds[k]
    animated = {m.name: m for m in models if m.shape == "cylinder" and m.plugin}
    named = [r["model"] for r in rows]
    if len(set(named)) != len(named):
        raise WorldError("%s: world %d names a model twice" % (kpath, k))
    missing = sorted(set(animated) - set(named))
    extra = sorted(set(named) - set(animated))
    if missing or extra:
        raise WorldError(
            "%s and %s disagree: animated cylinders without key frames %s, key frames for models not in the "
            "world file %s" % (wpath, kpath, missing[:5], extra[:5])
        )
    for r in rows:
        if abs(animated[r["model"]].radius - r["radius"]) > 1e-9:
            raise WorldError("%s: model %r has radius %g in the world file and %g in %s"
                             % (wpath, r["model"], animated[r["model"]].radius, r["radius"], kpath))
    static = [m for m in models if m.shape == "cylinder" and not m.plugin]
    radius = static[0].radius if static else 0.075
    if any(abs(m.radius - radius) > 1e-9 for m in static):
        raise WorldError("%s: static cylinders have different radii; one radius is supported" % wpath)
    walls = _walls_of((m.x, m.y, m.yaw, m.size[0], m.size[1]) for m in models if m.shape == "box")
    return DynaBarnWorld(
        cylinders=np.array([(m.x, m.y) for m in static], dtype=np.float64).reshape(-1, 2),
        radius=radius,
        walls=walls,
        index=index,
        name="world_%d" % index,
        moving=tuple(_obstacles(rows)),
    )


# ----------------------------------------------------------------------------------------------------------
# Writing (the harness's file format, its two defects included, so that what Gazebo reads is what is read here)


def dynabarn_sdf(obstacles: Sequence[MovingObstacle]) -> str:
    """The world-file text of a DynaBARN world with ``obstacles``: the harness's header, one cylinder model with
    its plugin ``NAME.so`` per obstacle, and its three walls (byte for byte as in the 60)."""
    parts = [_SDF_HEADER]
    for o in obstacles:
        if not re.fullmatch(r"[A-Za-z0-9_]+", o.name or ""):
            raise WorldError("moving obstacle name %r cannot name a model and its plugin" % (o.name,))
        parts.append(_SDF_OBSTACLE.format(name=o.name, radius=o.radius))
    parts.append(_SDF_WALLS)
    return "".join(parts)


def _keyframes_json(worlds: Mapping[int, Sequence[Mapping[str, Any]]]) -> str:
    """``keyframes.json`` text in the shared file's layout: one obstacle a line."""
    blocks = []
    for k in sorted(worlds):
        lines = [json.dumps({"model": r["model"], "radius": r["radius"], "loop_s": r["loop_s"],
                             "keyframes": r["keyframes"]}, separators=(",", ":")) for r in worlds[k]]
        blocks.append('"%d":[\n%s]' % (k, ",\n".join(lines)))
    head = '{"format":"%s","units":"m, s, BARN harness world frame","worlds":{' % KEYFRAMES_FORMAT
    return head + ",".join(blocks) + "}}\n"


def _rows(obstacles: Sequence[MovingObstacle]) -> List[Dict[str, Any]]:
    return [{"model": o.name, "radius": float(o.radius), "loop_s": float(o.loop_s),
             "keyframes": [[float(v) for v in row] for row in o.keyframes]} for o in obstacles]


def write_dynabarn_folder(folder: PathLike, worlds: Iterable[World], harness_layout: bool = False) -> List[str]:
    """Writes DynaBARN worlds (each with ``index`` = 300 + k and its ``moving`` obstacles) into ``folder``.

    ``world_files/world_k.world`` (or ``world_k.world`` with ``harness_layout``) and ``keyframes.json``; worlds
    already in an existing ``keyframes.json`` are kept unless rewritten. All files are replaced together
    (temporary files, then renames). Only the three standard walls are written (the world's ``walls`` are not
    read), as the 60 hold them.

    Returns:
        The paths written, the key-frames file last.
    """
    from lics.world.barn_files import _atomic_write_all  # lazily: barn_files imports this module

    folder = os.fspath(folder)
    wdir = folder if harness_layout else os.path.join(folder, "world_files")
    kpath = os.path.join(folder, KEYFRAMES_NAME)
    try:
        os.makedirs(wdir, exist_ok=True)
    except OSError as exc:
        raise WorldError("cannot create output folder %s: %s" % (folder, exc)) from None
    rows: Dict[int, List[Dict[str, Any]]] = {}
    if os.path.isfile(kpath):
        rows.update(_keyframe_data(kpath))
    files: List[Tuple[str, bytes]] = []
    for w in worlds:
        if w.index is None or int(w.index) < DYNABARN_FIRST_INDEX:
            raise WorldError("%s: a DynaBARN world needs an index 300 + k, got %r" % (w.name, w.index))
        k = int(w.index) - DYNABARN_FIRST_INDEX
        obs = list(w.moving)
        files.append((os.path.join(wdir, "world_%d.world" % k), dynabarn_sdf(obs).encode("utf-8")))
        rows[k] = _rows(obs)
    files.append((kpath, _keyframes_json(rows).encode("utf-8")))
    try:
        _atomic_write_all(files)
    except OSError as exc:
        raise WorldError("cannot write DynaBARN worlds to %s: %s" % (folder, exc)) from None
    return [p for p, _ in files]


# ----------------------------------------------------------------------------------------------------------
# Generating worlds like the 60


@dataclass(frozen=True)
class DynaBarnGeneratorConfig:
    """How :func:`generate_dynabarn_world` draws a world; the defaults are the 60's ranges.

    Attributes:
        obstacles: fewest and most moving cylinders (uniform; the 60: 5..24).
        speed: slowest and fastest straight-line speed between key frames, m/s (the 60: 0.49..1.95).
        speed_spread: each segment's speed is the obstacle's speed times ``1 + U(-spread, spread)``, clipped to
            ``speed`` (the 60 vary by about 6 % within an obstacle).
        turns: fewest and most turning points inside the field between the two ends of a path.
        step: m, the longest segment between key frames along a straight leg (the 60: median 3.4 m); raised
            for a path that would otherwise need more than ``keyframes[1]`` key frames.
        keyframes: fewest and most key frames of an obstacle (the 60: 3..16).
        closed_fraction: share of the paths that come back to their start (a closed spline, smooth at the wrap).
        margin: m, how far inside the field's edge the turning points stay.
        radius: m, the cylinders' radius.
    """

    obstacles: Tuple[int, int] = OBSTACLE_COUNT_RANGE
    speed: Tuple[float, float] = SEGMENT_SPEED_RANGE
    speed_spread: float = 0.1
    turns: Tuple[int, int] = (0, 3)
    step: float = 3.5
    keyframes: Tuple[int, int] = KEYFRAME_COUNT_RANGE
    closed_fraction: float = CLOSED_FRACTION
    margin: float = 1.0
    radius: float = OBSTACLE_RADIUS

    def check(self) -> None:
        lo, hi = self.obstacles
        if not (0 <= lo <= hi):
            raise WorldError("DynaBarnGeneratorConfig.obstacles=%r must be 0 <= fewest <= most" % (self.obstacles,))
        if not (0 < self.speed[0] <= self.speed[1] and math.isfinite(self.speed[1])):
            raise WorldError("DynaBarnGeneratorConfig.speed=%r must be 0 < slowest <= fastest" % (self.speed,))
        if not (0 <= self.speed_spread < 1):
            raise WorldError("DynaBarnGeneratorConfig.speed_spread=%r must be in [0, 1)" % (self.speed_spread,))
        if not (0 <= self.turns[0] <= self.turns[1]):
            raise WorldError("DynaBarnGeneratorConfig.turns=%r must be 0 <= fewest <= most" % (self.turns,))
        if not (self.step > 0 and math.isfinite(self.step)):
            raise WorldError("DynaBarnGeneratorConfig.step=%r must be a positive length" % (self.step,))
        if not (3 <= self.keyframes[0] <= self.keyframes[1]) or self.keyframes[1] < 2 + self.turns[1]:
            raise WorldError("DynaBarnGeneratorConfig.keyframes=%r must be 3 <= fewest <= most, most >= turns + 2"
                             % (self.keyframes,))
        if not (0 <= self.closed_fraction <= 1):
            raise WorldError("DynaBarnGeneratorConfig.closed_fraction=%r must be in [0, 1]" % (self.closed_fraction,))
        if not (0 <= self.margin < HALF_FIELD):
            raise WorldError("DynaBarnGeneratorConfig.margin=%r must be in [0, 10) m" % (self.margin,))
        if not (self.radius > 0 and math.isfinite(self.radius)):
            raise WorldError("DynaBarnGeneratorConfig.radius=%r must be positive" % (self.radius,))


def _edge_point(rng: np.random.Generator, side: int) -> np.ndarray:
    u = rng.uniform(-HALF_FIELD, HALF_FIELD)
    return np.array([(HALF_FIELD, u), (-HALF_FIELD, u), (u, HALF_FIELD), (u, -HALF_FIELD)][side], dtype=np.float64)


def _draw_path(rng: np.random.Generator, cfg: DynaBarnGeneratorConfig) -> np.ndarray:
    """Corner points of one obstacle's path: from an edge of the field, through turning points, to another edge
    (or back to the start)."""
    inner = HALF_FIELD - cfg.margin
    closed = bool(rng.random() < cfg.closed_fraction)
    lo = max(cfg.turns[0], 2) if closed else cfg.turns[0]
    hi = max(cfg.turns[1], lo)
    for _ in range(100):
        side = int(rng.integers(4))
        start = _edge_point(rng, side)
        turns = [rng.uniform(-inner, inner, size=2) for _ in range(int(rng.integers(lo, hi + 1)))]
        end = start.copy() if closed else _edge_point(rng, int((side + rng.integers(1, 4)) % 4))
        pts = np.array([start] + turns + [end])
        if np.all(np.hypot(*np.diff(pts, axis=0).T) > 1.0):
            return pts
    raise WorldError("could not draw a path with legs longer than 1 m")  # pragma: no cover


def _obstacle(rng: np.random.Generator, cfg: DynaBarnGeneratorConfig, name: str) -> MovingObstacle:
    corners = _draw_path(rng, cfg)
    legs = np.hypot(*np.diff(corners, axis=0).T)
    step = cfg.step
    while 1 + int(sum(max(1, math.ceil(d / step)) for d in legs)) > cfg.keyframes[1]:
        step *= 1.25
    pts = [corners[0]]
    for a, b, d in zip(corners[:-1], corners[1:], legs):
        n = max(1, math.ceil(d / step))
        pts.extend(a + (b - a) * (i / n) for i in range(1, n))
        pts.append(b.copy())  # the corner itself: a closed path ends exactly where it starts
    while len(pts) < cfg.keyframes[0]:  # split the longest segment
        seg = np.hypot(*np.diff(np.array(pts), axis=0).T)
        i = int(np.argmax(seg))
        pts.insert(i + 1, 0.5 * (pts[i] + pts[i + 1]))
    p = np.array(pts)
    seg = np.hypot(*np.diff(p, axis=0).T)
    vlo, vhi = cfg.speed
    v = rng.uniform(vlo, vhi)
    speeds = np.clip(v * (1.0 + rng.uniform(-cfg.speed_spread, cfg.speed_spread, size=seg.size)), vlo, vhi)
    t = np.concatenate([[0.0], np.cumsum(seg / speeds)])
    return MovingObstacle(radius=cfg.radius, keyframes=np.column_stack([t, p]), loop_s=float(t[-1]), name=name)


def generate_dynabarn_world(seed: int, index: int = DYNABARN_FIRST_INDEX,
                            config: Optional[DynaBarnGeneratorConfig] = None) -> DynaBarnWorld:
    """A DynaBARN-like world drawn from ``(seed, index)``: the standard walls and moving cylinders on smooth
    looping paths across the field (:class:`DynaBarnGeneratorConfig`); the same arguments give the same world.
    """
    cfg = config or DynaBarnGeneratorConfig()
    cfg.check()
    index = int(index)
    if index < DYNABARN_FIRST_INDEX:
        raise WorldError("a DynaBARN world index is 300 + k, got %d" % index)
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, index])
    count = int(rng.integers(cfg.obstacles[0], cfg.obstacles[1] + 1))
    moving = tuple(_obstacle(rng, cfg, "easylibobs_%d" % j) for j in range(count))
    return DynaBarnWorld(cylinders=np.zeros((0, 2)), walls=standard_walls(), index=index,
                         name="world_%d" % index, moving=moving)


def generate_dynabarn_worlds(count: int, seed: int = 0, first_index: int = DYNABARN_FIRST_INDEX,
                             config: Optional[DynaBarnGeneratorConfig] = None) -> List[DynaBarnWorld]:
    """``count`` worlds with indices ``first_index, first_index + 1, ...`` (:func:`generate_dynabarn_world`)."""
    return [generate_dynabarn_world(seed, first_index + i, config) for i in range(int(count))]


# ----------------------------------------------------------------------------------------------------------
# The harness's world-file text (the same in all 60 worlds but for the cylinders; the wall models keep their
# two XML defects, which Gazebo's parser accepts)

_SDF_HEADER = """<?xml version="1.0" ?>
<sdf version="1.6">
   <world name="default">
      <include>
         <uri>model://ground_plane</uri>
      </include>
      <include>
         <uri>model://sun</uri>
      </include>

"""

_SDF_OBSTACLE = """    <model name='{name}'>
      <static>1</static>
      <pose frame=''>-0.225000 0.075000 0.000000 0.000000 0.000000 0.000000</pose>
      <link name='link'>
        <inertial>
          <mass>1</mass>
          <inertia>
            <ixx>0.145833</ixx>
            <ixy>0</ixy>
            <ixz>0</ixz>
            <iyy>0.145833</iyy>
            <iyz>0</iyz>
            <izz>0.125</izz>
          </inertia>
        </inertial>
        <collision name='collision'>
           <geometry>
            <cylinder>
                <radius>{radius:.4f}</radius>
                 <length> 1 </length>
            </cylinder>
          </geometry>
           <surface>
            <contact>
              <ode/>
            </contact>
            <bounce/>
            <friction>
              <torsional>
                <ode/>
              </torsional>
              <ode/>
            </friction>
          </surface>
        </collision>
        <visual name='visual'>
           <geometry>
            <cylinder>
                <radius>{radius:.4f}</radius>
                 <length> 1 </length>
            </cylinder>
          </geometry>
          <material>
            <script>
              <name>Gazebo/Red</name>
              <uri>file://media/materials/scripts/gazebo.material</uri>
            </script>
          </material>
        </visual>
        <self_collide>0</self_collide>
        <kinematic>0</kinematic>
        <gravity>1</gravity>
      </link>
      <plugin name='{name}' filename='{name}.so'/>
    </model>

"""

_SDF_WALLS = """      <model name="back_wall">
      <static>1</static>\\   <pose frame=>-10 0 .5 0 0 0</pose>        <link name="box_link">


\t<collision name='collision'>
            <geometry>
              <box>
                <size>.5 20 1</size>
              </box>
            </geometry>
           <surface>
            <contact>
              <ode/>
            </contact>
            <bounce/>
            <friction>
              <torsional>
                <ode/>
              </torsional>
              <ode/>
            </friction>
          </surface>
        </collision>


          <visual name="visual">
            <geometry>
              <box>
                <size>.5 20 1</size>
              </box>
            </geometry>
          <material>
                 <script>
                     <name>Gazebo/Blue</name>
                         <uri>file://media/materials/scripts/gazebo.material</uri>
                         </script>
                     </material>
          </visual>
        </link>
      </model>
      <model name="top_wall">
      <static>1</static>
       <pose frame=>0 10 .5 0 0 0</pose>        <link name="box_link">

\t<collision name='collision'>
           <geometry>
              <box>
                <size>20 .5 1</size>
              </box>
            </geometry>
           <surface>
            <contact>
              <ode/>
            </contact>
            <bounce/>
            <friction>
              <torsional>
                <ode/>
              </torsional>
              <ode/>
            </friction>
          </surface>
        </collision>
          <visual name="visual">
            <geometry>
              <box>
                <size>20 .5 1</size>
              </box>
            </geometry>
          <material>
                 <script>
                     <name>Gazebo/Blue</name>
                         <uri>file://media/materials/scripts/gazebo.material</uri>
                         </script>
                     </material>
          </visual>
        </link>
      </model>
      <model name="bottom_wall">
      <static>1</static>
       <pose frame=>0 -10 .5 0 0 0</pose>        <link name="box_link">
\t<collision name='collision'>
            <geometry>
              <box>
                <size>20 .5 1</size>
              </box>
            </geometry>
           <surface>
            <contact>
              <ode/>
            </contact>
            <bounce/>
            <friction>
              <torsional>
                <ode/>
              </torsional>
              <ode/>
            </friction>
          </surface>
        </collision>
          <visual name="visual">
            <geometry>
              <box>
                <size>20 .5 1</size>
              </box>
            </geometry>
          <material>
                 <script>
                     <name>Gazebo/Blue</name>
                         <uri>file://media/materials/scripts/gazebo.material</uri>
                         </script>
                     </material>
          </visual>
        </link>
      </model>
   </world>
</sdf>
"""

"""BARN worlds: read the Gazebo ``.world`` files and ``path_N.npy`` references, generate new ones, pick splits.

A BARN world is a 30×30 grid of 0.15 m cells, each filled cell a cylinder of radius 0.075 m, plus 96 wall
cylinders forming a U-shaped pen around the start. Everything here is in the BARN *world* frame (the Gazebo
frame of the ``.world`` file); the robot spawns at :data:`BARN_START_WORLD` and drives 10 m to
:data:`BARN_GOAL_WORLD`.

Two folder layouts are read (and :func:`write_world` writes the first):

- ``DIR/world_files/world_N.world[.gz]`` + ``DIR/path_files/path_N.npy`` (the layout of ``shared/barn``);
- ``DIR/world_N.world[.gz]`` + ``DIR/path_files/path_N.npy`` (the harness's ``jackal_helper/worlds/BARN``).

Generated worlds follow the BARN method (random fill, cellular-automaton smoothing, C-space reachability, A*
reference path) and are written byte-compatible with the original generator's SDF, so Gazebo and this package
read them alike.
"""

from __future__ import annotations

import gzip
import heapq
import logging
import math
import os
import re
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from typing import Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np

__all__ = [
    "BARN_GOAL_WORLD",
    "BARN_START_WORLD",
    "CELL",
    "GRID",
    "RADIUS",
    "GeneratorConfig",
    "World",
    "WorldError",
    "cell_centres",
    "field_cells_with_cylinders",
    "find_world_indices",
    "generate_world",
    "generate_worlds",
    "grid_from_cylinders",
    "iter_worlds",
    "load_path",
    "load_world",
    "optimal_path_length",
    "parse_sdf_cylinders",
    "split_indices",
    "wall_cylinders",
    "world_to_sdf",
    "write_world",
]

log = logging.getLogger(__name__)

BARN_START_WORLD = (-2.25, 3.0, 1.57)
"""Spawn pose ``(x, y, yaw)`` of the BARN harness (``run.py``), world frame."""
BARN_GOAL_WORLD = (-2.25, 13.0)
"""Goal ``(x, y)`` of the BARN harness: 10 m straight ahead of the spawn, world frame."""
GRID = 30  # cells per side
CELL = 0.15  # m, cell size
RADIUS = 0.075  # m, cylinder radius
FIELD_X0 = -4.425  # m, x of cell row 0 centre
FIELD_Y0 = 5.175  # m, y of cell column 0 centre
SUCCESS_SPEED = 2.0  # m/s, the harness's "optimal" speed for T*

PathLike = Union[str, "os.PathLike[str]"]


class WorldError(ValueError):
    """A world or path file is missing or malformed, an index is unknown, or a split cannot be parsed."""


# ----------------------------------------------------------------------------------------------------------
# The world value


@dataclass(frozen=True, eq=False)
class World:
    """A static BARN world in the world frame.

    Attributes:
        cylinders: ``(n, 2)`` float64 cylinder centres, m (walls of the pen included).
        radius: cylinder radius, m (0.075 in BARN).
        walls: ``(m, 4)`` float64 wall segments ``x0, y0, x1, y1``, m (BARN worlds have none).
        grid: ``(30, 30)`` uint8 occupancy of the obstacle field (1 = filled), or ``None`` when unknown.
        path_cells: ``(k, 2)`` int64 reference path ``(row, col)`` cells (``path_N.npy``), or ``None``.
        index: the BARN world index ``N``, or ``None`` for an unnumbered world.
        name: a human-readable name (``world_N`` or ``generated_seedS``).
    """

    cylinders: np.ndarray
    radius: float = RADIUS
    walls: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    grid: Optional[np.ndarray] = None
    path_cells: Optional[np.ndarray] = None
    index: Optional[int] = None
    name: str = "world"

    def __post_init__(self) -> None:
        cyl = np.ascontiguousarray(np.asarray(self.cylinders, dtype=np.float64).reshape(-1, 2))
        walls = np.ascontiguousarray(np.asarray(self.walls, dtype=np.float64).reshape(-1, 4))
        if not np.all(np.isfinite(cyl)) or not np.all(np.isfinite(walls)):
            raise WorldError("%s: cylinder centres and walls must be finite" % self.name)
        if not (self.radius > 0 and math.isfinite(self.radius)):
            raise WorldError("%s: cylinder radius %r must be positive" % (self.name, self.radius))
        object.__setattr__(self, "cylinders", cyl)
        object.__setattr__(self, "walls", walls)
        if self.grid is not None:
            g = np.asarray(self.grid, dtype=np.uint8)
            if g.shape != (GRID, GRID):
                raise WorldError("%s: grid has shape %s, expected (30, 30)" % (self.name, g.shape))
            object.__setattr__(self, "grid", g)
        if self.path_cells is not None:
            object.__setattr__(self, "path_cells", _check_path_cells(self.path_cells, self.name))

    def optimal_path_length(self) -> float:
        """Reference path length in metres, exactly as the BARN harness (``run.py``) computes it."""
        if self.path_cells is None:
            raise WorldError("%s has no reference path (path_N.npy) to measure" % self.name)
        return optimal_path_length(self.path_cells)

    def optimal_time(self) -> float:
        """T* = reference path length / 2 m/s, s (the harness's ``optimal_time``)."""
        return self.optimal_path_length() / SUCCESS_SPEED

    def path_points(self) -> np.ndarray:
        """Reference path ``(k + 2, 2)`` through the true cell centres with start and goal, world frame, m.

        (The harness's length formula uses centres offset by (-0.15, -0.10) m; this is the path as drawn.)
        """
        if self.path_cells is None:
            return np.zeros((0, 2))
        pts = cell_centres(self.path_cells)
        return np.vstack([np.array(BARN_START_WORLD[:2]), pts, np.array(BARN_GOAL_WORLD)])

    @property
    def field_cylinders(self) -> np.ndarray:
        """Cylinders ``(n, 2)`` that are not part of the 96-cylinder pen."""
        return self.cylinders[self.cylinders[:, 1] > FIELD_Y0 - CELL / 2]


def cell_centres(cells: np.ndarray) -> np.ndarray:
    """World-frame centres ``(n, 2)`` of grid cells ``(n, 2)`` given as ``(row, col)``."""
    c = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
    return np.stack([FIELD_X0 + CELL * c[:, 0], FIELD_Y0 + CELL * c[:, 1]], axis=1)


def optimal_path_length(path_cells: np.ndarray) -> float:
    """Length of the harness's polyline start → ``path_cells`` → goal, m.

    The harness maps cell ``(r, c)`` to ``x = 0.15 r - 0.075 - 4.5``, ``y = 0.15 c + 0.075 + 5`` and prepends
    ``(-2.25, 3)``, appends ``(-2.25, 13)``.
    """
    cells = np.asarray(path_cells, dtype=np.float64).reshape(-1, 2)
    xs = cells[:, 0] * 0.15 - 0.075 - 4.5
    ys = cells[:, 1] * 0.15 + 0.075 + 5
    pts = np.vstack([np.array(BARN_START_WORLD[:2]), np.stack([xs, ys], axis=1), np.array(BARN_GOAL_WORLD)])
    return float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))


def _check_path_cells(cells: np.ndarray, where: str) -> np.ndarray:
    p = np.asarray(cells)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] == 0:
        raise WorldError("%s: reference path has shape %s, expected (n, 2) of (row, col)" % (where, p.shape))
    if not np.issubdtype(p.dtype, np.integer):
        if not np.issubdtype(p.dtype, np.floating) or not np.all(np.isfinite(p)) or np.any(p != np.round(p)):
            raise WorldError("%s: reference path must hold integer (row, col) cells, got dtype %s" % (where, p.dtype))
    p = p.astype(np.int64)
    bad = np.nonzero(np.any((p < 0) | (p >= GRID), axis=1))[0]
    if bad.size:
        raise WorldError(
            "%s: reference path cell %d = %s lies outside the 30x30 grid" % (where, int(bad[0]), p[bad[0]].tolist())
        )
    return p


def wall_cylinders() -> np.ndarray:
    """The 96 pen cylinders ``(96, 2)`` in the original file order (back wall, then both side walls by y)."""
    pts: List[Tuple[float, float]] = [(-0.075 - CELL * i, 0.075) for i in range(30)]
    for j in range(33):
        y = 0.225 + CELL * j
        pts.append((-0.075, y))
        pts.append((-4.425, y))
    return np.array(pts, dtype=np.float64)


# ----------------------------------------------------------------------------------------------------------
# Grid <-> cylinders


def _interior(grid: np.ndarray) -> np.ndarray:
    """Cells ``(30, 30) bool`` that are filled and whose 8 neighbours (inside the grid) are all filled."""
    g = np.asarray(grid, dtype=bool)
    out = g.copy()
    out[0, :] = out[-1, :] = out[:, 0] = out[:, -1] = False  # border cells have neighbours outside: kept
    pad = np.pad(g, 1, constant_values=False)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            out &= pad[1 + dr : 1 + dr + GRID, 1 + dc : 1 + dc + GRID]
    return out


def field_cells_with_cylinders(grid: np.ndarray) -> np.ndarray:
    """Cells ``(n, 2)`` (row-major order) that get a cylinder: filled and not interior."""
    g = np.asarray(grid, dtype=bool) & ~_interior(grid)
    return np.argwhere(g).astype(np.int64)


def grid_from_cylinders(cylinders: np.ndarray, radius: float = RADIUS) -> np.ndarray:
    """Rebuilds the ``(30, 30)`` occupancy grid from field cylinder centres.

    Each field cylinder marks its cell. The writer drops filled cells whose 8 neighbours are all filled, so
    every 8-connected cylinder-free pocket that touches no border is filled too, unless filling it would make a
    cylinder interior (which the writer would have dropped): then the pocket is really empty.
    """
    cyl = np.asarray(cylinders, dtype=np.float64).reshape(-1, 2)
    r = np.rint((cyl[:, 0] - FIELD_X0) / CELL).astype(np.int64)
    c = np.rint((cyl[:, 1] - FIELD_Y0) / CELL).astype(np.int64)
    ok = (r >= 0) & (r < GRID) & (c >= 0) & (c < GRID)
    ok &= np.hypot(cyl[:, 0] - (FIELD_X0 + CELL * r), cyl[:, 1] - (FIELD_Y0 + CELL * c)) < 1e-3
    grid = np.zeros((GRID, GRID), dtype=np.uint8)
    grid[r[ok], c[ok]] = 1
    has_cyl = grid.astype(bool)
    for pocket in _components(~has_cyl, eight=True):
        rows, cols = pocket[:, 0], pocket[:, 1]
        if rows.min() == 0 or cols.min() == 0 or rows.max() == GRID - 1 or cols.max() == GRID - 1:
            continue
        trial = grid.copy()
        trial[rows, cols] = 1
        if np.any(_interior(trial) & has_cyl):
            continue
        grid = trial
    return grid


def _components(mask: np.ndarray, eight: bool) -> List[np.ndarray]:
    """Connected components of a boolean ``(H, W)`` mask, each an ``(n, 2)`` array of cells."""
    h, w = mask.shape
    seen = np.zeros_like(mask, dtype=bool)
    steps = [(-1, 0), (1, 0), (0, -1), (0, 1)]
    if eight:
        steps += [(-1, -1), (-1, 1), (1, -1), (1, 1)]
    comps = []
    for r0, c0 in np.argwhere(mask):
        if seen[r0, c0]:
            continue
        stack = [(int(r0), int(c0))]
        seen[r0, c0] = True
        cells = []
        while stack:
            r, c = stack.pop()
            cells.append((r, c))
            for dr, dc in steps:
                rr, cc = r + dr, c + dc
                if 0 <= rr < h and 0 <= cc < w and mask[rr, cc] and not seen[rr, cc]:
                    seen[rr, cc] = True
                    stack.append((rr, cc))
        comps.append(np.array(cells, dtype=np.int64))
    return comps


# ----------------------------------------------------------------------------------------------------------
# Reading


def _world_file(folder: str, index: int) -> Optional[str]:
    for sub in ("world_files", ""):
        for ext in (".world", ".world.gz"):
            p = os.path.join(folder, sub, "world_%d%s" % (index, ext))
            if os.path.isfile(p):
                return p
    return None


def find_world_indices(folder: PathLike) -> List[int]:
    """Sorted indices ``N`` of every ``world_N.world[.gz]`` in either layout of ``folder``."""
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
                found.add(int(m.group(1)))
    return sorted(found)


def _read_text(path: str) -> str:
    try:
        if path.endswith(".gz"):
            with gzip.open(path, "rb") as f:
                data = f.read()
        else:
            with open(path, "rb") as f:
                data = f.read()
    except (OSError, EOFError) as exc:
        raise WorldError("%s: cannot read world file: %s" % (path, exc)) from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise WorldError("%s: world file is not UTF-8 text: %s" % (path, exc)) from None


def parse_sdf_cylinders(text: str, where: str = "<world>") -> Tuple[np.ndarray, float]:
    """Cylinder model centres ``(n, 2)`` and their common radius from an SDF world text.

    Only models that are direct children of ``<world>`` are read (the ``<state>`` block repeats the same poses);
    models without a cylinder collision (the ground plane) are skipped.

    Raises:
        WorldError: the text is not SDF XML, has no ``<world>``, a pose or radius is malformed, or the
            cylinders do not share one radius.
    """
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise WorldError("%s: malformed world file (XML error: %s)" % (where, exc)) from None
    world = root if root.tag == "world" else root.find("world")
    if world is None:
        raise WorldError("%s: no <world> element (is this a Gazebo SDF .world file?)" % where)
    centres: List[Tuple[float, float]] = []
    radii: List[float] = []
    for model in world.findall("model"):
        name = model.get("name", "?")
        cyl = model.find("link/collision/geometry/cylinder")
        if cyl is None:
            continue
        try:
            pose = [float(v) for v in (model.findtext("pose") or "0 0 0 0 0 0").split()]
            link_pose = [float(v) for v in (model.findtext("link/pose") or "0 0 0 0 0 0").split()]
            radius = float(cyl.findtext("radius") or "nan")
        except ValueError:
            raise WorldError("%s: model %r has a malformed <pose> or <radius>" % (where, name)) from None
        if len(pose) != 6 or len(link_pose) != 6 or not all(math.isfinite(v) for v in pose + link_pose):
            raise WorldError("%s: model %r: <pose> must be 6 finite numbers" % (where, name))
        if not (radius > 0 and math.isfinite(radius)):
            raise WorldError("%s: model %r: cylinder radius %r must be positive" % (where, name, radius))
        yaw = pose[5]
        lx, ly = link_pose[0], link_pose[1]
        centres.append(
            (pose[0] + math.cos(yaw) * lx - math.sin(yaw) * ly, pose[1] + math.sin(yaw) * lx + math.cos(yaw) * ly)
        )
        radii.append(radius)
    if not centres:
        return np.zeros((0, 2)), RADIUS
    r = np.array(radii)
    if np.ptp(r) > 1e-9:
        raise WorldError(
            "%s: cylinders have different radii (%g..%g m); one radius is supported" % (where, r.min(), r.max())
        )
    return np.array(centres, dtype=np.float64), float(r[0])


def load_path(path: str) -> np.ndarray:
    """Reads a ``path_N.npy`` reference path: ``(n, 2)`` int64 ``(row, col)`` cells inside the 30×30 grid."""
    if not os.path.isfile(path):
        raise WorldError("%s: reference path file is missing" % path)
    try:
        arr = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise WorldError("%s: malformed .npy reference path: %s" % (path, exc)) from None
    if not isinstance(arr, np.ndarray):
        raise WorldError("%s: expected one array, found an .npz archive" % path)
    return _check_path_cells(arr, path)


def load_world(folder: PathLike, index: int, require_path: bool = True) -> World:
    """Loads BARN world ``index`` from ``folder`` (either layout, plain or gzipped ``.world``).

    Args:
        folder: the world folder (``shared/barn`` or the harness's ``worlds/BARN``).
        index: world index ``N``.
        require_path: when True a missing ``path_files/path_N.npy`` is an error; otherwise the world has no
            reference path (and no optimal time).

    Returns:
        The world with its cylinders, the reconstructed grid and the reference path.

    Raises:
        WorldError: the folder or files are missing or malformed, or the index is unknown.
    """
    folder = os.fspath(folder)
    if not os.path.isdir(folder):
        raise WorldError("world folder %s does not exist" % folder)
    try:
        index = int(index)
    except (TypeError, ValueError):
        raise WorldError("world index %r is not an integer" % (index,)) from None
    wpath = _world_file(folder, index)
    if wpath is None:
        known = find_world_indices(folder)
        span = "%d..%d (%d worlds)" % (known[0], known[-1], len(known)) if known else "none"
        raise WorldError(
            "unknown world index %d: no world_files/world_%d.world[.gz] or world_%d.world[.gz] in %s (found: %s)"
            % (index, index, index, folder, span)
        )
    cylinders, radius = parse_sdf_cylinders(_read_text(wpath), wpath)
    if cylinders.shape[0] == 0:
        raise WorldError("%s: no cylinder models found" % wpath)
    ppath = os.path.join(folder, "path_files", "path_%d.npy" % index)
    cells = None
    if os.path.isfile(ppath) or require_path:
        cells = load_path(ppath)
    return World(
        cylinders=cylinders,
        radius=radius,
        grid=grid_from_cylinders(cylinders, radius),
        path_cells=cells,
        index=index,
        name="world_%d" % index,
    )


# ----------------------------------------------------------------------------------------------------------
# Writing (same bytes as the original BARN world writer)

_SDF_HEADER = """<sdf version='1.6'>
  <world name='default'>
    <light name='sun' type='directional'>
      <cast_shadows>1</cast_shadows>
      <pose frame=''>0 0 10 0 -0 0</pose>
      <diffuse>0.8 0.8 0.8 1</diffuse>
      <specular>0.1 0.1 0.1 1</specular>
      <attenuation>
        <range>1000</range>
        <constant>0.9</constant>
        <linear>0.01</linear>
        <quadratic>0.001</quadratic>
      </attenuation>
      <direction>-0.5 0.5 -1</direction>
    </light>
    <model name='ground_plane'>
      <static>1</static>
      <link name='link'>
        <collision name='collision'>
          <geometry>
            <plane>
              <normal>0 0 1</normal>
              <size>100 100</size>
            </plane>
          </geometry>
          <surface>
            <friction>
              <ode>
                <mu>100</mu>
                <mu2>50</mu2>
              </ode>
              <torsional>
                <ode/>
              </torsional>
            </friction>
            <contact>
              <ode/>
            </contact>
            <bounce/>
          </surface>
          <max_contacts>10</max_contacts>
        </collision>
        <visual name='visual'>
          <cast_shadows>0</cast_shadows>
          <geometry>
            <plane>
              <normal>0 0 1</normal>
              <size>100 100</size>
            </plane>
          </geometry>
          <material>
            <script>
              <uri>file://media/materials/scripts/gazebo.material</uri>
              <name>Gazebo/Grey</name>
            </script>
          </material>
        </visual>
        <self_collide>0</self_collide>
        <kinematic>0</kinematic>
        <gravity>1</gravity>
      </link>
    </model>
    <gravity>0 0 -9.8</gravity>
    <magnetic_field>6e-06 2.3e-05 -4.2e-05</magnetic_field>
    <atmosphere type='adiabatic'/>
    <physics name='default_physics' default='0' type='ode'>
      <max_step_size>0.001</max_step_size>
      <real_time_factor>1</real_time_factor>
      <real_time_update_rate>1000</real_time_update_rate>
    </physics>
    <scene>
      <ambient>0.4 0.4 0.4 1</ambient>
      <background>0.7 0.7 0.7 1</background>
      <shadows>1</shadows>
    </scene>
    <spherical_coordinates>
      <surface_model>EARTH_WGS84</surface_model>
      <latitude_deg>0</latitude_deg>
      <longitude_deg>0</longitude_deg>
      <elevation>0</elevation>
      <heading_deg>0</heading_deg>
    </spherical_coordinates>"""

_MODEL = """    <model name='unit_cylinder_{k}'>
      <static>1</static>
      <pose frame=''>{pose}</pose>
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
              <radius>{radius:f}</radius>
              <length>1</length>
            </cylinder>
          </geometry>
          <max_contacts>10</max_contacts>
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
              <radius>{radius:f}</radius>
              <length>1</length>
            </cylinder>
          </geometry>
{tab}  <material>
              <ambient>{colour} 1</ambient>
{tab}      <diffuse>{colour} 1</diffuse>
          </material>
          <material>
            <script>
              <name>Gazebo/Grey</name>
              <uri>file://media/materials/scripts/gazebo.material</uri>
            </script>
          </material>
        </visual>
        <self_collide>0</self_collide>
        <kinematic>0</kinematic>
        <gravity>1</gravity>
      </link>
    </model>
"""

_STATE_HEAD = """<state world_name='default'>
      <sim_time>00 000000000</sim_time>
      <real_time>00 000000000</real_time>
      <wall_time>1591479841 622585835</wall_time>
      <iterations>46817</iterations>
      <model name='ground_plane'>
        <pose frame=''>0 0 0 0 -0 0</pose>
        <scale>1 1 1</scale>
        <link name='link'>
          <pose frame=''>0 0 0 0 -0 0</pose>
          <velocity>0 0 0 0 -0 0</velocity>
          <acceleration>0 0 0 0 -0 0</acceleration>
          <wrench>0 0 0 0 -0 0</wrench>
        </link>
      </model>"""

_STATE_MODEL = """      <model name='unit_cylinder_{k}'>
        <pose frame=''>{pose}</pose>
        <scale>1 1 1</scale>
        <link name='link'>
          <pose frame=''>{pose}</pose>
          <velocity>0 0 0 0 -0 0</velocity>
          <acceleration>0 0 -9.8 0 -0 0</acceleration>
          <wrench>0 0 -9.8 0 -0 0</wrench>
        </link>
      </model>
"""

_FOOTER = """      <light name='sun'>
        <pose frame=''>0 0 10 0 -0 0</pose>
      </light>
    </state>
    <gui fullscreen='0'>
      <camera name='user_camera'>
        <pose frame=''>5 -5 2 0 0.275643 2.35619</pose>
        <view_controller>orbit</view_controller>
        <projection_type>perspective</projection_type>
      </camera>
    </gui>
  </world>
</sdf>"""

_BLUE = "0.152000 0.379000 0.720000"  # pen walls and the corridor rows 0 / 29
_RED = "0.648000 0.192000 0.192000"  # obstacles inside the field


def world_to_sdf(grid: np.ndarray, radius: float = RADIUS) -> str:
    """The Gazebo SDF text of a BARN world with field ``grid`` ``(30, 30)``.

    96 pen cylinders, then one cylinder per filled field cell (row-major) except cells whose 8 neighbours are
    all filled; the same text the original BARN world writer produces for that grid.
    """
    g = np.asarray(grid)
    if g.shape != (GRID, GRID):
        raise WorldError("grid has shape %s, expected (30, 30)" % (g.shape,))
    items: List[Tuple[float, float, str]] = [(x, y, _BLUE) for x, y in wall_cylinders()]
    for r, c in field_cells_with_cylinders(g):
        x, y = FIELD_X0 + CELL * r, FIELD_Y0 + CELL * c
        items.append((x, y, _BLUE if r in (0, GRID - 1) else _RED))
    poses = ["%f %f %f %f %f %f" % (x, y, 0.0, 0.0, 0.0, 0.0) for x, y, _ in items]
    parts = [_SDF_HEADER]
    for k, ((_, _, colour), pose) in enumerate(zip(items, poses)):
        parts.append(_MODEL.format(k=k, pose=pose, radius=radius, colour=colour, tab="\t"))
    parts.append(_STATE_HEAD)
    for k, pose in enumerate(poses):
        parts.append(_STATE_MODEL.format(k=k, pose=pose))
    parts.append(_FOOTER)
    return "".join(parts)


def _write_temp(path: str, data: bytes) -> str:
    """Writes ``data`` to a hidden temporary file beside ``path`` and returns its name."""
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=os.path.dirname(path))
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        os.unlink(tmp)
        raise
    return tmp


def _atomic_write_all(files: List[Tuple[str, bytes]]) -> None:
    """Writes several files so that either all of them are replaced or none is.

    Every file is first written to a temporary file beside its target; then the temporaries are renamed over
    the targets. If a rename fails, the targets renamed so far are restored from their previous content.
    """
    temps: List[Tuple[str, str]] = []
    done: List[Tuple[str, Optional[bytes]]] = []
    try:
        for path, data in files:
            temps.append((_write_temp(path, data), path))
        for tmp, path in temps:
            old = None
            if os.path.isfile(path):
                with open(path, "rb") as f:
                    old = f.read()
            os.replace(tmp, path)
            done.append((path, old))
    except BaseException:
        for tmp, _ in temps:
            if os.path.exists(tmp):
                os.unlink(tmp)
        for path, old in done:  # roll back what was already replaced
            try:
                if old is None:
                    os.unlink(path)
                else:
                    with open(path, "wb") as f:
                        f.write(old)
            except OSError:  # pragma: no cover - best effort
                log.error("could not roll back %s", path)
        raise


def _npy_bytes(arr: np.ndarray) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=False)
    return buf.getvalue()


def write_world(world: World, folder: PathLike, index: int, gz: bool = False) -> Tuple[str, str]:
    """Writes ``world`` as ``folder/world_files/world_N.world[.gz]`` and ``folder/path_files/path_N.npy``.

    Both files are written atomically together (temporary files, then renames, rolled back on error): an error
    leaves neither a partial file nor a world without its path.

    Args:
        world: a world with a ``grid`` and ``path_cells`` (generated, or loaded from BARN).
        folder: output folder (created when missing).
        index: ``N``.
        gz: write ``world_N.world.gz`` (gzip) instead of plain text.

    Returns:
        ``(world_path, path_path)``.
    """
    if world.grid is None or world.path_cells is None:
        raise WorldError("%s: only a world with a grid and a reference path can be written" % world.name)
    folder = os.fspath(folder)
    text = world_to_sdf(world.grid, world.radius).encode("utf-8")
    cells = _check_path_cells(world.path_cells, world.name)
    wdir, pdir = os.path.join(folder, "world_files"), os.path.join(folder, "path_files")
    try:
        os.makedirs(wdir, exist_ok=True)
        os.makedirs(pdir, exist_ok=True)
    except OSError as exc:
        raise WorldError("cannot create output folder %s: %s" % (folder, exc)) from None
    wpath = os.path.join(wdir, "world_%d.world%s" % (index, ".gz" if gz else ""))
    ppath = os.path.join(pdir, "path_%d.npy" % index)
    data = gzip.compress(text, compresslevel=9, mtime=0) if gz else text
    other = wpath[:-3] if gz else wpath + ".gz"  # never leave two versions of the same world
    try:
        _atomic_write_all([(ppath, _npy_bytes(cells)), (wpath, data)])
        if os.path.exists(other):
            os.unlink(other)
    except OSError as exc:
        raise WorldError("cannot write world %d to %s: %s" % (index, folder, exc)) from None
    return wpath, ppath


# ----------------------------------------------------------------------------------------------------------
# Generation (the BARN cellular-automaton method)


@dataclass(frozen=True)
class GeneratorConfig:
    """Parameters of the BARN world generator (defaults: the BARN dataset's ranges)."""

    fill_min: float = 0.15  # initial random fill fraction of rows 1..28, lower bound
    fill_max: float = 0.30  # upper bound
    smooth_min: int = 2  # cellular-automaton iterations, lower bound
    smooth_max: int = 4  # upper bound (inclusive)
    inflation: int = 2  # C-space: cells within this Chebyshev distance of an obstacle are blocked (5x5)
    near_penalty: float = 5.0  # A* cost penalty / clearance for cells within ``near_radius`` of the C-space
    near_radius: float = 2.0  # cells (the move_base inflation radius 0.3 m)
    max_tries: int = 2000  # redraw the random fill at most this many times when no path exists

    def check(self) -> None:
        if not (0.0 <= self.fill_min <= self.fill_max < 1.0):
            raise WorldError("fill range [%g, %g] must satisfy 0 <= min <= max < 1" % (self.fill_min, self.fill_max))
        if not (0 <= self.smooth_min <= self.smooth_max):
            raise WorldError("smoothing range [%d, %d] is invalid" % (self.smooth_min, self.smooth_max))
        if self.inflation < 0 or self.max_tries < 1 or self.near_penalty < 0:
            raise WorldError("inflation >= 0, near_penalty >= 0 and max_tries >= 1 are required")


def _smooth(grid: np.ndarray) -> np.ndarray:
    """One cellular-automaton step of the BARN generator.

    A cell with at least 5 filled neighbours (of 8) fills, one with at most 1 empties, the others keep their
    state. Outside the grid, the rows beyond 0 and 29 count as filled (the corridor walls continue), the columns
    beyond 0 and 29 as empty (the field is open towards the start and the goal).
    """
    pad = np.zeros((GRID + 2, GRID + 2), dtype=np.int32)
    pad[1:-1, 1:-1] = grid
    pad[0, :] = pad[-1, :] = 1  # beyond the corridor walls (corners included): filled; beyond the ends: empty
    count = sum(
        pad[1 + dr : 1 + dr + GRID, 1 + dc : 1 + dc + GRID] for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc
    )
    out = grid.copy()
    out[count >= 5] = 1
    out[count <= 1] = 0
    out[0, :] = out[-1, :] = 1
    return out


def _flood_from_first_column(free: np.ndarray) -> np.ndarray:
    """Cells ``(30, 30) bool`` of ``free`` 4-connected to a free cell of column 0."""
    m = np.zeros_like(free)
    m[:, 0] = free[:, 0]
    while True:
        n = m.copy()
        n[1:, :] |= m[:-1, :]
        n[:-1, :] |= m[1:, :]
        n[:, 1:] |= m[:, :-1]
        n[:, :-1] |= m[:, 1:]
        n &= free
        if np.array_equal(n, m):
            return m
        m = n


def _clearance(blocked: np.ndarray) -> np.ndarray:
    """Euclidean distance ``(30, 30)`` in cells from each cell to the nearest blocked cell (inf when none)."""
    pts = np.argwhere(blocked)
    if pts.shape[0] == 0:
        return np.full((GRID, GRID), np.inf)
    rr, cc = np.mgrid[0:GRID, 0:GRID]
    d = np.hypot(rr[..., None] - pts[:, 0], cc[..., None] - pts[:, 1])
    return d.min(axis=2)


def _dilate(grid: np.ndarray, k: int) -> np.ndarray:
    pad = np.pad(grid.astype(bool), k, constant_values=False)
    out = np.zeros((GRID, GRID), dtype=bool)
    for dr in range(-k, k + 1):
        for dc in range(-k, k + 1):
            out |= pad[k + dr : k + dr + GRID, k + dc : k + dc + GRID]
    return out


def _astar(
    free: np.ndarray, start: Tuple[int, int], goal_col: int, cost: np.ndarray
) -> Optional[List[Tuple[int, int]]]:
    """8-connected A* over ``free`` cells from ``start`` to any cell of column ``goal_col``."""
    h = lambda r, c: abs(goal_col - c)  # noqa: E731  (admissible: one column per step at least)
    dist = {start: 0.0}
    parent = {start: start}
    heap = [(h(*start), 0.0, start)]
    steps = [(dr, dc, math.hypot(dr, dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]
    while heap:
        _, d, cur = heapq.heappop(heap)
        if d > dist[cur]:
            continue
        if cur[1] == goal_col:
            out = [cur]
            while parent[out[-1]] != out[-1]:
                out.append(parent[out[-1]])
            return out[::-1]
        r, c = cur
        for dr, dc, step in steps:
            rr, cc = r + dr, c + dc
            if not (0 <= rr < GRID and 0 <= cc < GRID) or not free[rr, cc]:
                continue
            if dr and dc and not (free[r + dr, c] and free[r, c + dc]):
                continue  # no corner cutting through the C-space boundary
            nd = d + step + cost[rr, cc]
            if nd < dist.get((rr, cc), math.inf):
                dist[(rr, cc)] = nd
                parent[(rr, cc)] = cur
                heapq.heappush(heap, (nd + h(rr, cc), nd, (rr, cc)))
    return None


def _generate_once(
    rng: np.random.Generator, cfg: GeneratorConfig, fill: float, smooth: int
) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    grid = np.zeros((GRID, GRID), dtype=np.uint8)
    grid[1:-1, :] = (rng.random((GRID - 2, GRID)) < fill).astype(np.uint8)
    grid[0, :] = grid[-1, :] = 1
    for _ in range(smooth):
        grid = _smooth(grid)
    free = ~_dilate(grid, cfg.inflation)
    if not np.all(free.any(axis=0)):  # a column fully blocked in C-space: no way through (cheap test)
        return None
    if not _flood_from_first_column(free)[:, -1].any():
        return None
    # As BARN: start and end lie in the largest C-space region touching column 0 / column 29 (4-connected);
    # the two must be the same region.
    comps = _components(free, eight=False)
    left = max((c for c in comps if np.any(c[:, 1] == 0)), key=len)
    right = max((c for c in comps if np.any(c[:, 1] == GRID - 1)), key=len)
    if left is not right:
        return None
    start = (int(rng.choice(left[left[:, 1] == 0][:, 0])), 0)
    end = (int(rng.choice(left[left[:, 1] == GRID - 1][:, 0])), GRID - 1)
    clear = _clearance(~free)
    with np.errstate(divide="ignore"):
        cost = np.where(clear <= cfg.near_radius, cfg.near_penalty / np.maximum(clear, 1e-9), 0.0)
    free_goal = free.copy()
    free_goal[:, -1] = False
    free_goal[end[0], -1] = True
    path = _astar(free_goal, start, GRID - 1, cost)
    if path is None:
        return None
    cells = np.array([path[0]] + path, dtype=np.int64)  # BARN paths repeat their first cell
    return grid, cells


PARAM_DRAWS = 4  # parameter draws of generate_world before it gives up


def generate_world(seed: int, config: Optional[GeneratorConfig] = None, index: Optional[int] = None) -> World:
    """Generates a BARN-style world, deterministically from ``seed``.

    The BARN method: rows 0 and 29 filled, rows 1..28 filled at random with a fill fraction drawn from
    [0.15, 0.30], 2–4 cellular-automaton smoothing steps (drawn once per world), the C-space (obstacles
    dilated by a 5×5 kernel) must connect column 0 to column 29, and the reference path is A* on that C-space
    from a random reachable cell of column 0 to one of column 29 (the fill is redrawn otherwise).

    Args:
        seed: any non-negative integer; the same seed gives the same world.
        config: generator parameters.
        index: stored as ``World.index`` (the name becomes ``world_N``).
    """
    cfg = config or GeneratorConfig()
    cfg.check()
    try:
        rng = np.random.default_rng(int(seed))
    except (TypeError, ValueError) as exc:
        raise WorldError("world seed %r must be a non-negative integer (%s)" % (seed, exc)) from None
    # As BARN: the parameters are drawn first and kept; only the random fill is redrawn until a path exists
    # (BARN generated an equal number of *accepted* worlds per parameter set). A draw in the densest corner
    # (fill near 0.30 with 2 smoothing steps; about 1 seed in 100) may give none in max_tries fills: then the
    # parameters are drawn again, up to PARAM_DRAWS times (a seed that succeeds within its first max_tries
    # gives the same world as before this fallback existed).
    for tries in range(cfg.max_tries * PARAM_DRAWS):
        if tries % cfg.max_tries == 0:
            fill = float(rng.uniform(cfg.fill_min, cfg.fill_max))
            smooth = int(rng.integers(cfg.smooth_min, cfg.smooth_max + 1))
        out = _generate_once(rng, cfg, fill, smooth)
        if out is None:
            continue
        grid, cells = out
        cells_with_cyl = field_cells_with_cylinders(grid)
        cylinders = np.vstack([wall_cylinders(), cell_centres(cells_with_cyl)])
        return World(
            cylinders=cylinders,
            radius=RADIUS,
            grid=grid,
            path_cells=cells,
            index=index,
            name="world_%d" % index if index is not None else "generated_seed%d" % int(seed),
        )
    raise WorldError("seed %d: no traversable world in %d tries of each of %d parameter draws (config %s)"
                     % (seed, cfg.max_tries, PARAM_DRAWS, cfg))


def generate_worlds(folder: PathLike, count: int, seed: int = 0, start_index: int = 0, gz: bool = False) -> List[str]:
    """Generates ``count`` worlds into ``folder`` (``world_files/`` + ``path_files/`` layout).

    World ``start_index + i`` is :func:`generate_world` ``(seed + i)``. Every file is written atomically.

    Returns:
        The paths of the written ``.world`` files.
    """
    if count < 0:
        raise WorldError("count %d must be >= 0" % count)
    written = []
    for i in range(int(count)):
        w = generate_world(int(seed) + i, index=start_index + i)
        written.append(write_world(w, folder, start_index + i, gz=gz)[0])
        log.debug("wrote %s", written[-1])
    return written


# ----------------------------------------------------------------------------------------------------------
# Splits


def split_indices(split: Union[str, Sequence[int]], folder: Optional[PathLike] = None) -> List[int]:
    """World indices of a split.

    Args:
        split: ``"test50"`` (0, 6, …, 294: the harness's test set), ``"train"`` (the other 250), ``"all"``
            (0..299), an explicit list ``"3,5,7"``, a range ``"0-9"`` (inclusive), a mix ``"0-4,10"``, or a
            sequence of ints.
        folder: when given, the split is restricted to the worlds present there (``all`` = every world in the
            folder), and an explicitly named index that is missing is an error.

    Returns:
        Sorted unique indices.
    """
    present: Optional[List[int]] = find_world_indices(folder) if folder is not None else None
    named = False
    if isinstance(split, str):
        s = split.strip()
        if s == "test50":
            idx = [i for i in range(300) if i % 6 == 0]
        elif s == "train":
            idx = [i for i in range(300) if i % 6 != 0]
        elif s == "all":
            idx = list(present) if present is not None else list(range(300))
        else:
            idx = _parse_index_list(s)
            named = True
    else:
        try:
            idx = [int(i) for i in split]
        except (TypeError, ValueError):
            raise WorldError("split %r is not a list of world indices" % (split,)) from None
        named = True
    idx = sorted(set(idx))
    if present is not None:
        have = set(present)
        if named:
            missing = [i for i in idx if i not in have]
            if missing:
                raise WorldError("worlds %s are not in %s" % (missing[:10], os.fspath(folder)))
        else:
            idx = [i for i in idx if i in have]
    return idx


def _parse_index_list(s: str) -> List[int]:
    out: List[int] = []
    for part in s.split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)\s*-\s*(\d+)", part)
        if m:
            a, b = int(m.group(1)), int(m.group(2))
            if b < a:
                raise WorldError("world range %r is empty (end < start)" % part)
            out.extend(range(a, b + 1))
        elif re.fullmatch(r"\d+", part):
            out.append(int(part))
        else:
            raise WorldError("cannot parse split %r: use test50, train, all, a list '3,5,7' or a range '0-9'" % (s,))
    return out


def iter_worlds(folder: PathLike, indices: Iterable[int]) -> Iterable[World]:
    """Loads each world of ``indices`` from ``folder`` in turn."""
    for i in indices:
        yield load_world(folder, i)

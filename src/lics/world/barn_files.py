"""Reading and writing BARN world files: ``world_N.world[.gz]`` (Gazebo SDF cylinders) and ``path_N.npy``.

Two folder layouts are read (and :func:`write_world` writes the first):

- ``DIR/world_files/world_N.world[.gz]`` + ``DIR/path_files/path_N.npy`` (the layout of ``shared/barn``);
- ``DIR/world_N.world[.gz]`` + ``DIR/path_files/path_N.npy`` (the harness's ``jackal_helper/worlds/BARN``).

A folder with a ``keyframes.json`` is a DynaBARN folder (:mod:`lics.world.dynabarn`): its worlds are found and
loaded by their harness indices 300 + k; every other folder is read as a static BARN folder.

Written files are byte-compatible with the original BARN generator's SDF, so Gazebo and this package read them
alike.
"""

from __future__ import annotations

import gzip
import logging
import math
import os
import re
import tempfile
import xml.etree.ElementTree as ET
from typing import List, Optional, Tuple

import numpy as np

from lics.world.dynabarn import find_dynabarn_indices, find_keyframes, load_dynabarn_world
from lics.world.model import (
    CELL,
    FIELD_X0,
    FIELD_Y0,
    GRID,
    RADIUS,
    PathLike,
    World,
    WorldError,
    _check_path_cells,
    field_cells_with_cylinders,
    grid_from_cylinders,
    wall_cylinders,
)

log = logging.getLogger("lics.world")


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
    """Sorted indices ``N`` of every ``world_N.world[.gz]`` in either layout of ``folder``.

    In a DynaBARN folder (one with a ``keyframes.json``) the harness indices ``300 + k`` of its ``world_k.world``.
    """
    folder = os.fspath(folder)
    if not os.path.isdir(folder):
        raise WorldError("world folder %s does not exist" % folder)
    if find_keyframes(folder) is not None:
        return find_dynabarn_indices(folder)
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
        The world with its cylinders, the reconstructed grid and the reference path; in a DynaBARN folder (one
        with a ``keyframes.json``) the :class:`lics.world.dynabarn.DynaBarnWorld` of harness index ``index``
        (300 + k), walls and moving obstacles (``require_path`` does not apply).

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
    kpath = find_keyframes(folder)
    if kpath is not None:
        return load_dynabarn_world(folder, index, kpath)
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

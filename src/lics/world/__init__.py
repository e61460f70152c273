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

Modules: :mod:`lics.world.model` (the :class:`World` value, grid <-> cylinders), :mod:`lics.world.barn_files`
(reading and writing BARN files), :mod:`lics.world.generate` (the BARN generator), :mod:`lics.world.splits`,
:mod:`lics.world.moving` (obstacles on key-framed paths, Gazebo's ``PoseAnimation``) and
:mod:`lics.world.dynabarn` (the harness's DynaBARN worlds 300-359: a folder with a ``keyframes.json``).
Everything is re-exported here: ``from lics.world import load_world`` etc.
"""

from __future__ import annotations

import os  # noqa: F401  (tests patch lics.world.os.replace)

from lics.world.barn_files import (
    find_world_indices,
    load_path,
    load_world,
    parse_sdf_cylinders,
    world_to_sdf,
    write_world,
)
from lics.world.dynabarn import (
    DYNABARN_INDICES,
    DynaBarnGeneratorConfig,
    DynaBarnWorld,
    generate_dynabarn_world,
    generate_dynabarn_worlds,
    is_dynabarn_folder,
    load_dynabarn_world,
    write_dynabarn_folder,
)
from lics.world.generate import (
    GeneratorConfig,
    _dilate,  # noqa: F401  (tested directly)
    generate_world,
    generate_worlds,
)
from lics.world.model import (
    BARN_GOAL_WORLD,
    BARN_START_WORLD,
    CELL,
    FIELD_X0,
    FIELD_Y0,
    GRID,
    RADIUS,
    SUCCESS_SPEED,
    World,
    WorldError,
    cell_centres,
    field_cells_with_cylinders,
    grid_from_cylinders,
    optimal_path_length,
    wall_cylinders,
)
from lics.world.moving import MovingObstacle, pack_moving
from lics.world.splits import iter_worlds, split_indices

__all__ = [
    "BARN_GOAL_WORLD",
    "BARN_START_WORLD",
    "CELL",
    "DYNABARN_INDICES",
    "FIELD_X0",
    "FIELD_Y0",
    "SUCCESS_SPEED",
    "GRID",
    "RADIUS",
    "DynaBarnGeneratorConfig",
    "DynaBarnWorld",
    "GeneratorConfig",
    "MovingObstacle",
    "World",
    "WorldError",
    "cell_centres",
    "field_cells_with_cylinders",
    "find_world_indices",
    "generate_dynabarn_world",
    "generate_dynabarn_worlds",
    "generate_world",
    "generate_worlds",
    "grid_from_cylinders",
    "is_dynabarn_folder",
    "iter_worlds",
    "load_dynabarn_world",
    "load_path",
    "load_world",
    "optimal_path_length",
    "pack_moving",
    "parse_sdf_cylinders",
    "split_indices",
    "wall_cylinders",
    "world_to_sdf",
    "write_dynabarn_folder",
    "write_world",
]

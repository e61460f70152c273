"""Which world a simulator run uses: a BARN world by index, a generated one by seed, or a small test scene.

``barn_sim`` and ``barn_trial`` call :func:`select_world` with the same parameters, so the trial judges the run
in the very world the simulator shows (T* included). The DynaBARN indices 300-359 are worlds with moving
obstacles (:mod:`lics.world.dynabarn`): from a DynaBARN folder (``keyframes.json`` + ``world_k.world``), or
generated like them when no folder is given. Their spawn and goal differ from BARN's: :func:`world_start`,
:func:`world_goal` and :func:`goal_in_odom` give each world's own.
"""

from __future__ import annotations

from typing import List, Tuple

import numpy as np

from lics.world import (
    BARN_GOAL_WORLD,
    BARN_START_WORLD,
    CELL,
    DYNABARN_INDICES,
    DynaBarnWorld,
    World,
    generate_dynabarn_world,
    generate_world,
    load_world,
    wall_cylinders,
)

__all__ = ["SCENES", "WorldSelectError", "goal_in_odom", "is_dynabarn", "scene_world", "select_world", "world_goal",
           "world_start"]

SCENES: List[str] = ["empty", "wall"]
"""``empty``: the BARN pen with an empty field (the policy only has to drive 10 m straight); ``wall``: the same with
a wall of touching cylinders 2.5 m ahead of the spawn across the whole corridor (nothing can pass)."""


class WorldSelectError(ValueError):
    """Unknown scene name or inconsistent world parameters."""


def _straight_path_cells() -> np.ndarray:
    # The column of cells closest to the spawn's x, across the whole field (x = 0.15 r - 4.575 in the harness).
    r = int(round((BARN_START_WORLD[0] + 4.575) / CELL))
    return np.array([[r, c] for c in range(30)], dtype=np.int64)


def scene_world(name: str, index: int = -1) -> World:
    """A hand-made test scene (see :data:`SCENES`) with a straight reference path for T*."""
    pen = wall_cylinders()
    if name == "empty":
        cyl = pen
    elif name == "wall":
        y = BARN_START_WORLD[1] + 2.5
        xs = np.arange(-4.35, -0.1, 0.14)  # 0.15 m cylinders every 0.14 m: no gap anywhere
        cyl = np.vstack([pen, np.stack([xs, np.full_like(xs, y)], axis=1)])
    else:
        raise WorldSelectError("unknown scene %r; known: %s" % (name, ", ".join(SCENES)))
    return World(
        cylinders=cyl,
        grid=np.zeros((30, 30), dtype=np.uint8) if name == "empty" else None,
        path_cells=_straight_path_cells(),
        index=None if index < 0 else index,
        name="scene_%s" % name,
    )


def select_world(worlds_dir: str, world_idx: int, seed: int, scene: str = "") -> World:
    """The world of a run.

    Args:
        worlds_dir: a BARN folder (``world_files/`` + ``path_files/``, or the harness layout) or a DynaBARN folder
            (``keyframes.json`` + ``world_k.world``, indices ``300 + k``); empty = generate.
        world_idx: the index to load from ``worlds_dir``, or the label of a generated world / scene; a generated
            world of index 300-359 is a DynaBARN world (moving obstacles), any other a BARN world.
        seed: the generator seed when ``worlds_dir`` is empty.
        scene: a test scene name (overrides both).

    Raises:
        WorldSelectError: unknown scene.
        lics.world.WorldError: a missing or malformed world file (the message names it).
    """
    if scene:
        return scene_world(scene, world_idx)
    if worlds_dir:
        return load_world(worlds_dir, int(world_idx))
    if int(world_idx) in DYNABARN_INDICES:
        return generate_dynabarn_world(int(seed), index=int(world_idx))
    return generate_world(int(seed), index=int(world_idx))


def is_dynabarn(world: World) -> bool:
    """True for a DynaBARN world (moving obstacles, the spawn outside the field's open side)."""
    return isinstance(world, DynaBarnWorld)


def world_start(world: World) -> Tuple[float, float, float]:
    """The spawn pose ``(x, y, yaw)`` in the world frame: DynaBARN's ``(11, 0, 3.14)``, else BARN's."""
    if isinstance(world, DynaBarnWorld):
        x, y, yaw = world.start
        return (float(x), float(y), float(yaw))
    return (float(BARN_START_WORLD[0]), float(BARN_START_WORLD[1]), float(BARN_START_WORLD[2]))


def world_goal(world: World) -> Tuple[float, float]:
    """The goal ``(x, y)`` in the world frame: DynaBARN's ``(-9, 0)``, else BARN's ``(-2.25, 13)``."""
    if isinstance(world, DynaBarnWorld):
        return (float(world.goal[0]), float(world.goal[1]))
    return (float(BARN_GOAL_WORLD[0]), float(BARN_GOAL_WORLD[1]))


def goal_in_odom(world: World) -> Tuple[float, float]:
    """The goal as the harness sends it, in ``odom`` (the world's axes, origin at the spawn): BARN ``(0, 10)``,
    DynaBARN ``(-20, 0)``."""
    sx, sy, _ = world_start(world)
    gx, gy = world_goal(world)
    return (gx - sx, gy - sy)

"""Which world a simulator run uses: a BARN world by index, a generated one by seed, or a small test scene.

``barn_sim`` and ``barn_trial`` call :func:`select_world` with the same parameters, so the trial judges the run
in the very world the simulator shows (T* included).
"""

from __future__ import annotations

from typing import List

import numpy as np

from lics.world import BARN_START_WORLD, CELL, World, generate_world, load_world, wall_cylinders

__all__ = ["SCENES", "WorldSelectError", "scene_world", "select_world"]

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
        worlds_dir: a BARN folder (``world_files/`` + ``path_files/``, or the harness layout); empty = generate.
        world_idx: the index to load from ``worlds_dir``, or the label of a generated world / scene.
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
    return generate_world(int(seed), index=int(world_idx))

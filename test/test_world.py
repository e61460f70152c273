"""BARN worlds: reading, writing, generation, reference path length and splits (generated data in tmp_path)."""

from __future__ import annotations

import gzip
import math
import os
import shutil
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from lics import world as W
from lics.world import (
    World,
    WorldError,
    generate_world,
    generate_worlds,
    grid_from_cylinders,
    load_world,
    optimal_path_length,
    split_indices,
    world_to_sdf,
    write_world,
)

BARN = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "barn")


def _hand_world() -> World:
    """A world built by hand: a 3x3 block (whose centre gets no cylinder) and a straight path along row 15."""
    grid = np.zeros((30, 30), dtype=np.uint8)
    grid[0, :] = grid[29, :] = 1
    grid[10:13, 5:8] = 1
    grid[20, 20] = 1
    cells = np.array([[15, c] for c in [0] + list(range(30))], dtype=np.int64)
    cyl = np.vstack([W.wall_cylinders(), W.cell_centres(W.field_cells_with_cylinders(grid))])
    return World(cylinders=cyl, grid=grid, path_cells=cells, index=4, name="world_4")


def test_wall_cylinders_form_the_u_pen():
    walls = W.wall_cylinders()
    assert walls.shape == (96, 2)
    back = walls[np.isclose(walls[:, 1], 0.075)]
    assert back.shape[0] == 30 and np.isclose(back[:, 0].min(), -4.425) and np.isclose(back[:, 0].max(), -0.075)
    sides = walls[~np.isclose(walls[:, 1], 0.075)]
    assert set(np.round(sides[:, 0], 3)) == {-4.425, -0.075}
    assert np.isclose(sides[:, 1].min(), 0.225) and np.isclose(sides[:, 1].max(), 5.025)


def test_interior_cells_get_no_cylinder_and_the_grid_is_recovered():
    w = _hand_world()
    # 60 corridor cells + 9 block cells - 1 interior + 1 single = 69 field cylinders
    assert w.cylinders.shape[0] == 96 + 69
    assert not np.any(np.all(np.isclose(w.cylinders, W.cell_centres(np.array([[11, 6]]))), axis=1))
    np.testing.assert_array_equal(grid_from_cylinders(w.cylinders), w.grid)


def test_sdf_is_valid_and_has_one_model_per_cylinder():
    w = _hand_world()
    text = world_to_sdf(w.grid)
    root = ET.fromstring(text)
    models = root.find("world").findall("model")
    assert len(models) == 1 + w.cylinders.shape[0]  # + ground plane
    assert len(root.find("world/state").findall("model")) == 1 + w.cylinders.shape[0]
    cyl, radius = W.parse_sdf_cylinders(text)
    assert radius == pytest.approx(0.075)
    np.testing.assert_allclose(cyl, w.cylinders, atol=1e-6)


@pytest.mark.parametrize("gz", [False, True])
def test_write_load_round_trip(tmp_path, gz):
    w = _hand_world()
    wpath, ppath = write_world(w, tmp_path, 4, gz=gz)
    assert wpath.endswith(".gz") == gz and os.path.isfile(ppath)
    back = load_world(tmp_path, 4)
    np.testing.assert_allclose(back.cylinders, w.cylinders, atol=1e-6)
    np.testing.assert_array_equal(back.grid, w.grid)
    np.testing.assert_array_equal(back.path_cells, w.path_cells)
    assert back.index == 4 and back.name == "world_4"
    assert back.optimal_time() == pytest.approx(w.optimal_time())
    assert not [f for f in os.listdir(tmp_path / "world_files") if f.endswith(".tmp")]


def test_harness_layout_is_read(tmp_path):
    w = _hand_world()
    write_world(w, tmp_path / "a", 4)
    harness = tmp_path / "BARN"
    (harness / "path_files").mkdir(parents=True)
    shutil.copy(tmp_path / "a" / "world_files" / "world_4.world", harness / "world_4.world")
    shutil.copy(tmp_path / "a" / "path_files" / "path_4.npy", harness / "path_files" / "path_4.npy")
    back = load_world(harness, 4)
    np.testing.assert_allclose(back.cylinders, w.cylinders, atol=1e-6)
    assert W.find_world_indices(harness) == [4]


def test_optimal_path_length_matches_the_harness_formula_by_hand():
    cells = np.array([[10, 0], [10, 0], [11, 1], [11, 2]])
    # harness: x = 0.15 r - 0.075 - 4.5, y = 0.15 c + 0.075 + 5, with INIT (-2.25, 3) and GOAL (-2.25, 13)
    pts = [(-2.25, 3.0), (-3.075, 5.075), (-3.075, 5.075), (-2.925, 5.225), (-2.925, 5.375), (-2.25, 13.0)]
    length = sum(math.dist(a, b) for a, b in zip(pts[:-1], pts[1:]))
    assert optimal_path_length(cells) == pytest.approx(length, abs=1e-12)
    w = World(cylinders=np.zeros((0, 2)), path_cells=cells)
    assert w.optimal_time() == pytest.approx(length / 2.0, abs=1e-12)


def test_generation_is_deterministic_and_follows_the_barn_method(tmp_path):
    a, b = generate_world(11), generate_world(11)
    np.testing.assert_array_equal(a.grid, b.grid)
    np.testing.assert_array_equal(a.path_cells, b.path_cells)
    assert not np.array_equal(a.grid, generate_world(12).grid)
    for seed in (0, 1, 2, 3):
        w = generate_world(seed)
        assert np.all(w.grid[0] == 1) and np.all(w.grid[29] == 1)
        p = w.path_cells
        assert p[0, 1] == 0 and p[-1, 1] == 29 and np.array_equal(p[0], p[1])  # BARN repeats the first cell
        steps = np.abs(np.diff(p[1:], axis=0))
        assert np.all(steps.max(axis=1) == 1)  # 8-neighbour moves
        cspace = W._dilate(w.grid, 2)
        assert not np.any(cspace[p[:, 0], p[:, 1]])  # the path stays out of the 5x5-dilated C-space
        assert w.cylinders.shape[0] == 96 + W.field_cells_with_cylinders(w.grid).shape[0]
        assert 9.9 < w.optimal_path_length() < 20.0


def test_a_seed_whose_first_parameters_give_no_world_draws_new_ones():
    """Seed 158 draws fill 0.295 with 2 smoothing steps, which gave no traversable world in 2,000 fills: a
    benchmark over generated worlds 100-199 stopped there. Now the parameters are drawn again."""
    w = W.generate_world(158)
    assert len(w.path_cells) > 0 and np.array_equal(W.generate_world(158).cylinders, w.cylinders)
    rng = np.random.default_rng(158)
    assert rng.uniform(0.15, 0.30) > 0.29 and rng.integers(2, 5) == 2  # the draw that failed


def test_generate_worlds_writes_seed_plus_index(tmp_path):
    written = generate_worlds(tmp_path, 3, seed=5)
    assert [os.path.basename(p) for p in written] == ["world_0.world", "world_1.world", "world_2.world"]
    loaded = load_world(tmp_path, 2)
    ref = generate_world(7)
    np.testing.assert_allclose(loaded.cylinders, ref.cylinders, atol=1e-6)
    np.testing.assert_array_equal(loaded.path_cells, ref.path_cells)
    assert split_indices("all", tmp_path) == [0, 1, 2]


def test_splits():
    test50 = split_indices("test50")
    assert len(test50) == 50 and test50[:3] == [0, 6, 12] and test50[-1] == 294
    train = split_indices("train")
    assert len(train) == 250 and not set(train) & set(test50)
    assert split_indices("all") == list(range(300))
    assert split_indices("3,5,7") == [3, 5, 7]
    assert split_indices("0-4,10") == [0, 1, 2, 3, 4, 10]
    assert split_indices([9, 2, 2]) == [2, 9]
    for bad in ("x", "5-2", "1,,2"):
        with pytest.raises(WorldError):
            split_indices(bad)


def test_split_restricted_to_a_folder(tmp_path):
    generate_worlds(tmp_path, 7, seed=0)
    assert split_indices("test50", tmp_path) == [0, 6]
    assert split_indices("train", tmp_path) == [1, 2, 3, 4, 5]
    with pytest.raises(WorldError, match="not in"):
        split_indices("5-9", tmp_path)


# ---------------------------------------------------------------------------------------------------------
# Bad input: clear errors naming the file


def test_missing_folder_and_unknown_index(tmp_path):
    with pytest.raises(WorldError, match="does not exist"):
        load_world(tmp_path / "nope", 0)
    write_world(_hand_world(), tmp_path, 4)
    with pytest.raises(WorldError, match=r"unknown world index 7.*found: 4\.\.4"):
        load_world(tmp_path, 7)


def test_missing_path_file(tmp_path):
    write_world(_hand_world(), tmp_path, 4)
    os.unlink(tmp_path / "path_files" / "path_4.npy")
    with pytest.raises(WorldError, match=r"path_4\.npy: reference path file is missing"):
        load_world(tmp_path, 4)
    assert load_world(tmp_path, 4, require_path=False).path_cells is None


@pytest.mark.parametrize(
    "content, match",
    [
        (b"<sdf><world><model name='a'>", "malformed world file"),
        (b"<sdf><nothing/></sdf>", "no <world>"),
        (b"<sdf><world></world></sdf>", "no cylinder models"),
        (
            b"<sdf><world><model name='c'><pose>1 2 x 0 0 0</pose><link><collision><geometry><cylinder>"
            b"<radius>0.075</radius></cylinder></geometry></collision></link></model></world></sdf>",
            "malformed <pose>",
        ),
        (b"\xff\xfe\x00garbage", "not UTF-8"),
    ],
)
def test_malformed_world_file(tmp_path, content, match):
    write_world(_hand_world(), tmp_path, 4)
    path = tmp_path / "world_files" / "world_4.world"
    path.write_bytes(content)
    with pytest.raises(WorldError, match=match) as err:
        load_world(tmp_path, 4)
    assert "world_4.world" in str(err.value)


def test_truncated_gz(tmp_path):
    write_world(_hand_world(), tmp_path, 4, gz=True)
    path = tmp_path / "world_files" / "world_4.world.gz"
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(WorldError, match="world_4.world.gz"):
        load_world(tmp_path, 4)


@pytest.mark.parametrize(
    "arr, match",
    [
        (np.array([[1, 2, 3]]), "expected \\(n, 2\\)"),
        (np.array([[3, 0], [3, 30]]), "cell 1 = \\[3, 30\\] lies outside the 30x30 grid"),
        (np.array([[-1, 0]]), "outside the 30x30 grid"),
        (np.array([[1.5, 2.0]]), "integer"),
    ],
)
def test_bad_path_file(tmp_path, arr, match):
    write_world(_hand_world(), tmp_path, 4)
    np.save(tmp_path / "path_files" / "path_4.npy", arr)
    with pytest.raises(WorldError, match=match) as err:
        load_world(tmp_path, 4)
    assert "path_4.npy" in str(err.value)


def test_npy_that_is_not_an_array(tmp_path):
    write_world(_hand_world(), tmp_path, 4)
    (tmp_path / "path_files" / "path_4.npy").write_bytes(b"not numpy at all")
    with pytest.raises(WorldError, match="malformed .npy"):
        load_world(tmp_path, 4)


def test_failed_write_leaves_nothing(tmp_path, monkeypatch):
    w = _hand_world()
    bad = World(cylinders=w.cylinders, grid=w.grid, path_cells=None, name="bad")
    with pytest.raises(WorldError, match="only a world with a grid and a reference path"):
        write_world(bad, tmp_path / "out", 0)
    assert not (tmp_path / "out").exists()

    real_replace = os.replace
    calls = []

    def failing_replace(src, dst):
        calls.append(dst)
        if str(dst).endswith(".world"):
            raise OSError("disk full")
        return real_replace(src, dst)

    monkeypatch.setattr(W.os, "replace", failing_replace)
    with pytest.raises(WorldError, match="disk full"):
        write_world(w, tmp_path / "out", 0)
    left = [f for d in ("world_files", "path_files") for f in os.listdir(tmp_path / "out" / d)]
    assert left == [] and len(calls) == 2  # the path file was renamed, then rolled back


def test_world_value_checks():
    with pytest.raises(WorldError, match="grid has shape"):
        World(cylinders=np.zeros((0, 2)), grid=np.zeros((3, 3)))
    with pytest.raises(WorldError, match="finite"):
        World(cylinders=np.array([[np.nan, 0.0]]))
    with pytest.raises(WorldError, match="no reference path"):
        World(cylinders=np.zeros((0, 2))).optimal_time()


# ---------------------------------------------------------------------------------------------------------
# The real BARN worlds, when the shared folder is there (the tests above do not need it)


@pytest.mark.skipif(not os.path.isdir(BARN), reason="shared/barn not available")
def test_real_barn_world_0():
    w = load_world(BARN, 0)
    assert w.cylinders.shape == (209, 2) and w.field_cylinders.shape == (113, 2)
    assert w.optimal_path_length() == pytest.approx(13.5923, abs=1e-4)  # derived/world_summary.csv
    assert w.optimal_time() == pytest.approx(6.7961, abs=1e-4)
    with gzip.open(os.path.join(BARN, "world_files", "world_0.world.gz"), "rb") as f:
        assert world_to_sdf(w.grid).encode() == f.read()  # the writer reproduces the original byte for byte

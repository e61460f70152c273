"""DynaBARN worlds (harness indices 300-359): moving obstacles as Gazebo's PoseAnimation moves them, the tolerant
world-file reader, the folder layouts, the split, the protocol data and the generator.

Everything runs on hand-built obstacles and folders generated in tmp_path; only the last tests read the real
``../shared/dynabarn`` and are skipped without it.
"""

from __future__ import annotations

import json
import os
import shutil
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from lics import world as W
from lics.world import dynabarn as D
from lics.world.moving import MovingObstacle, hermite_point, hermite_tangents, pack_moving

DYNABARN = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "dynabarn")
HAVE_REAL = os.path.isfile(os.path.join(DYNABARN, "keyframes.json"))


def _obs(rows, loop_s, name="easylibobs_1", radius=0.5) -> MovingObstacle:
    return MovingObstacle(radius=radius, keyframes=np.array(rows, dtype=np.float64), loop_s=loop_s, name=name)


# ----------------------------------------------------------------------------------------------------------
# Interpolation (hand-computed points; fractions 0.5 and 0.25 keep every product exact in binary)

# open: P = (0,0), (2,0), (2,2) at t = 0, 1, 3; T0 = (P1-P0)/2 = (1,0), T1 = (P2-P0)/2 = (1,1), T2 = (P2-P1)/2 = (0,1)
OPEN = [[0.0, 0.0, 0.0], [1.0, 2.0, 0.0], [3.0, 2.0, 2.0]]
# closed (first == last): P = (0,0), (2,0), (2,2), (0,0) at t = 0, 1, 2, 3;
# T0 = T3 = (P1-P2')/2 with P2' = P[n-2] = (2,2): (0,-1); T1 = (P2-P0)/2 = (1,1); T2 = (P3-P1)/2 = (-1,0)
CLOSED = [[0.0, 0.0, 0.0], [1.0, 2.0, 0.0], [2.0, 2.0, 2.0], [3.0, 0.0, 0.0]]


def test_open_spline_tangents_and_hand_computed_points():
    o = _obs(OPEN, 3.0)
    np.testing.assert_array_equal(o.tangents, [[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    # segment 0 at f = 0.5: h = (0.5, 0.5, 0.125, -0.125): x = 1 + 0.125 - 0.125, y = -0.125 * 1
    assert o.position(0.5) == (1.0, -0.125)
    # segment 1 at f = 0.5 (t = 2): x = 1 + 1 + 0.125 * 1 - 0.125 * 0, y = 0 + 1 + 0.125 * 1 - 0.125 * 1
    assert o.position(2.0) == (2.125, 1.0)
    # segment 1 at f = 0.25 (t = 1.5): h = (27/32, 5/32, 9/64, -3/64)
    assert o.position(1.5) == (2.0 + 9 / 64, 10 / 32 + 9 / 64 - 3 / 64)
    assert o.position(0.0) == (0.0, 0.0)
    assert o.position(1.0) == (2.0, 0.0)  # on a key frame: the key frame itself


def test_loop_wraps_modulo_loop_s_and_jumps_back_to_the_first_key_frame():
    o = _obs(OPEN, 3.0)
    assert o.position(3.0) == (0.0, 0.0)  # the last key frame sits at loop_s: the wrap shows the first
    assert o.position(3.5) == o.position(0.5) == (1.0, -0.125)
    assert o.position(6.0 + 2.0) == (2.125, 1.0)
    assert o.position(-2.5) == (1.0, -0.125)  # negative times wrap too (fmod, + loop_s)
    x, y = o.position(3.0 - 1e-9)
    assert abs(x - 2.0) < 1e-6 and abs(y - 2.0) < 1e-6  # just before the wrap: at the last key frame


def test_after_the_last_key_frame_the_obstacle_waits_there_until_the_wrap():
    o = _obs(OPEN, 5.0)  # last key frame at 3 s, loop 5 s: Interpolate(last, f) "cannot blend to nothing"
    assert o.position(4.0) == (2.0, 2.0)
    assert o.position(4.999) == (2.0, 2.0)
    assert o.position(5.5) == (1.0, -0.125)


def test_before_the_first_key_frame_the_obstacle_waits_at_it():
    o = _obs([[1.0, 4.0, 4.0], [2.0, 6.0, 4.0]], 4.0)
    assert o.position(0.5) == (4.0, 4.0)
    assert o.position(1.5) == (5.0, 4.0)  # tangents (1, 0) both: a straight line at f = 0.5
    assert o.position(3.0) == (6.0, 4.0)


def test_closed_spline_tangents_and_hand_computed_points():
    o = _obs(CLOSED, 3.0)
    np.testing.assert_array_equal(o.tangents, [[0.0, -1.0], [1.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    # segment 0 at f = 0.5: x = 1 + 0.125 * 0 - 0.125 * 1, y = 0.125 * -1 - 0.125 * 1
    assert o.position(0.5) == (0.875, -0.25)
    # segment 2 at f = 0.5: from (2,2) T (-1,0) to (0,0) T (0,-1)
    assert o.position(2.5) == (0.875, 1.125)
    assert o.position(3.0) == (0.0, 0.0)


def test_closed_means_first_and_last_point_within_1e3():
    near = [r[:] for r in CLOSED]
    near[-1] = [3.0, 0.0005, -0.0005]  # within Vector3::operator=='s 1e-3: still closed
    np.testing.assert_allclose(hermite_tangents(np.array(near)[:, 1:])[0], [0.0, -1.0])
    far = [r[:] for r in CLOSED]
    far[-1] = [3.0, 0.002, 0.0]  # open: T0 = (P1 - P0) / 2, and the curve differs
    o = _obs(far, 3.0)
    np.testing.assert_array_equal(o.tangents[0], [1.0, 0.0])
    np.testing.assert_array_equal(o.tangents[-1], [(0.002 - 2.0) / 2, (0.0 - 2.0) / 2])
    assert o.position(0.5) != _obs(CLOSED, 3.0).position(0.5)
    assert o.position(0.5)[1] == -0.125


def test_hermite_point_is_ignitions_coefficient_form():
    # (f^3, f^2, f, 1) · (B · C): c3 = 2 p1 - 2 p2 + t1 + t2, c2 = -3 p1 + 3 p2 - 2 t1 - t2, c1 = t1, c0 = p1
    p1, p2, t1, t2 = (0.3, -1.7), (2.9, 0.1), (1.1, 0.7), (-0.4, 2.3)
    f = 0.37
    for j in (0, 1):
        c3 = 2.0 * p1[j] + -2.0 * p2[j] + 1.0 * t1[j] + 1.0 * t2[j]
        c2 = -3.0 * p1[j] + 3.0 * p2[j] + -2.0 * t1[j] + -1.0 * t2[j]
        want = f * f * f * c3 + f * f * c2 + f * t1[j] + p1[j]
        assert hermite_point(p1, p2, t1, t2, f)[j] == want


def test_key_frames_out_of_order_are_sorted_stably_as_create_key_frame_does():
    o = _obs([[1.0, 2.0, 0.0], [0.0, 0.0, 0.0], [3.0, 2.0, 2.0]], 3.0)
    np.testing.assert_array_equal(o.keyframes, OPEN)
    same = _obs([[0.0, 0.0, 0.0], [1.0, 5.0, 5.0], [1.0, 2.0, 0.0], [3.0, 2.0, 2.0]], 3.0)
    assert same.position(1.0) == (5.0, 5.0)  # lower_bound: the first of two frames at the same time
    assert same.keyframes[2, 1] == 2.0  # the one created later stays later


def test_malformed_obstacles_are_refused():
    with pytest.raises(W.WorldError, match="shape"):
        _obs([[0.0, 1.0]], 1.0)
    with pytest.raises(W.WorldError, match="loop_s"):
        _obs(OPEN, 0.0)
    with pytest.raises(W.WorldError, match="radius"):
        _obs(OPEN, 3.0, radius=-1.0)


def test_pack_moving_flattens_obstacles():
    a, b = _obs(OPEN, 3.0), _obs(CLOSED, 3.0, name="b")
    pack = pack_moving([a, b])
    assert pack.count == 2
    np.testing.assert_array_equal(pack.offsets, [0, 3, 7])
    np.testing.assert_array_equal(pack.keyframes[3:], CLOSED)
    np.testing.assert_array_equal(pack.tangents[:3], a.tangents)
    assert pack.max_speed >= max(a.max_speed(), b.max_speed()) > 0
    assert pack_moving([]).count == 0


def test_max_speed_bounds_the_sampled_speed():
    o = _obs(OPEN, 3.0)
    t = np.linspace(0.0, 2.999, 3000)
    p = np.array([o.position(x) for x in t])
    v = np.hypot(*np.diff(p, axis=0).T) / np.diff(t)
    assert v.max() <= o.max_speed()


# ----------------------------------------------------------------------------------------------------------
# World files, folders, splits


def test_repair_sdf_fixes_exactly_the_two_defects():
    text = D.dynabarn_sdf([_obs(OPEN, 3.0)])
    assert "<pose frame=>" in text and "</static>\\" in text  # written with the harness's defects
    with pytest.raises(ET.ParseError):
        ET.fromstring(text)
    ET.fromstring(D.repair_sdf(text))
    good = "<sdf><world><model name='a'><pose frame=''>1 2 0 0 0 0</pose></model></world></sdf>"
    assert D.repair_sdf(good) == good
    with pytest.raises(W.WorldError, match="XML"):
        D.parse_dynabarn_sdf(text.replace("<world", "<world <"), "w")


def test_parsed_models_walls_and_cylinders():
    models = D.parse_dynabarn_sdf(D.dynabarn_sdf([_obs(OPEN, 3.0, name="easylibobs_7")]), "w")
    cyl = [m for m in models if m.shape == "cylinder"]
    assert [(m.name, m.radius, m.plugin) for m in cyl] == [("easylibobs_7", 0.5, "easylibobs_7.so")]
    boxes = {m.name: (m.x, m.y, m.size) for m in models if m.shape == "box"}
    assert boxes == {"back_wall": (-10.0, 0.0, (0.5, 20.0)), "top_wall": (0.0, 10.0, (20.0, 0.5)),
                     "bottom_wall": (0.0, -10.0, (20.0, 0.5))}
    seg = D.box_segments(-10.0, 0.0, 0.0, 0.5, 20.0)
    np.testing.assert_array_equal(seg[:, :2], [[-10.25, -10.0], [-9.75, -10.0], [-9.75, 10.0], [-10.25, 10.0]])
    np.testing.assert_array_equal(seg[:, 2:], np.roll(seg[:, :2], -1, axis=0))


def _small_worlds():
    cfg = D.DynaBarnGeneratorConfig(obstacles=(2, 4))
    return [D.generate_dynabarn_world(7, 300), D.generate_dynabarn_world(7, 302, cfg)]


@pytest.mark.parametrize("layout", ["shared", "harness", "beside"])
def test_a_written_folder_loads_back_by_harness_index(tmp_path, layout):
    worlds = _small_worlds()
    folder = tmp_path / ("DynaBARN" if layout == "beside" else "dyn")
    D.write_dynabarn_folder(folder, worlds, harness_layout=layout != "shared")
    assert (folder / "world_files" / "world_2.world").is_file() == (layout == "shared")
    if layout == "beside":  # the harness's worlds/DynaBARN with the key frames beside it
        os.replace(folder / "keyframes.json", tmp_path / "keyframes.json")
    assert W.is_dynabarn_folder(folder)
    assert W.find_world_indices(folder) == [300, 302]
    assert W.split_indices("dynabarn", folder) == [300, 302]
    assert W.split_indices("all", folder) == [300, 302]
    assert W.split_indices("300-309") == list(range(300, 310))
    for w in worlds:
        got = W.load_world(folder, w.index)
        assert isinstance(got, D.DynaBarnWorld) and isinstance(got, W.World)
        assert got.index == w.index and got.name == "world_%d" % w.index
        np.testing.assert_array_equal(got.walls, D.standard_walls())
        np.testing.assert_array_equal(got.walls, w.walls)
        assert got.cylinders.shape == (0, 2) and got.grid is None and got.path_cells is None
        assert [o.name for o in got.moving] == [o.name for o in w.moving]
        for a, b in zip(got.moving, w.moving):
            np.testing.assert_array_equal(a.keyframes, b.keyframes)  # exact through JSON
            assert a.loop_s == b.loop_s and a.radius == b.radius
            assert a.position(12.3) == b.position(12.3)
        np.testing.assert_array_equal(got.obstacle_positions(4.0), [o.position(4.0) for o in w.moving])
    with pytest.raises(W.WorldError, match="unknown DynaBARN world index 301"):
        W.load_world(folder, 301)
    with pytest.raises(W.WorldError, match="300 \\+ k"):
        W.load_world(folder, 0)
    with pytest.raises(W.WorldError, match="not in"):
        W.split_indices("300,301", folder)


def test_writing_more_worlds_keeps_the_others_and_gz_files_load(tmp_path):
    a, b = _small_worlds()
    D.write_dynabarn_folder(tmp_path, [a])
    D.write_dynabarn_folder(tmp_path, [b])
    assert sorted(json.load(open(tmp_path / "keyframes.json"))["worlds"]) == ["0", "2"]
    import gzip

    p = tmp_path / "world_files" / "world_0.world"
    p.with_suffix(".world.gz").write_bytes(gzip.compress(p.read_bytes()))
    p.unlink()
    assert W.find_world_indices(tmp_path) == [300, 302]
    assert len(W.load_world(tmp_path, 300).moving) == len(a.moving)


def test_world_file_and_key_frames_must_agree(tmp_path):
    D.write_dynabarn_folder(tmp_path, _small_worlds()[:1])
    kp = tmp_path / "keyframes.json"
    data = json.load(open(kp))
    data["worlds"]["0"][0]["model"] = "easylibobs_999"
    kp.write_text(json.dumps(data))
    with pytest.raises(W.WorldError, match="disagree"):
        W.load_world(tmp_path, 300)
    data["worlds"] = {}
    kp.write_text(json.dumps(data))
    with pytest.raises(W.WorldError, match="no key frames for world 0"):
        W.load_world(tmp_path, 300)
    kp.write_text("{not json")
    with pytest.raises(W.WorldError, match="malformed key frames"):
        W.load_world(tmp_path, 300)


def test_static_folders_load_as_before(tmp_path):
    w = W.generate_world(3)
    W.write_world(w, tmp_path, 4)
    got = W.load_world(tmp_path, 4)
    assert type(got) is W.World and got.moving == ()
    cyl, radius = W.parse_sdf_cylinders(open(tmp_path / "world_files" / "world_4.world").read())
    np.testing.assert_array_equal(got.cylinders, cyl)
    np.testing.assert_array_equal(got.grid, w.grid)
    np.testing.assert_array_equal(got.path_cells, w.path_cells)
    assert got.walls.shape == (0, 4) and got.radius == radius
    assert W.find_world_indices(tmp_path) == [4]
    assert not W.is_dynabarn_folder(tmp_path)
    assert W.split_indices("dynabarn") == list(range(300, 360))
    assert W.split_indices("dynabarn", tmp_path) == []
    assert W.split_indices("all") == list(range(300))
    # a keyframes.json beside a folder that is not named DynaBARN does not make it one
    sub = tmp_path / "BARN"
    shutil.copytree(tmp_path / "world_files", sub)
    (tmp_path / "keyframes.json").write_text('{"worlds": {}}')
    assert not W.is_dynabarn_folder(sub)
    assert W.find_world_indices(sub) == [4]


def test_world_gets_an_optional_moving_field():
    w = W.World(cylinders=np.zeros((0, 2)))
    assert w.moving == ()
    o = _obs(OPEN, 3.0)
    assert W.World(cylinders=np.zeros((0, 2)), moving=[o]).moving == (o,)


# ----------------------------------------------------------------------------------------------------------
# Protocol data


def test_protocol_constants_and_scores():
    assert D.START_WORLD == (11.0, 0.0, 3.14)
    assert D.GOAL_WORLD == (-9.0, 0.0)
    assert D.GOAL_RADIUS == 1.0 and D.TIMEOUT == 100.0 and D.START_DISTANCE == 0.1
    assert D.HARNESS_PATH_LENGTH == -31.0 and D.HARNESS_OPTIMAL_TIME == -15.5
    assert D.PATH_LENGTH == 20.0 and D.OPTIMAL_TIME == 10.0
    assert D.DYNABARN_INDICES == tuple(range(300, 360))
    for t in (3.0, 17.2, 60.0, 99.9):
        assert D.harness_nav_metric(True, t) == D.HARNESS_SUCCESS_SCORE == 0.125
        assert D.harness_nav_metric(False, t) == 0.0
    assert D.intended_nav_metric(True, 10.0) == 0.5
    assert D.intended_nav_metric(True, 40.0) == 0.25
    assert D.intended_nav_metric(True, 100.0) == 0.125
    assert D.intended_nav_metric(False, 40.0) == 0.0
    w = D.generate_dynabarn_world(0)
    assert w.optimal_time() == 10.0 and w.optimal_path_length() == 20.0
    np.testing.assert_array_equal(w.path_points(), [[11.0, 0.0], [-9.0, 0.0]])
    assert w.start == D.START_WORLD and w.goal == D.GOAL_WORLD and w.k == 0


# ----------------------------------------------------------------------------------------------------------
# Generator


def test_generator_is_seeded_and_stays_in_the_60s_ranges():
    a, b = D.generate_dynabarn_world(5, 301), D.generate_dynabarn_world(5, 301)
    assert len(a.moving) == len(b.moving)
    for x, y in zip(a.moving, b.moving):
        np.testing.assert_array_equal(x.keyframes, y.keyframes)
    c = D.generate_dynabarn_world(6, 301)
    assert len(c.moving) != len(a.moving) or any(
        not np.array_equal(x.keyframes, y.keyframes) for x, y in zip(a.moving, c.moving))
    lo, hi = D.SEGMENT_SPEED_RANGE
    counts = []
    for w in D.generate_dynabarn_worlds(12, seed=1):
        counts.append(len(w.moving))
        assert D.OBSTACLE_COUNT_RANGE[0] <= len(w.moving) <= D.OBSTACLE_COUNT_RANGE[1]
        np.testing.assert_array_equal(w.walls, D.standard_walls())
        for o in w.moving:
            kf = o.keyframes
            assert D.KEYFRAME_COUNT_RANGE[0] <= kf.shape[0] <= D.KEYFRAME_COUNT_RANGE[1]
            assert kf[0, 0] == 0.0 and kf[-1, 0] == o.loop_s and np.all(np.diff(kf[:, 0]) > 0)
            assert np.all(np.abs(kf[:, 1:]) <= 10.0 + 1e-9)
            assert np.any(np.isclose(np.abs(kf[0, 1:]), 10.0))  # paths start on the field's edge
            v = np.hypot(*np.diff(kf[:, 1:], axis=0).T) / np.diff(kf[:, 0])
            assert np.all(v >= lo - 1e-9) and np.all(v <= hi + 1e-9)
            assert o.radius == 0.5
    assert len(set(counts)) > 3


def test_generator_draws_closed_loops_when_asked():
    cfg = D.DynaBarnGeneratorConfig(obstacles=(3, 3), closed_fraction=1.0)
    for o in D.generate_dynabarn_world(2, config=cfg).moving:
        np.testing.assert_array_equal(o.keyframes[0, 1:], o.keyframes[-1, 1:])
        a, b = o.position(o.loop_s - 1e-6), o.position(0.0)  # smooth at the wrap: no jump
        assert np.hypot(a[0] - b[0], a[1] - b[1]) < 1e-3
    with pytest.raises(W.WorldError, match="speed"):
        D.generate_dynabarn_world(0, config=D.DynaBarnGeneratorConfig(speed=(2.0, 1.0)))
    with pytest.raises(W.WorldError, match="300"):
        D.generate_dynabarn_world(0, index=5)


# ----------------------------------------------------------------------------------------------------------
# The real folder (skipped without ../shared/dynabarn)


@pytest.mark.skipif(not HAVE_REAL, reason="../shared/dynabarn is not here")
def test_the_60_worlds_load_and_match_the_module_data():
    stats = D.keyframe_statistics(os.path.join(DYNABARN, "keyframes.json"))
    assert stats["worlds"] == 60 and stats["obstacles"] == 963
    assert (stats["obstacles_min"], stats["obstacles_max"]) == D.OBSTACLE_COUNT_RANGE
    assert (stats["keyframes_min"], stats["keyframes_max"]) == D.KEYFRAME_COUNT_RANGE
    lo, hi = D.SEGMENT_SPEED_RANGE
    assert lo <= stats["speed_min"] < lo + 0.01 and hi - 0.01 < stats["speed_max"] <= hi
    assert (stats["loop_min"], stats["loop_max"]) == D.LOOP_S_RANGE
    assert stats["closed_fraction"] == D.CLOSED_FRACTION
    assert W.split_indices("dynabarn", DYNABARN) == list(range(300, 360))
    total = 0
    for i in W.DYNABARN_INDICES:
        w = W.load_world(DYNABARN, i)
        total += len(w.moving)
        np.testing.assert_array_equal(w.walls, D.standard_walls())
        path = os.path.join(DYNABARN, "world_files", "world_%d.world" % (i - 300))
        text = open(path).read()
        with pytest.raises(ET.ParseError):  # the files really are malformed XML
            ET.fromstring(text)
        assert D.dynabarn_sdf(w.moving) == text  # the writer gives the harness's file byte for byte
        for o in w.moving:
            assert o.radius == 0.5 and o.keyframes[-1, 0] == o.loop_s
            assert o.position(o.loop_s) == tuple(o.keyframes[0, 1:])
    assert total == 963
    o = W.load_world(DYNABARN, 300).moving[0]  # easylibobs_51: [0, -8.67, -10], [1.59, -7.78, -9.33], ...
    assert o.name == "easylibobs_51" and o.position(1.59) == (-7.78, -9.33)
    x, y = o.position(0.795)
    assert -8.67 < x < -7.78 and -10.0 < y < -9.33


@pytest.mark.skipif(not HAVE_REAL, reason="../shared/dynabarn is not here")
def test_the_harness_layout_of_the_real_files(tmp_path):
    dyn = tmp_path / "worlds" / "DynaBARN"
    shutil.copytree(os.path.join(DYNABARN, "world_files"), dyn)
    shutil.copy(os.path.join(DYNABARN, "keyframes.json"), tmp_path / "worlds" / "keyframes.json")
    assert W.find_world_indices(dyn) == list(range(300, 360))
    a, b = W.load_world(dyn, 317), W.load_world(DYNABARN, 317)
    assert [o.name for o in a.moving] == [o.name for o in b.moving]
    assert D._keyframes_json(D._keyframe_data(os.path.join(DYNABARN, "keyframes.json"))) == open(
        os.path.join(DYNABARN, "keyframes.json")).read()

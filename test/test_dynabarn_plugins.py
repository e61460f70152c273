"""The DynaBARN obstacle plugins generated from ``keyframes.json`` (:mod:`lics.world.dynabarn_plugins`).

Every generated source is parsed back (the class, the animation, each key frame's numbers) and compared with the
JSON, read here with :mod:`json` alone: all 60 worlds of ``../shared/dynabarn`` when it is there, and always a set
of generated worlds written with ``write_dynabarn_folder`` (whose models reuse names with other key frames across
worlds, as a generated set does). The sources are compiled with ``g++ -fsyntax-only`` against the installed
Gazebo when its development headers are found; without them (this package's CI has no Gazebo) they are compiled
against minimal stand-in headers that declare the Gazebo API the template uses, and a small tree is built with
CMake against a stand-in ``gazebo`` package, so the CMake file, the per-world folders and the exported
``RegisterPlugin`` are checked either way.
"""

from __future__ import annotations

import json
import pathlib
import re
import shutil
import subprocess
from typing import Dict, List, Tuple

import pytest

from lics.world import dynabarn as D
from lics.world import dynabarn_plugins as P

ROOT = pathlib.Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "dynabarn"
HAVE_SHARED = (SHARED / "keyframes.json").is_file()
GXX = shutil.which("g++")

# ----------------------------------------------------------------------------------------------------------
# Reading the generated C++ back

_NUM = r"(-?[0-9][0-9.e+-]*)"
_CLASS = re.compile(r"class (\w+) : public ModelPlugin")
_ANIM = re.compile(r'new gazebo::common::PoseAnimation\("(\w+)", %s, true\)' % _NUM)
_FRAME = re.compile(
    r"key = anim->CreateKeyFrame\(%s\);\s*"
    r"key->Translation\(ignition::math::Vector3d\(%s, %s, 0\)\);\s*"
    r"key->Rotation\(ignition::math::Quaterniond\(0, 0, 0\)\);" % (_NUM, _NUM, _NUM)
)
_CMAKE_CALL = re.compile(r"^dynabarn_plugin\((\w+) (\w+) ([0-9 ]+)\)$", re.M)


def parse_plugin(text: str) -> Tuple[str, float, List[List[float]]]:
    """``(model, loop_s, [[t, x, y], ...])`` of a generated plugin source; asserts the template's structure."""
    classes = _CLASS.findall(text)
    anims = _ANIM.findall(text)
    assert len(classes) == 1 and len(anims) == 1, "one plugin class, one animation"
    name, loop = anims[0]
    assert classes[0] == name
    frames = [[float(t), float(x), float(y)] for t, x, y in _FRAME.findall(text)]
    assert len(frames) == text.count("CreateKeyFrame(") == text.count("Translation(") == text.count("Rotation(")
    assert text.count("_parent->SetAnimation(anim);") == 1
    assert re.search(r"GZ_REGISTER_MODEL_PLUGIN\(%s\)" % name, text)
    assert text.index("SetAnimation") > text.rindex("CreateKeyFrame")
    return name, float(loop), frames


def _json_worlds(path: pathlib.Path) -> Dict[int, List[dict]]:
    with open(path, encoding="utf-8") as f:
        return {int(k): v for k, v in json.load(f)["worlds"].items()}


def _world_plugin_files(folder: pathlib.Path, k: int) -> List[str]:
    """The ``<plugin filename=...>`` of ``world_k.world`` (either layout), read with a regular expression."""
    for p in (folder / "world_files" / ("world_%d.world" % k), folder / ("world_%d.world" % k)):
        if p.is_file():
            return re.findall(r"<plugin name='(?:\w+)' filename='([\w.]+)'\s*/>", p.read_text(encoding="utf-8"))
    raise AssertionError("no world_%d.world in %s" % (k, folder))


def _generated_folder(tmp: pathlib.Path, count: int = 4, obstacles: Tuple[int, int] = (5, 24)) -> pathlib.Path:
    cfg = D.DynaBarnGeneratorConfig(obstacles=obstacles)
    worlds = D.generate_dynabarn_worlds(count, seed=11, config=cfg)
    folder = tmp / "dynabarn"
    D.write_dynabarn_folder(folder, worlds)
    return folder


def _sources(tmp: pathlib.Path) -> List[Tuple[str, pathlib.Path]]:
    out = [("generated", _generated_folder(tmp))]
    if HAVE_SHARED:
        out.append(("shared", SHARED))
    return out


# ----------------------------------------------------------------------------------------------------------
# The sources hold every key frame of every obstacle


def _check_tree(folder: pathlib.Path, out: pathlib.Path) -> Dict[int, List[dict]]:
    manifest = P.write_plugin_tree(folder / "keyframes.json", out)
    worlds = _json_worlds(folder / "keyframes.json")
    on_disk = json.loads((out / "plugins.json").read_text(encoding="utf-8"))
    assert on_disk == manifest and on_disk["format"] == P.MANIFEST_FORMAT
    calls = {t: (m, [int(k) for k in ks.split()]) for t, m, ks in _CMAKE_CALL.findall((out / "CMakeLists.txt")
                                                                                     .read_text(encoding="utf-8"))}
    assert len(calls) == manifest["plugins"] == len(list((out / "src").glob("*.cc")))
    assert set(manifest["worlds"]) == {str(k) for k in worlds}
    for k, obstacles in worlds.items():
        use = manifest["worlds"][str(k)]
        assert sorted(use) == sorted(o["model"] for o in obstacles), "world %d: one plugin per obstacle" % k
        # the world file's plugin file names are exactly the models that have key frames
        assert sorted(_world_plugin_files(folder, k)) == sorted(o["model"] + ".so" for o in obstacles)
        for o in obstacles:
            target = use[o["model"]]
            name, loop, frames = parse_plugin((out / "src" / (target + ".cc")).read_text(encoding="utf-8"))
            assert name == o["model"]
            assert loop == o["loop_s"], (k, name)
            assert frames == o["keyframes"], (k, name)  # every number, exactly (shortest round-trip decimals)
            model, ks = calls[target]
            assert model == o["model"] and k in ks, "CMake links %s.so into world_%d" % (model, k)
    return worlds


def test_sources_hold_every_key_frame_of_every_obstacle(tmp_path):
    checked = []
    for label, folder in _sources(tmp_path):
        worlds = _check_tree(folder, tmp_path / ("tree_" + label))
        checked.append((label, len(worlds), sum(len(v) for v in worlds.values())))
    assert checked[0][0] == "generated" and checked[0][1] == 4 and checked[0][2] >= 20
    if HAVE_SHARED:
        assert checked[1] == ("shared", 60, 963)


@pytest.mark.skipif(not HAVE_SHARED, reason="needs ../shared/dynabarn (the harness's 60 worlds)")
def test_the_60_worlds_share_names_only_with_equal_key_frames(tmp_path):
    manifest = P.write_plugin_tree(SHARED / "keyframes.json", tmp_path / "tree")
    assert manifest["plugins"] == 469  # 963 obstacles, 469 distinct plugins: each built once
    targets = {t for use in manifest["worlds"].values() for t in use.values()}
    assert len(targets) == 469 and len({t.rsplit("_", 1)[0] for t in targets}) == 469


def test_a_name_reused_with_other_key_frames_gets_its_own_plugin(tmp_path):
    folder = _generated_folder(tmp_path, count=3)
    manifest = P.write_plugin_tree(folder / "keyframes.json", tmp_path / "tree")
    worlds = manifest["worlds"]
    shared_names = set(worlds["0"]) & set(worlds["1"])
    assert "easylibobs_0" in shared_names
    for name in shared_names:
        assert worlds["0"][name] != worlds["1"][name], "%s: two obstacles, two plugins" % name


def test_world_selection_and_a_rewrite_that_drops_stale_sources(tmp_path):
    folder = _generated_folder(tmp_path, count=3)
    out = tmp_path / "tree"
    P.write_plugin_tree(folder / "keyframes.json", out)
    before = {p.name for p in (out / "src").glob("*.cc")}
    manifest = P.write_plugin_tree(folder / "keyframes.json", out, worlds=[2])
    after = {p.name for p in (out / "src").glob("*.cc")}
    assert set(manifest["worlds"]) == {"2"} and after < before
    assert after == {t + ".cc" for t in manifest["worlds"]["2"].values()}
    with pytest.raises(D.WorldError, match=r"no key frames for world\(s\) \[7\]"):
        P.write_plugin_tree(folder / "keyframes.json", out, worlds=[7])


def test_numbers_are_exact_cxx_double_literals():
    for v in (0.0, -0.0, 3.0, 33.5, -8.67, 1e-07, 1.2345678901234567, 1e16, 2.0 / 3.0):
        text = P.format_number(v)
        assert float(text) == v and re.fullmatch(_NUM, text) and any(c in text for c in ".e"), text
    with pytest.raises(P.PluginError, match="not finite"):
        P.format_number(float("nan"))


def test_a_name_that_is_not_a_cxx_identifier_is_refused():
    import numpy as np

    from lics.world.moving import MovingObstacle

    bad = MovingObstacle(radius=0.5, keyframes=np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 0.0]]), loop_s=1.0, name="7obs")
    with pytest.raises(P.PluginError, match="C\\+\\+ identifier"):
        P.plugin_source(bad)
    twice = [bad.__class__(radius=0.5, keyframes=bad.keyframes, loop_s=1.0, name="a")] * 2
    with pytest.raises(P.PluginError, match="names the model 'a' twice"):
        P.plan_plugins({0: twice})


# ----------------------------------------------------------------------------------------------------------
# The run-time plugin path


def test_gazebo_plugin_path_puts_the_world_folder_first_for_300_to_359(tmp_path, monkeypatch, capsys):
    root = tmp_path / "plugins"
    (root / "build" / "world_0").mkdir(parents=True)
    (root / "build" / "world_59").mkdir(parents=True)
    monkeypatch.setenv(P.PLUGIN_ROOT_ENV, str(root))
    harness = "/jackal_ws/src/the-barn-challenge/jackal_helper/plugins"
    assert P.gazebo_plugin_path(300, harness) == "%s/build/world_0:%s" % (root, harness)
    assert P.gazebo_plugin_path(359, "") == "%s/build/world_59" % root
    assert P.gazebo_plugin_path(0, harness) == harness  # a static BARN world: unchanged
    assert P.gazebo_plugin_path(360, harness) == harness
    assert capsys.readouterr().err == ""
    assert P.gazebo_plugin_path(301, harness) == harness  # not built: a warning, the harness's path
    assert "no DynaBARN plugin folder" in capsys.readouterr().err
    assert P.world_plugin_dir("/x", 312) == "/x/build/world_12"


def test_command_line_writes_the_tree_and_reports_errors(tmp_path, capsys):
    folder = _generated_folder(tmp_path, count=2)
    out = tmp_path / "tree"
    assert P.main(["--keyframes", str(folder / "keyframes.json"), "--out", str(out), "--worlds", "0-1"]) == 0
    assert "2 worlds" in capsys.readouterr().out and (out / "CMakeLists.txt").is_file()
    assert P.main(["--keyframes", str(tmp_path / "missing.json"), "--out", str(out)]) == 2
    assert "cannot read key frames" in capsys.readouterr().err


# ----------------------------------------------------------------------------------------------------------
# Compiling: the installed Gazebo when there is one, else stand-in headers with the same declarations


def _gazebo_cflags() -> List[str]:
    """Compiler flags of an installed Gazebo development package, or [] when none is found."""
    if shutil.which("pkg-config"):
        proc = subprocess.run(["pkg-config", "--cflags", "gazebo"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                              text=True)
        if proc.returncode == 0 and proc.stdout.strip():
            return proc.stdout.split()
    for inc in sorted(pathlib.Path("/usr/include").glob("gazebo-*")):
        if (inc / "gazebo" / "gazebo.hh").is_file():
            flags = ["-I%s" % inc]
            flags += ["-I%s" % p for p in sorted(pathlib.Path("/usr/include").glob("ignition/*"))]
            flags += ["-I%s" % p for p in sorted(pathlib.Path("/usr/include").glob("sdformat-*"))]
            return flags
    return []


# The Gazebo 11 declarations the template uses (gazebo/common/PoseAnimation.hh, KeyFrame.hh, physics/Entity.hh,
# ModelPlugin in common/Plugin.hh), reduced to their signatures.
_STUB_HEADERS = {
    "ignition/math.hh": """
#pragma once
namespace ignition { namespace math {
template <typename T> class Vector3 { public: Vector3(const T &, const T &, const T &) {} };
template <typename T> class Quaternion { public: Quaternion(const T &, const T &, const T &) {} };
typedef Vector3<double> Vector3d;
typedef Quaternion<double> Quaterniond;
} }
""",
    "gazebo/common/common.hh": """
#pragma once
#include <memory>
#include <string>
#include <ignition/math.hh>
namespace gazebo { namespace common {
class PoseKeyFrame {
 public:
  void Translation(const ignition::math::Vector3d &_trans);
  void Rotation(const ignition::math::Quaterniond &_rot);
};
class PoseAnimation {
 public:
  PoseAnimation(const std::string &_name, const double _length, const bool _loop);
  PoseKeyFrame *CreateKeyFrame(const double _time);
};
typedef std::shared_ptr<PoseAnimation> PoseAnimationPtr;
} }
""",
    "gazebo/physics/physics.hh": """
#pragma once
#include <memory>
#include <gazebo/common/common.hh>
namespace gazebo { namespace physics {
class Model { public: void SetAnimation(const common::PoseAnimationPtr &_anim); };
typedef std::shared_ptr<Model> ModelPtr;
} }
""",
    "gazebo/gazebo.hh": """
#pragma once
#ifndef LICS_STUB_GAZEBO
#error "GAZEBO_CXX_FLAGS did not reach the compiler"
#endif
#include <memory>
#include <gazebo/physics/physics.hh>
namespace sdf { class Element; typedef std::shared_ptr<Element> ElementPtr; }
namespace gazebo {
class ModelPlugin {
 public:
  virtual ~ModelPlugin() {}
  virtual void Load(physics::ModelPtr _model, sdf::ElementPtr _sdf) = 0;
};
}
#define GZ_REGISTER_MODEL_PLUGIN(classname) \\
  extern "C" __attribute__((visibility("default"))) gazebo::ModelPlugin *RegisterPlugin(); \\
  gazebo::ModelPlugin *RegisterPlugin() { return new classname(); }
""",
}


def _stub_gazebo(tmp: pathlib.Path) -> pathlib.Path:
    """Stand-in headers and a ``gazebo-config.cmake`` under ``tmp``; returns the folder of the config file."""
    inc = tmp / "include"
    for rel, text in _STUB_HEADERS.items():
        (inc / rel).parent.mkdir(parents=True, exist_ok=True)
        (inc / rel).write_text(text.lstrip("\n"), encoding="utf-8")
    cfg = tmp / "cmake"
    cfg.mkdir(parents=True, exist_ok=True)
    (cfg / "gazebo-config.cmake").write_text(
        'set(GAZEBO_INCLUDE_DIRS "%s")\nset(GAZEBO_LIBRARY_DIRS "")\nset(GAZEBO_LIBRARIES "")\n'
        # a list of flags, as gazebo-config.cmake has it: the stand-in header refuses to compile without the second
        'set(GAZEBO_CXX_FLAGS -std=c++17 -DLICS_STUB_GAZEBO=1)\nset(gazebo_FOUND TRUE)\n' % inc, encoding="utf-8")
    return cfg


def _syntax_check(sources: List[pathlib.Path], flags: List[str]) -> None:
    for src in sources:
        proc = subprocess.run([GXX, "-std=c++17", "-fsyntax-only", "-Wall", "-Werror"] + flags + [str(src)],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        assert proc.returncode == 0, "%s:\n%s" % (src.name, proc.stdout[-3000:])


@pytest.mark.skipif(GXX is None, reason="needs g++")
def test_sources_compile(tmp_path):
    folder = SHARED if HAVE_SHARED else _generated_folder(tmp_path)
    out = tmp_path / "tree"
    P.write_plugin_tree(folder / "keyframes.json", out)
    sources = sorted((out / "src").glob("*.cc"))
    # One template: a sample of the sources (every one is parsed above), the longest and the shortest among them.
    # The real Gazebo's headers are heavy (seconds a file): fewer then.
    flags = _gazebo_cflags()
    by_size = sorted(sources, key=lambda p: p.stat().st_size)
    sample = sorted({by_size[0], by_size[-1]} | set(sources[:: max(1, len(sources) // (2 if flags else 16))]))
    if not flags:
        flags = ["-I%s" % (_stub_gazebo(tmp_path / "stub").parent / "include"), "-DLICS_STUB_GAZEBO=1"]
    _syntax_check(sample, flags)


@pytest.mark.skipif(GXX is None or shutil.which("cmake") is None or shutil.which("nm") is None,
                    reason="needs g++, cmake and nm")
def test_cmake_builds_one_plugin_folder_per_world(tmp_path):
    folder = _generated_folder(tmp_path, count=2, obstacles=(2, 3))
    out = tmp_path / "tree"
    manifest = P.write_plugin_tree(folder / "keyframes.json", out)
    args = [] if _gazebo_cflags() else ["-Dgazebo_DIR=%s" % _stub_gazebo(tmp_path / "stub")]
    build = pathlib.Path(P.build_plugin_tree(out, jobs=2, cmake_args=args))
    for k, use in manifest["worlds"].items():
        world_dir = build / ("world_%s" % k)
        assert sorted(p.name for p in world_dir.iterdir()) == sorted(m + ".so" for m in use)
        for model, target in use.items():
            lib = world_dir / (model + ".so")
            assert lib.resolve() == (build / "lib" / target / (model + ".so")).resolve() and lib.resolve().is_file()
            symbols = subprocess.run(["nm", "-D", "--defined-only", str(lib)], stdout=subprocess.PIPE,
                                     text=True, check=True).stdout
            assert re.search(r" T RegisterPlugin$", symbols, re.M), "%s exports RegisterPlugin" % lib
    # a model name in both worlds with other key frames: two libraries
    both = set(manifest["worlds"]["0"]) & set(manifest["worlds"]["1"])
    for m in both:
        assert (build / "world_0" / (m + ".so")).resolve() != (build / "world_1" / (m + ".so")).resolve()
    assert P.gazebo_plugin_path(301, "h", root=out) == "%s:h" % (build / "world_1")


# ----------------------------------------------------------------------------------------------------------
# The submission image builds the plugins and sets the path


def test_the_submission_image_builds_the_plugins_from_the_shipped_key_frames():
    text = (ROOT / "submission" / "Singularityfile.def").read_text(encoding="utf-8")
    m = re.search(r"python3 -m lics\.world\.dynabarn_plugins --keyframes (\S+) --out (\S+) --build", text)
    assert m, "the image generates and builds the plugins"
    fork = "/jackal_ws/src/the-barn-challenge/lics/"
    assert m.group(1).startswith(fork)
    placed = m.group(1)[len(fork):]
    # the key frames are the harness's data: the user places them there, git ignores them, the build checks them
    assert placed in (ROOT / ".gitignore").read_text(encoding="utf-8").split()
    assert re.search(r"test -f %s \|\|" % re.escape(m.group(1)), text), "the build stops when they are missing"
    if (ROOT / placed).is_file():
        assert sorted(_json_worlds(ROOT / placed)) == list(range(60))
    out = m.group(2)
    assert not out.startswith("/jackal_ws/src/"), "the run binds the harness folder over /jackal_ws/src/..."
    assert re.search(r"export %s=%s$" % (P.PLUGIN_ROOT_ENV, re.escape(out)), text, re.M)
    assert "libgazebo11-dev" in text
    doc = (ROOT / "docs" / "barn-submission.md").read_text(encoding="utf-8")
    assert "gazebo_plugin_path(args.world_idx" in doc and "DynaBARN" in doc

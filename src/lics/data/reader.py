"""Reading demonstration bags (ours, Debian ``rosbag``'s, a real Jackal's) into training arrays.

Per bag: every message of the scan, odometry, plan, label (and ``/joy``) topics is read with ``rosbags``; each
scan at bag time ``t`` is paired with the latest odometry, plan and label at or before ``t`` (+ ``label_delay``),
which is independent of the order messages with equal stamps were written in. The input is built by
:func:`lics.data.features.model_input` — the runtime policy's own code — so the local goal, the cleaning and the
resampling (e.g. a 1081-beam Hokuyo to 720) are the same in training and on the robot.

The label is ``/lics/expert_cmd`` when the bag has it (simulator demonstrations: the expert's optimal action,
before noise) and the executed ``/cmd_vel`` otherwise (joystick demonstrations); with ``/joy`` in the bag, only
samples with the deadman button held count.

A set of bags is cached as one ``.npz`` (float16 scans) keyed by the bag files and reader settings.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
from collections import Counter
from dataclasses import asdict, dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
from rosbags.rosbag1 import Reader

from lics.data.features import FeatureError, InputSpec, model_input
from lics.data.schema import (
    TOPIC_CMD,
    TOPIC_GUIDE,
    TOPIC_JOY,
    TOPIC_LABEL,
    TOPIC_META,
    TOPIC_ODOM,
    TOPIC_PLAN_ALTERNATIVES,
    TOPIC_SCAN,
    BagMeta,
    SchemaError,
)
from lics.data.writer import typestore
from lics.experts.teleop import TeleopConfig, deadman_held
from lics.types import Path, Pose2D

__all__ = [
    "BagSamples",
    "DemoDataset",
    "ReaderConfig",
    "ReaderError",
    "deserialize_path",
    "find_bags",
    "load_dataset",
    "read_bag",
    "read_bags",
]

log = logging.getLogger(__name__)

READER_VERSION = 2  # 2: /lics/guide_plan
_TS = typestore()

_EXPECTED_TYPES = {
    "scan": "sensor_msgs/msg/LaserScan",
    "odom": "nav_msgs/msg/Odometry",
    "plan": "nav_msgs/msg/Path",
    "guide": "nav_msgs/msg/Path",
    "label": "geometry_msgs/msg/Twist",
    "joy": "sensor_msgs/msg/Joy",
    "meta": "std_msgs/msg/String",
}


class ReaderError(RuntimeError):
    """A bag that cannot be used for training (names the file and the problem)."""


@dataclass(frozen=True)
class ReaderConfig:
    """How bags become samples.

    Attributes:
        spec: model input (beams H, laser clip, lookahead L).
        scan_topic, odom_topic: input topics.
        plan_topics: the plan topic is the first of these present in the bag.
        label_topic: ``None`` = ``/lics/expert_cmd`` if present, else ``/cmd_vel``.
        label_delay: a scan at ``t`` is paired with the label at or before ``t + label_delay`` (s).
        max_odom_age: a scan whose latest odometry is older than this is skipped (s).
        max_label_age: ... whose latest label is older than this is skipped (s).
        teleop: deadman layout used when the bag holds ``/joy``.
        use_guide: while the bag's ``/lics/guide_plan`` holds a non-empty path (the expert's escape memory was
            guiding), compute the local goal from it instead of the global plan.
    """

    spec: InputSpec = InputSpec()
    scan_topic: str = TOPIC_SCAN
    odom_topic: str = TOPIC_ODOM
    plan_topics: Tuple[str, ...] = TOPIC_PLAN_ALTERNATIVES
    label_topic: Optional[str] = None
    label_delay: float = 0.0
    max_odom_age: float = 0.25
    max_label_age: float = 0.5
    teleop: TeleopConfig = TeleopConfig()
    use_guide: bool = True

    def check(self) -> ReaderConfig:
        self.spec.check()
        if not self.plan_topics:
            raise ReaderError("ReaderConfig.plan_topics is empty")
        for name in ("label_delay", "max_odom_age", "max_label_age"):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise ReaderError("ReaderConfig.%s=%r must be a finite time >= 0 s" % (name, v))
        self.teleop.check()
        return self

    def key(self) -> Dict[str, Any]:
        d = asdict(self)
        d["reader_version"] = READER_VERSION
        return d


@dataclass(frozen=True)
class BagSamples:
    """The samples of one bag.

    Attributes:
        path: the bag.
        meta: its metadata (None for a bag without ``/lics/metadata``, e.g. from a robot).
        scans: (n, H) float16 metres in [0, laser_clip].
        goals: (n, 2) float32 unit vectors.
        actions: (n, 2) float32 label (v m/s, ω rad/s).
        velocities: (n, 2) float32 measured (v, ω) from odometry.
        stamps: (n,) float64 bag time of each scan, s.
        label_topic: where the label came from.
        beams_in: beam count of the recorded scans.
        skipped: scans dropped, by reason.
    """

    path: str
    meta: Optional[BagMeta]
    scans: np.ndarray
    goals: np.ndarray
    actions: np.ndarray
    velocities: np.ndarray
    stamps: np.ndarray
    label_topic: str
    beams_in: int
    skipped: Dict[str, int] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.actions.shape[0])


def deserialize_path(raw: bytes) -> Tuple[np.ndarray, str]:
    """``nav_msgs/Path`` ROS 1 bytes -> (points (n, 2) float64, frame_id).

    Fast path: one structured ``np.frombuffer`` when every pose has the same frame_id length (always, in
    practice); otherwise the generic rosbags deserialiser.
    """
    buf = memoryview(raw)
    if len(buf) < 16:
        raise ReaderError("nav_msgs/Path message of %d bytes is truncated" % len(buf))
    flen = int(np.frombuffer(buf, "<u4", 1, 12)[0])
    frame = bytes(buf[16:16 + flen]).decode("utf-8", "replace")
    off = 16 + flen
    if len(buf) < off + 4:
        raise ReaderError("nav_msgs/Path message of %d bytes is truncated" % len(buf))
    n = int(np.frombuffer(buf, "<u4", 1, off)[0])
    off += 4
    if n == 0:
        return np.zeros((0, 2)), frame
    if len(buf) >= off + 16:
        plen = int(np.frombuffer(buf, "<u4", 1, off + 12)[0])
        rec = 16 + plen + 56
        if len(buf) == off + n * rec:
            dt = np.dtype([("h", "<u4", (3,)), ("flen", "<u4"), ("fid", "V%d" % plen), ("pose", "<f8", (7,))]) if plen \
                else np.dtype([("h", "<u4", (3,)), ("flen", "<u4"), ("pose", "<f8", (7,))])
            arr = np.frombuffer(buf, dt, n, off)
            if np.all(arr["flen"] == plen):
                return np.array(arr["pose"][:, 0:2], dtype=np.float64), frame
    msg = _TS.deserialize_ros1(bytes(raw), "nav_msgs/msg/Path")
    pts = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses], dtype=np.float64).reshape(-1, 2)
    return pts, msg.header.frame_id


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _latest(times: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Index of the latest entry of sorted ``times`` at or before each ``t`` (-1 when none)."""
    return np.searchsorted(times, t, side="right") - 1


def read_bag(path: str, config: ReaderConfig = ReaderConfig()) -> BagSamples:
    """Reads one demonstration bag into samples.

    Raises:
        ReaderError: not a bag, truncated or corrupt, a required topic missing or of the wrong type, or no
            usable sample. The message names the file.
    """
    config.check()
    path = str(path)
    if not os.path.exists(path):
        raise ReaderError("%s: no such bag" % path)
    try:
        return _read_bag(path, config)
    except ReaderError:
        raise
    except Exception as exc:  # rosbags raises ReaderError/AssertionError/struct.error on damaged files
        kind = type(exc).__name__
        raise ReaderError(
            "%s is not a readable ROS 1 bag (truncated or corrupt? %s: %s); re-record it or run `rosbag reindex`"
            % (path, kind, exc)
        ) from None


def _read_bag(path: str, config: ReaderConfig) -> BagSamples:
    with Reader(path) as reader:
        topics = {t: info.msgtype for t, info in reader.topics.items()}
        plan_topic = next((t for t in config.plan_topics if t in topics), None)
        label_topic = config.label_topic or (TOPIC_LABEL if TOPIC_LABEL in topics else TOPIC_CMD)
        want = {"scan": config.scan_topic, "odom": config.odom_topic, "plan": plan_topic, "label": label_topic}
        missing = [name + " (" + (t or " or ".join(config.plan_topics)) + ")" for name, t in want.items()
                   if t is None or t not in topics]
        if missing:
            raise ReaderError("%s lacks required topic(s) %s; it has %s"
                              % (path, ", ".join(missing), ", ".join(sorted(topics)) or "no topics"))
        if TOPIC_JOY in topics:
            want["joy"] = TOPIC_JOY
        if TOPIC_META in topics:
            want["meta"] = TOPIC_META
        if TOPIC_GUIDE in topics and config.use_guide:
            want["guide"] = TOPIC_GUIDE
        for name, topic in want.items():
            if topics[topic] != _EXPECTED_TYPES[name]:
                raise ReaderError("%s: topic %s has type %s, expected %s"
                                  % (path, topic, topics[topic], _EXPECTED_TYPES[name]))
        by_topic = {topic: name for name, topic in want.items()}
        conns = [c for c in reader.connections if c.topic in by_topic]
        data: Dict[str, List[Tuple[float, Any]]] = {name: [] for name in want}
        for conn, ns, raw in reader.messages(connections=conns):
            name = by_topic[conn.topic]
            t = ns * 1e-9
            if name in ("plan", "guide"):
                data[name].append((t, deserialize_path(raw)))
            else:
                data[name].append((t, _TS.deserialize_ros1(raw, conn.msgtype)))
    return _align(path, config, data, label_topic)


def _align(path: str, config: ReaderConfig, data: Dict[str, List[Tuple[float, Any]]], label_topic: str) -> BagSamples:
    meta = None
    if data.get("meta"):
        try:
            meta = BagMeta.from_json(data["meta"][0][1].data)
        except SchemaError as exc:
            raise ReaderError("%s: bad /lics/metadata: %s" % (path, exc)) from None
    scans = data["scan"]
    if not scans:
        raise ReaderError("%s: topic %s has no messages" % (path, config.scan_topic))
    odom_t = np.array([t for t, _ in data["odom"]])
    plan_t = np.array([t for t, _ in data["plan"]])
    label_t = np.array([t for t, _ in data["label"]])
    joy_t = np.array([t for t, _ in data.get("joy", [])])
    scan_t = np.array([t for t, _ in scans])
    for name, arr in (("odom", odom_t), ("plan", plan_t), ("label", label_t), ("joy", joy_t)):
        if arr.size and np.any(np.diff(arr) < 0):
            raise ReaderError("%s: %s messages are not in time order" % (path, name))
    i_odom, i_plan = _latest(odom_t, scan_t), _latest(plan_t, scan_t)
    i_label = _latest(label_t, scan_t + config.label_delay)
    i_joy = _latest(joy_t, scan_t) if joy_t.size else None
    guide_t = np.array([t for t, _ in data.get("guide", [])])
    i_guide = _latest(guide_t, scan_t) if guide_t.size else None
    guides: Dict[int, Path] = {}
    skipped: Counter = Counter()
    out_scan, out_goal, out_act, out_vel, out_t = [], [], [], [], []
    plans: Dict[int, Path] = {}
    beams_in = len(scans[0][1].ranges)
    frames = set()
    for k, (t, msg) in enumerate(scans):
        io, ip, il = int(i_odom[k]), int(i_plan[k]), int(i_label[k])
        if io < 0 or t - odom_t[io] > config.max_odom_age:
            skipped["no_recent_odometry"] += 1
            continue
        if ip < 0:
            skipped["no_plan_yet"] += 1
            continue
        if il < 0 or (t + config.label_delay) - label_t[il] > config.max_label_age:
            skipped["no_recent_label"] += 1
            continue
        if i_joy is not None:
            ij = int(i_joy[k])
            if ij < 0 or not deadman_held(data["joy"][ij][1].buttons, config.teleop):
                skipped["deadman_released"] += 1
                continue
        odom = data["odom"][io][1]
        p = odom.pose.pose
        pose = Pose2D(p.position.x, p.position.y, _yaw(p.orientation))
        if ip not in plans:
            pts, frame = data["plan"][ip][1]
            plans[ip] = Path(pts, frame_id=frame)
            frames.add((frame, odom.header.frame_id))
        plan = plans[ip]
        if i_guide is not None and int(i_guide[k]) >= 0:  # the expert's escape path, while it guided
            ig = int(i_guide[k])
            if ig not in guides:
                gpts, gframe = data["guide"][ig][1]
                guides[ig] = Path(gpts, frame_id=gframe)
            if len(guides[ig]):
                plan = guides[ig]
        try:
            x = model_input(msg.ranges, msg.range_min, msg.range_max, plan, pose, config.spec)
        except FeatureError:
            skipped["empty_scan"] += 1
            continue
        if not x.valid:
            skipped["empty_plan"] += 1
            continue
        lab = data["label"][il][1]
        v, w = float(lab.linear.x), float(lab.angular.z)
        if not (math.isfinite(v) and math.isfinite(w)):
            skipped["non_finite_label"] += 1
            continue
        tw = odom.twist.twist
        out_scan.append(x.scan)
        out_goal.append(x.goal)
        out_act.append((v, w))
        out_vel.append((tw.linear.x, tw.angular.z))
        out_t.append(t)
    for plan_frame, odom_frame in frames:
        if plan_frame and odom_frame and plan_frame.lstrip("/") != odom_frame.lstrip("/"):
            log.warning("%s: plan frame %r differs from odometry frame %r; the local goal assumes they coincide",
                        path, plan_frame, odom_frame)
    if not out_act:
        raise ReaderError("%s: no usable sample out of %d scans (%s)" % (
            path, len(scans), ", ".join("%s: %d" % kv for kv in sorted(skipped.items())) or "?"))
    h = config.spec.beams
    return BagSamples(
        path=path, meta=meta,
        scans=np.stack(out_scan).astype(np.float16).reshape(-1, h),
        goals=np.asarray(out_goal, dtype=np.float32).reshape(-1, 2),
        actions=np.asarray(out_act, dtype=np.float32).reshape(-1, 2),
        velocities=np.asarray(out_vel, dtype=np.float32).reshape(-1, 2),
        stamps=np.asarray(out_t, dtype=np.float64),
        label_topic=label_topic, beams_in=beams_in, skipped=dict(skipped),
    )


# ------------------------------------------------------------------------------------------------- data sets --
@dataclass
class DemoDataset:
    """Samples of many bags, concatenated.

    Attributes:
        scans: (N, H) float16 m.  goals: (N, 2) float32.  actions: (N, 2) float32 SI.  velocities: (N, 2).
        bag_index: (N,) int32 index into ``bags``.
        bags: per bag: name, world, expert, noise σ, max speeds, samples, label topic (plain dicts).
        spec: the input spec the samples were built with.
        skipped_bags: the unreadable bags that were left out: ``{"bag": path, "error": message}``.
    """

    scans: np.ndarray
    goals: np.ndarray
    actions: np.ndarray
    velocities: np.ndarray
    bag_index: np.ndarray
    bags: List[Dict[str, Any]]
    spec: InputSpec
    skipped_bags: List[Dict[str, str]] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.actions.shape[0])

    def action_scale(self) -> Tuple[float, float]:
        """(max_v, max_w) to normalise actions by: the largest limits the bags were recorded with."""
        vs = [b["max_v"] for b in self.bags if b.get("max_v")]
        ws = [b["max_w"] for b in self.bags if b.get("max_w")]
        v = max(vs) if vs else max(float(np.abs(self.actions[:, 0]).max()), 1e-3)
        w = max(ws) if ws else max(float(np.abs(self.actions[:, 1]).max()), 1e-3)
        return float(v), float(w)

    def split(self, val_frac: float, by: str = "world", seed: int = 0) -> Tuple[np.ndarray, np.ndarray]:
        """Train / validation sample indices, splitting whole worlds (or whole bags) so no world is in both.

        With a single group, the validation set is empty.
        """
        if not 0.0 <= val_frac < 1.0:
            raise ReaderError("val_frac=%r must be in [0, 1)" % (val_frac,))
        if by not in ("world", "bag"):
            raise ReaderError("split by %r: use 'world' or 'bag'" % (by,))
        keys = [str(b.get("world") or b["name"]) if by == "world" else b["name"] for b in self.bags]
        groups = sorted(set(keys))
        rng = np.random.default_rng(seed)
        order = [groups[i] for i in rng.permutation(len(groups))]
        n_val = int(round(val_frac * len(groups))) if len(groups) > 1 else 0
        if val_frac > 0 and n_val == 0 and len(groups) > 1:
            n_val = 1
        val_groups = set(order[:n_val])
        val_bags = np.array([k in val_groups for k in keys], dtype=bool)
        is_val = val_bags[self.bag_index] if len(self.bags) else np.zeros(len(self), bool)
        return np.nonzero(~is_val)[0], np.nonzero(is_val)[0]

    def summary(self) -> Dict[str, Any]:
        """Plain-value summary stored in checkpoints."""
        worlds = sorted({str(b.get("world")) for b in self.bags if b.get("world")})
        return {
            "samples": len(self),
            "bags": len(self.bags),
            "worlds": len(worlds),
            "experts": sorted({str(b.get("expert")) for b in self.bags}),
            "noise_sigma": sorted({float(b.get("noise_sigma") or 0.0) for b in self.bags}),
            "label_topics": sorted({str(b.get("label_topic")) for b in self.bags}),
            "beams": int(self.spec.beams),
            "action_scale": list(self.action_scale()),
            "bag_names": [b["name"] for b in self.bags][:2000],
        }

    @classmethod
    def concat(cls, parts: Sequence[DemoDataset], names: Optional[Sequence[str]] = None) -> DemoDataset:
        """One data set of several (e.g. demonstrations recorded with the A* and with the static plan).

        Every part must have the same input spec. Bag names get ``names[i] + '/'`` in front (default: the part's
        index) so they stay unique; a world keeps its name, so a split by world holds it out of every part.
        """
        if not parts:
            raise ReaderError("no data sets to concatenate")
        spec = parts[0].spec
        for i, p in enumerate(parts[1:], 1):
            if asdict(p.spec) != asdict(spec):
                raise ReaderError("data set %d has input spec %s, data set 0 has %s; rebuild them with the same "
                                  "--beams/--laser-clip/--lookahead" % (i, asdict(p.spec), asdict(spec)))
        if len(parts) == 1:
            return parts[0]
        skipped = [s for p in parts for s in p.skipped_bags]
        names = list(names) if names is not None else [str(i) for i in range(len(parts))]
        bags: List[Dict[str, Any]] = []
        index = []
        for name, p in zip(names, parts):
            index.append(p.bag_index.astype(np.int32) + len(bags))
            bags += [{**b, "name": "%s/%s" % (name, b["name"])} for b in p.bags]
        return cls(scans=np.concatenate([p.scans for p in parts]), goals=np.concatenate([p.goals for p in parts]),
                   actions=np.concatenate([p.actions for p in parts]),
                   velocities=np.concatenate([p.velocities for p in parts]), bag_index=np.concatenate(index),
                   bags=bags, spec=spec, skipped_bags=skipped)

    def save(self, path: str, key: str = "") -> None:
        """Writes the cache ``.npz`` (write-then-rename)."""
        d = os.path.dirname(os.path.abspath(path))
        os.makedirs(d, exist_ok=True)
        tmp = path + ".part.npz"
        info = {"bags": self.bags, "spec": asdict(self.spec), "key": key, "reader_version": READER_VERSION,
                "skipped_bags": self.skipped_bags}
        np.savez(tmp, scans=self.scans, goals=self.goals, actions=self.actions, velocities=self.velocities,
                 bag_index=self.bag_index, info=np.array(json.dumps(info)))
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: str) -> Tuple[DemoDataset, str]:
        """Reads a cache written by :meth:`save`; returns the dataset and its key."""
        try:
            with np.load(path, allow_pickle=False) as z:
                info = json.loads(str(z["info"]))
                ds = cls(z["scans"], z["goals"], z["actions"], z["velocities"], z["bag_index"], info["bags"],
                         InputSpec(**info["spec"]), list(info.get("skipped_bags") or []))
        except (OSError, KeyError, ValueError, TypeError) as exc:
            raise ReaderError("%s is not a readable LiCS dataset file: %s" % (path, exc)) from None
        return ds, str(info.get("key", ""))


def find_bags(data: str) -> List[str]:
    """The ``.bag`` files under a directory (recursively, sorted), or the file itself."""
    if os.path.isfile(data):
        return [data]
    if not os.path.isdir(data):
        raise ReaderError("%s: no such directory or bag" % data)
    out = []
    for root, _, files in os.walk(data):
        out += [os.path.join(root, f) for f in files if f.endswith(".bag")]
    return sorted(out)


def _bag_info(s: BagSamples, root: str) -> Dict[str, Any]:
    m = s.meta
    name = os.path.relpath(s.path, root) if root else os.path.basename(s.path)
    return {
        "name": name,
        "world": (m.world if m and m.world else None),
        "expert": (m.expert if m else ("joystick" if s.label_topic == TOPIC_CMD else "unknown")),
        "noise_sigma": (m.noise_sigma if m else 0.0),
        "max_v": (m.max_v if m else None),
        "max_w": (m.max_w if m else None),
        "label_topic": s.label_topic,
        "samples": len(s),
        "beams_in": s.beams_in,
        "skipped": s.skipped,
    }


def read_bags(paths: Sequence[str], config: ReaderConfig = ReaderConfig(), root: str = "", workers: int = 1,
              strict: bool = False, progress: bool = False, skip_bad: Optional[bool] = None,
              executor: Optional[Any] = None) -> DemoDataset:
    """Reads bags into one :class:`DemoDataset`.

    An unreadable bag (truncated, corrupt, a required topic missing, no usable sample) is skipped with a warning
    that names it; the dataset's ``skipped_bags`` lists them and one warning gives the count.

    Args:
        paths: bag files.
        config: reader settings.
        root: names in ``bags`` are relative to it.
        workers: processes (bags are independent).
        strict: raise on the first unreadable bag instead of skipping it.
        progress: a tqdm bar on stderr.
        skip_bad: older spelling of ``not strict`` (when given, it wins).
        executor: an :class:`lics.executor.Executor` (e.g. a Ray cluster whose nodes see ``paths``) that reads
            the bags instead of ``workers`` local processes; the result is the same, in the order of ``paths``.

    Raises:
        ReaderError: no bag gave samples, or (``strict``) a bag is unreadable.
    """
    config.check()
    if skip_bad is not None:
        strict = not skip_bad
    if not paths:
        raise ReaderError("no bags to read")
    jobs = [(p, config) for p in paths]
    reader = _SafeReader(not strict)
    if executor is not None:
        ordered: List[Any] = [None] * len(jobs)
        for i, r in _consume_iter(executor.run(reader, jobs), len(jobs), progress):
            ordered[i] = r
        results = ordered
    elif workers > 1 and len(jobs) > 1:
        import multiprocessing as mp

        with mp.get_context("fork").Pool(workers) as pool:
            results = _consume(pool.imap(reader, jobs, chunksize=4), len(jobs), progress)
    else:
        results = _consume(map(reader, jobs), len(jobs), progress)
    skipped = [{"bag": str(p), "error": r} for p, r in zip(paths, results) if isinstance(r, str)]
    good = [r for r in results if isinstance(r, BagSamples)]
    if not good:
        raise ReaderError("none of the %d bags gave samples: %s" % (len(jobs), "; ".join(
            s["error"] for s in skipped[:3])))
    if skipped:
        log.warning("skipped %d of %d bags (unreadable, named above); %d bags read%s", len(skipped), len(jobs),
                    len(good), "" if strict else "; --strict makes this an error")
    h = config.spec.beams
    return DemoDataset(
        scans=np.concatenate([r.scans for r in good]).reshape(-1, h),
        goals=np.concatenate([r.goals for r in good]),
        actions=np.concatenate([r.actions for r in good]),
        velocities=np.concatenate([r.velocities for r in good]),
        bag_index=np.concatenate([np.full(len(r), i, dtype=np.int32) for i, r in enumerate(good)]),
        bags=[_bag_info(r, root) for r in good],
        spec=config.spec,
        skipped_bags=skipped,
    )


class _SafeReader:
    """A picklable ``job -> BagSamples`` (or the error text when ``skip_bad``)."""

    def __init__(self, skip_bad: bool) -> None:
        self.skip_bad = skip_bad

    def __call__(self, job: Tuple[str, ReaderConfig]) -> Any:
        try:
            return read_bag(*job)
        except ReaderError as exc:
            if not self.skip_bad:
                raise
            log.warning("skipping an unreadable bag: %s", exc)
            return str(exc)


def _consume_iter(it: Any, total: int, progress: bool) -> Any:
    if progress:
        from tqdm import tqdm

        return tqdm(it, total=total, desc="bags", unit="bag", dynamic_ncols=True)
    return it


def _consume(it: Any, total: int, progress: bool) -> List[Any]:
    if progress:
        from tqdm import tqdm

        it = tqdm(it, total=total, desc="bags", unit="bag", dynamic_ncols=True)
    return list(it)


def cache_key(paths: Sequence[str], config: ReaderConfig) -> str:
    """sha1 over the bag files (name, size, mtime) and the reader settings."""
    h = hashlib.sha1()
    h.update(json.dumps(config.key(), sort_keys=True, default=str).encode())
    for p in sorted(paths):
        st = os.stat(p)
        h.update(("%s|%d|%d\n" % (os.path.abspath(p), st.st_size, int(st.st_mtime_ns))).encode())
    return h.hexdigest()


def load_dataset(data: str, config: ReaderConfig = ReaderConfig(), cache: Optional[str] = "auto",
                 workers: int = 1, strict: bool = False, progress: bool = False,
                 skip_bad: Optional[bool] = None) -> DemoDataset:
    """A dataset from a ``.npz`` cache file, a bag, or a directory of bags (cached).

    Args:
        data: ``.npz`` written by ``lics dataset``, a ``.bag``, or a directory searched for ``.bag`` files.
        config: reader settings (ignored for a ``.npz``, which carries its own spec).
        cache: ``auto`` = ``DIR/.cache/dataset-KEY.npz``; a path; or ``None`` for no cache.
        workers: reader processes.
        strict: fail on an unreadable bag instead of skipping it (see :func:`read_bags`).
        progress: a progress bar.
        skip_bad: older spelling of ``not strict`` (when given, it wins).
    """
    if skip_bad is not None:
        strict = not skip_bad
    if str(data).endswith(".npz"):
        return DemoDataset.load(data)[0]
    paths = find_bags(data)
    if not paths:
        raise ReaderError("%s holds no .bag files (record some with `lics record --out %s`)" % (data, data))
    key = cache_key(paths, config)
    root = data if os.path.isdir(data) else os.path.dirname(data)
    if cache == "auto":
        cache = os.path.join(root, ".cache", "dataset-%s.npz" % key[:16]) if os.path.isdir(data) else None
    if cache and os.path.exists(cache):
        ds, got = DemoDataset.load(cache)
        if got == key and not (strict and ds.skipped_bags):
            log.info("dataset: %d samples from cache %s", len(ds), cache)
            if ds.skipped_bags:
                log.warning("the cached dataset %s leaves out %d unreadable bags: %s", cache, len(ds.skipped_bags),
                            ", ".join(s["bag"] for s in ds.skipped_bags[:5]))
            return ds
        log.info("dataset cache %s is stale; re-reading %d bags", cache, len(paths))
    ds = read_bags(paths, config, root=root, workers=workers, strict=strict, progress=progress)
    if cache:
        try:
            ds.save(cache, key=key)
        except OSError as exc:  # a read-only data folder: work without the cache
            log.warning("cannot write the dataset cache %s (%s); continuing without it", cache, exc)
    return ds

"""Writing demonstration bags (ROS 1, ``rosbags``), uncompressed or BZ2, atomically.

Debian's ``rosbag`` cannot decompress rosbags' LZ4 chunks (ROS_ON_DEBIAN.md gotcha 6), so only ``none`` and
``bz2`` are offered. A bag is written to ``NAME.part`` and renamed when closed, so an interrupted recording never
leaves a half-written ``.bag`` behind and a re-run can trust every ``.bag`` it finds.
"""

from __future__ import annotations

import math
import os
from typing import Any, Dict, Iterable, Optional, Sequence

import numpy as np
from rosbags.rosbag1 import Writer
from rosbags.typesys import Stores, get_typestore

from lics.data.schema import (
    FRAME_BASE,
    FRAME_LASER,
    FRAME_ODOM,
    TOPIC_CMD,
    TOPIC_GUIDE,
    TOPIC_JOY,
    TOPIC_LABEL,
    TOPIC_META,
    TOPIC_ODOM,
    TOPIC_PLAN,
    TOPIC_SCAN,
    TOPIC_TYPES,
    BagMeta,
)
from lics.types import Action, Path, Pose2D, Scan

__all__ = ["COMPRESSIONS", "BagWriter", "WriterError", "serialize_path", "to_ns", "write_trial_bag"]

COMPRESSIONS = ("none", "bz2")

_TYPESTORE = get_typestore(Stores.ROS1_NOETIC)
_T = _TYPESTORE.types
_Time = _T["builtin_interfaces/msg/Time"]
_Header = _T["std_msgs/msg/Header"]
_LaserScan = _T["sensor_msgs/msg/LaserScan"]
_Odometry = _T["nav_msgs/msg/Odometry"]
_PoseWithCov = _T["geometry_msgs/msg/PoseWithCovariance"]
_TwistWithCov = _T["geometry_msgs/msg/TwistWithCovariance"]
_Pose = _T["geometry_msgs/msg/Pose"]
_Point = _T["geometry_msgs/msg/Point"]
_Quat = _T["geometry_msgs/msg/Quaternion"]
_Twist = _T["geometry_msgs/msg/Twist"]
_Vector3 = _T["geometry_msgs/msg/Vector3"]
_Joy = _T["sensor_msgs/msg/Joy"]
_String = _T["std_msgs/msg/String"]
_ZERO36 = np.zeros(36, dtype=np.float64)
_EMPTY_F32 = np.zeros(0, dtype=np.float32)


class WriterError(RuntimeError):
    """A bag that cannot be written (bad path, bad compression, closed writer)."""


def typestore():
    """The ROS 1 Noetic type store used for every message (shared with the reader)."""
    return _TYPESTORE


def to_ns(t: float) -> int:
    """Seconds -> integer nanoseconds (bag and header times)."""
    if not math.isfinite(t) or t < 0:
        raise WriterError("time %r s cannot be stored in a ROS 1 bag (must be finite and >= 0)" % (t,))
    return int(round(t * 1e9))


def _header(seq: int, ns: int, frame: str):
    return _Header(seq=seq, stamp=_Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id=frame)


def _yaw_quat(yaw: float):
    return _Quat(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))


def serialize_path(points: np.ndarray, ns: int, frame: str = FRAME_ODOM, seq: int = 0) -> bytes:
    """ROS 1 serialisation of a ``nav_msgs/Path`` (``points`` (n, 2), m), byte-identical to rosbags'.

    Built with one numpy structured array instead of n message objects: a 500-point plan takes ~30 µs instead of
    ~5 ms. Each pose's yaw points along the path (to the next point; the last keeps the previous yaw), as
    move_base's GlobalPlanner publishes it.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    n = pts.shape[0]
    fid = frame.encode()
    sec, nsec = ns // 1_000_000_000, ns % 1_000_000_000
    head = np.array([seq, sec, nsec, len(fid)], dtype="<u4").tobytes() + fid
    rec = np.dtype([("seq", "<u4"), ("sec", "<u4"), ("nsec", "<u4"), ("flen", "<u4"), ("fid", "S%d" % len(fid)),
                    ("pose", "<f8", (7,))]) if fid else np.dtype(
        [("seq", "<u4"), ("sec", "<u4"), ("nsec", "<u4"), ("flen", "<u4"), ("pose", "<f8", (7,))])
    arr = np.zeros(n, dtype=rec)
    arr["sec"], arr["nsec"], arr["flen"] = sec, nsec, len(fid)
    if fid:
        arr["fid"] = fid
    if n:
        d = np.diff(pts, axis=0)
        yaw = np.arctan2(d[:, 1], d[:, 0]) if n > 1 else np.zeros(0)
        yaw = np.concatenate([yaw, yaw[-1:] if n > 1 else np.zeros(1)])
        pose = arr["pose"]
        pose[:, 0:2] = pts
        pose[:, 5] = np.sin(0.5 * yaw)
        pose[:, 6] = np.cos(0.5 * yaw)
        arr["pose"] = pose
    return head + np.array([n], dtype="<u4").tobytes() + arr.tobytes()


class BagWriter:
    """A demonstration bag being written; use as a context manager.

    Example::

        with BagWriter("out/world_012_s3.bag") as bag:
            bag.metadata(0.0, meta)
            bag.scan(t, scan); bag.odometry(t, pose, vel); bag.twist(TOPIC_CMD, t, cmd)

    On a clean exit the bag is closed and renamed into place; on an exception the partial file is deleted.
    """

    def __init__(self, path: str, compression: str = "none", overwrite: bool = False) -> None:
        if compression not in COMPRESSIONS:
            raise WriterError(
                "compression %r is not supported; use one of %s (Debian's rosbag cannot read rosbags' LZ4)"
                % (compression, ", ".join(COMPRESSIONS))
            )
        self.path = str(path)
        if os.path.exists(self.path) and not overwrite:
            raise WriterError("%s exists already; not overwriting" % self.path)
        self.tmp = self.path + ".part"
        self.compression = compression
        self._writer: Optional[Writer] = None
        self._conns: Dict[str, Any] = {}
        self._seq: Dict[str, int] = {}

    def open(self) -> BagWriter:
        d = os.path.dirname(os.path.abspath(self.path))
        os.makedirs(d, exist_ok=True)
        if os.path.exists(self.tmp):
            os.remove(self.tmp)  # leftover of an interrupted run
        w = Writer(self.tmp)
        if self.compression == "bz2":
            w.set_compression(Writer.CompressionFormat.BZ2)
        w.open()
        self._writer = w
        return self

    def close(self) -> None:
        """Writes the index and renames ``NAME.part`` to ``NAME``."""
        if self._writer is None:
            raise WriterError("%s: close() on a bag that is not open" % self.path)
        self._writer.close()
        self._writer = None
        os.replace(self.tmp, self.path)

    def abort(self) -> None:
        """Drops the partial bag."""
        if self._writer is not None:
            self._writer.abort()
            self._writer = None
        if os.path.exists(self.tmp):
            os.remove(self.tmp)

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            try:
                self.close()
            except BaseException:
                self.abort()
                raise
        else:
            self.abort()
        return False

    # -- raw -------------------------------------------------------------------------------------------------------
    def write_raw(self, topic: str, msgtype: str, ns: int, data: bytes) -> None:
        """Writes already serialised ROS 1 bytes of ``msgtype`` on ``topic`` at bag time ``ns``."""
        if self._writer is None:
            raise WriterError("%s: write on a bag that is not open" % self.path)
        conn = self._conns.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, msgtype, typestore=_TYPESTORE, callerid="/lics_record")
            self._conns[topic] = conn
        elif conn.msgtype != msgtype:
            raise WriterError("%s: topic %s already holds %s, not %s" % (self.path, topic, conn.msgtype, msgtype))
        self._writer.write(conn, ns, data)

    def write_msg(self, topic: str, msgtype: str, ns: int, msg: Any) -> None:
        self.write_raw(topic, msgtype, ns, bytes(_TYPESTORE.serialize_ros1(msg, msgtype)))

    def _next_seq(self, topic: str) -> int:
        s = self._seq.get(topic, 0)
        self._seq[topic] = s + 1
        return s

    # -- typed -----------------------------------------------------------------------------------------------------
    def scan(self, t: float, scan: Scan, topic: str = TOPIC_SCAN, frame: str = FRAME_LASER,
             scan_time: float = 0.0) -> None:
        """``sensor_msgs/LaserScan`` (no-return beams keep ``inf``, as the driver reports them)."""
        ns = to_ns(t)
        spec = scan.spec
        msg = _LaserScan(
            header=_header(self._next_seq(topic), ns, frame),
            angle_min=float(spec.angle_min), angle_max=float(spec.angle_max),
            angle_increment=float(spec.angle_increment), time_increment=0.0, scan_time=float(scan_time),
            range_min=float(spec.range_min), range_max=float(spec.range_max),
            ranges=np.asarray(scan.ranges, dtype=np.float32), intensities=_EMPTY_F32,
        )
        self.write_msg(topic, TOPIC_TYPES[TOPIC_SCAN], ns, msg)

    def odometry(self, t: float, pose: Pose2D, velocity: Action, topic: str = TOPIC_ODOM) -> None:
        """``nav_msgs/Odometry`` odom -> base_link, twist in base_link."""
        ns = to_ns(t)
        msg = _Odometry(
            header=_header(self._next_seq(topic), ns, FRAME_ODOM), child_frame_id=FRAME_BASE,
            pose=_PoseWithCov(pose=_Pose(position=_Point(x=float(pose.x), y=float(pose.y), z=0.0),
                                         orientation=_yaw_quat(float(pose.yaw))), covariance=_ZERO36),
            twist=_TwistWithCov(twist=_Twist(linear=_Vector3(x=float(velocity.v), y=0.0, z=0.0),
                                             angular=_Vector3(x=0.0, y=0.0, z=float(velocity.w))),
                                covariance=_ZERO36),
        )
        self.write_msg(topic, TOPIC_TYPES[TOPIC_ODOM], ns, msg)

    def plan(self, t: float, path: Path, topic: str = TOPIC_PLAN) -> None:
        """``nav_msgs/Path`` in the plan's frame."""
        ns = to_ns(t)
        data = serialize_path(path.points, ns, path.frame_id or FRAME_ODOM, self._next_seq(topic))
        self.write_raw(topic, "nav_msgs/msg/Path", ns, data)

    def twist(self, topic: str, t: float, action: Action) -> None:
        """``geometry_msgs/Twist`` (``/cmd_vel``, ``/lics/expert_cmd``)."""
        msg = _Twist(linear=_Vector3(x=float(action.v), y=0.0, z=0.0),
                     angular=_Vector3(x=0.0, y=0.0, z=float(action.w)))
        self.write_msg(topic, "geometry_msgs/msg/Twist", to_ns(t), msg)

    def joy(self, t: float, axes: Sequence[float], buttons: Sequence[int], topic: str = TOPIC_JOY) -> None:
        """``sensor_msgs/Joy``."""
        ns = to_ns(t)
        msg = _Joy(header=_header(self._next_seq(topic), ns, "joy"), axes=np.asarray(axes, dtype=np.float32),
                   buttons=np.asarray(buttons, dtype=np.int32))
        self.write_msg(topic, "sensor_msgs/msg/Joy", ns, msg)

    def metadata(self, t: float, meta: BagMeta, topic: str = TOPIC_META) -> None:
        """The ``/lics/metadata`` ``std_msgs/String`` (BagMeta as JSON)."""
        self.write_msg(topic, "std_msgs/msg/String", to_ns(t), _String(data=meta.to_json()))


def write_trial_bag(path: str, steps: Iterable[Any], meta: BagMeta, compression: str = "none",
                    plan_topic: str = TOPIC_PLAN) -> int:
    """Writes one trial's :class:`lics.barn.StepRecord` sequence as a demonstration bag; returns the step count.

    Per step ``t``: ``/front/scan``, ``/odometry/filtered``, ``/lics/expert_cmd`` (``record.command``, the label),
    ``/cmd_vel`` (``record.executed``); the plan whenever it changed; ``/lics/guide_plan`` whenever the expert's
    guide (``record.guide``) changed, an empty path when it ends. The metadata message is stamped at the first
    step.
    """
    steps = list(steps)
    if not steps:
        raise WriterError("%s: a trial with no steps cannot be written" % path)
    with BagWriter(path, compression=compression) as bag:
        bag.metadata(float(steps[0].t), meta)
        last_plan: Any = None
        last_guide: Any = None
        for rec in steps:
            t = float(rec.t)
            bag.scan(t, rec.scan)
            bag.odometry(t, rec.pose, rec.velocity)
            plan = rec.plan
            if plan is not None and plan is not last_plan and (
                last_plan is None or not np.array_equal(np.asarray(plan.points), np.asarray(last_plan.points))
            ):
                bag.plan(t, plan, topic=plan_topic)
            if plan is not None:
                last_plan = plan
            guide = getattr(rec, "guide", None)
            if guide is not None and (last_guide is None
                                      or not np.array_equal(np.asarray(guide.points), np.asarray(last_guide.points))):
                bag.plan(t, guide, topic=TOPIC_GUIDE)
            elif guide is None and last_guide is not None:
                bag.plan(t, Path(np.zeros((0, 2))), topic=TOPIC_GUIDE)
            last_guide = guide
            bag.twist(TOPIC_LABEL, t, rec.command)
            bag.twist(TOPIC_CMD, t, rec.executed)
    return len(steps)

"""What a demonstration bag holds: topics, message types, frames and the metadata record.

One ROS 1 bag per trial (DESIGN.md §5). Message types are the real ROS 1 ones (``sensor_msgs/LaserScan`` …),
with their Noetic MD5 sums, so ``rosbag`` / ``rqt_bag`` / ``rosbag play`` on a ROS machine read them as
recorded on a robot. Times are simulated time in integer nanoseconds; every message's bag time equals its header
stamp (Twist has no header: its bag time is the stamp of the scan it answers).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Dict, Optional, Tuple

__all__ = [
    "ALL_TOPICS",
    "BagMeta",
    "SchemaError",
    "TOPIC_CMD",
    "TOPIC_GUIDE",
    "TOPIC_JOY",
    "TOPIC_LABEL",
    "TOPIC_META",
    "TOPIC_ODOM",
    "TOPIC_PLAN",
    "TOPIC_PLAN_ALTERNATIVES",
    "TOPIC_SCAN",
    "TOPIC_TYPES",
    "FRAME_BASE",
    "FRAME_LASER",
    "FRAME_ODOM",
    "META_SCHEMA",
]

TOPIC_SCAN = "/front/scan"
TOPIC_ODOM = "/odometry/filtered"
TOPIC_PLAN = "/move_base/GlobalPlanner/plan"
# move_base's planner topic depends on the plugin; a real-robot bag may carry any of these.
TOPIC_PLAN_ALTERNATIVES = (TOPIC_PLAN, "/move_base/NavfnROS/plan", "/move_base/TrajectoryPlannerROS/global_plan")
TOPIC_LABEL = "/lics/expert_cmd"  # the expert's optimal action: the training label
TOPIC_CMD = "/cmd_vel"  # what was executed (label + noise, or the joystick's command)
TOPIC_JOY = "/joy"
TOPIC_META = "/lics/metadata"  # one std_msgs/String holding BagMeta as JSON
# The plan the expert actually followed while its escape memory guided (lics.experts.escape); an empty Path
# means "the global plan again". Optional: the reader computes the local goal from it while it is non-empty.
TOPIC_GUIDE = "/lics/guide_plan"

TOPIC_TYPES: Dict[str, str] = {
    TOPIC_SCAN: "sensor_msgs/msg/LaserScan",
    TOPIC_ODOM: "nav_msgs/msg/Odometry",
    TOPIC_PLAN: "nav_msgs/msg/Path",
    TOPIC_LABEL: "geometry_msgs/msg/Twist",
    TOPIC_CMD: "geometry_msgs/msg/Twist",
    TOPIC_JOY: "sensor_msgs/msg/Joy",
    TOPIC_META: "std_msgs/msg/String",
    TOPIC_GUIDE: "nav_msgs/msg/Path",
}
ALL_TOPICS: Tuple[str, ...] = tuple(TOPIC_TYPES)

FRAME_ODOM = "odom"
FRAME_BASE = "base_link"
FRAME_LASER = "front_laser"

META_SCHEMA = "lics-demo-bag/1"


class SchemaError(ValueError):
    """Metadata that does not describe a demonstration bag."""


@dataclass(frozen=True)
class BagMeta:
    """Metadata of one demonstration (stored as JSON in the ``/lics/metadata`` message).

    Attributes:
        source: ``sim`` (recorded in the package's simulator), ``teleop`` (joystick) or ``robot``.
        expert: the policy that produced the label (``fsmt``, ``dwa``, ``goal``, ``joystick``).
        label_topic: the topic holding the label (``/lics/expert_cmd``, or ``/cmd_vel`` for teleop).
        world: world name (``world_12``, ``gen_00003``); ``world_index`` its index, or None.
        noise_sigma: σ of the Gaussian noise added to the executed v and ω (m/s and rad/s).
        max_v, max_w: the trial's limits (m/s, rad/s); the label never exceeds them.
        lookahead: L used by the expert, m.
        planner: global planner (``astar``, ``static``, ``move_base``).
        seed: trial seed.
        success, collided, timeout, time, nav_metric: the trial's outcome (BARN metrics).
        steps: control steps recorded.
        extra: anything else (free-form, plain values).
    """

    source: str = "sim"
    expert: str = "fsmt"
    label_topic: str = TOPIC_LABEL
    world: str = ""
    world_index: Optional[int] = None
    noise_sigma: float = 0.0
    max_v: float = 2.0
    max_w: float = 3.14
    lookahead: float = 2.0
    planner: str = "astar"
    seed: int = 0
    success: Optional[bool] = None
    collided: Optional[bool] = None
    timeout: Optional[bool] = None
    time: Optional[float] = None
    nav_metric: Optional[float] = None
    steps: int = 0
    extra: Dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> str:
        d = asdict(self)
        d["schema"] = META_SCHEMA
        return json.dumps(d, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> BagMeta:
        """Parses :meth:`to_json` output; unknown keys go to ``extra`` (forward compatible)."""
        try:
            d = json.loads(text)
        except ValueError as exc:
            raise SchemaError("metadata is not JSON: %s" % exc) from None
        if not isinstance(d, dict):
            raise SchemaError("metadata JSON is a %s, expected an object" % type(d).__name__)
        d.pop("schema", None)
        known = {f.name for f in fields(cls)}
        extra = dict(d.get("extra") or {})
        extra.update({k: v for k, v in d.items() if k not in known})
        kw = {k: v for k, v in d.items() if k in known and k != "extra"}
        return cls(extra=extra, **kw)

"""``noise_injector``: executed command = expert command + N(0, σ²) on v and ω, clipped to the limits.

The recording launches route the expert's (or the joystick's) command on ``/lics/expert_cmd`` (the label)
through this node to ``/cmd_vel`` (what the robot executes), as the paper records its demonstrations: the data
then covers the near-collision states a perfect expert never visits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from lics.types import Action

__all__ = ["NoiseConfig", "NoiseError", "NoiseInjector", "NoiseInjectorNode", "main"]


class NoiseError(ValueError):
    """Invalid noise parameters."""


@dataclass(frozen=True)
class NoiseConfig:
    """Parameters of ``noise_injector`` (private namespace).

    Attributes:
        sigma: σ of the Gaussian noise on v (m/s) and ω (rad/s) (DESIGN §5: 0.25).
        seed: seed of the noise generator.
        max_v, max_w: the executed command is clipped to ±these, m/s and rad/s.
        input_topic: the expert's command (the label).
        output_topic: the executed command.
    """

    sigma: float = 0.25
    seed: int = 0
    max_v: float = 2.0
    max_w: float = 3.14
    input_topic: str = "/lics/expert_cmd"
    output_topic: str = "/cmd_vel"

    def check(self) -> NoiseConfig:
        if not (math.isfinite(self.sigma) and self.sigma >= 0):
            raise NoiseError("noise_injector ~sigma=%r must be >= 0" % (self.sigma,))
        for name in ("max_v", "max_w"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise NoiseError("noise_injector ~%s=%r must be a positive finite number" % (name, val))
        if not self.input_topic or not self.output_topic or self.input_topic == self.output_topic:
            raise NoiseError("noise_injector needs two different topics, got %r -> %r"
                             % (self.input_topic, self.output_topic))
        return self


class NoiseInjector:
    """Seeded ``executed = clip(command + N(0, σ²))`` (one independent draw for v and one for ω)."""

    def __init__(self, config: NoiseConfig) -> None:
        self.config = config.check()
        self.rng = np.random.default_rng(config.seed)

    def apply(self, cmd: Action) -> Action:
        cfg = self.config
        v, w = float(cmd.v), float(cmd.w)
        if not (math.isfinite(v) and math.isfinite(w)):
            return Action(0.0, 0.0)
        if cfg.sigma > 0:
            nv, nw = self.rng.normal(0.0, cfg.sigma, 2)
            v, w = v + float(nv), w + float(nw)
        return Action(min(max(v, -cfg.max_v), cfg.max_v), min(max(w, -cfg.max_w), cfg.max_w))


class NoiseInjectorNode:  # pragma: no cover - exercised by the recording rostest
    def __init__(self, config: NoiseConfig) -> None:
        import rospy
        from geometry_msgs.msg import Twist

        self.rospy = rospy
        self.injector = NoiseInjector(config)
        self.pub = rospy.Publisher(config.output_topic, Twist, queue_size=1, tcp_nodelay=True)
        rospy.Subscriber(config.input_topic, Twist, self._on_cmd, queue_size=1, tcp_nodelay=True)
        rospy.loginfo("noise_injector: %s + N(0, %.3f^2) -> %s", config.input_topic, config.sigma,
                      config.output_topic)

    def _on_cmd(self, msg) -> None:
        from lics.ros.convert import action_to_twist, twist_to_action

        self.pub.publish(action_to_twist(self.injector.apply(twist_to_action(msg))))


def main(argv: Optional[list] = None) -> int:  # pragma: no cover - the nodes/noise_injector entry point
    import rospy

    from lics.ros.params import ParamError, load_config, rospy_getter

    rospy.init_node("noise_injector", argv=argv)
    try:
        cfg = load_config(NoiseConfig, rospy_getter("~"))
    except ParamError as exc:
        rospy.logfatal("noise_injector: %s", exc)
        return 1
    NoiseInjectorNode(cfg)
    rospy.spin()
    return 0

"""Thin ROS adapters: message conversions and node classes (the only rospy importers)."""

from __future__ import annotations

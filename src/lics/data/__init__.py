"""Demonstration bags: schema, writer and reader (rosbags)."""

from __future__ import annotations

"""Torch side of LiCS: models, dataset, trainer, checkpoint policy and export."""

from __future__ import annotations

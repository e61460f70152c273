"""Training tensors from a :class:`lics.data.reader.DemoDataset`, and a fast in-memory batch iterator.

Samples are small (a 720-beam float16 scan, a goal, an action), so the whole data set lives in memory as
tensors and batches are gathered by index: no ``DataLoader`` workers, no per-sample Python.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator, Optional, Tuple

import numpy as np
import torch

from lics.data.reader import DemoDataset

__all__ = ["DatasetError", "TensorData", "batches", "synthetic_dataset"]


class DatasetError(ValueError):
    """A data set that cannot be trained on (empty, wrong beam count, non-finite values)."""


@dataclass
class TensorData:
    """Inputs and normalised targets on one device.

    Attributes:
        scans: (N, H) float16 m (converted to float32 per batch).
        goals: (N, 2) float32.
        targets: (N, 2) float32 ``(v / max_v, ω / max_w)``.
    """

    scans: torch.Tensor
    goals: torch.Tensor
    targets: torch.Tensor

    def __len__(self) -> int:
        return int(self.targets.shape[0])

    @classmethod
    def from_dataset(cls, ds: DemoDataset, scale: Tuple[float, float], index: Optional[np.ndarray] = None,
                     device: str = "cpu") -> TensorData:
        """Selects ``index`` (all samples when None) and normalises actions by ``scale`` = (max_v, max_w)."""
        idx = np.arange(len(ds)) if index is None else np.asarray(index)
        scans = np.ascontiguousarray(ds.scans[idx], dtype=np.float16)
        goals = np.ascontiguousarray(ds.goals[idx], dtype=np.float32)
        targets = (np.asarray(ds.actions[idx], dtype=np.float32) / np.array(scale, dtype=np.float32))
        for name, arr in (("scans", scans), ("goals", goals), ("actions", targets)):
            if arr.size and not np.all(np.isfinite(arr)):
                raise DatasetError("data set has non-finite %s" % name)
        return cls(torch.from_numpy(scans).to(device), torch.from_numpy(goals).to(device),
                   torch.from_numpy(np.ascontiguousarray(targets)).to(device))


def batches(data: TensorData, batch: int, shuffle: bool, generator: Optional[torch.Generator] = None,
            drop_last: bool = False) -> Iterator[Tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
    """Yields ``(scan (b, H) float32, goal (b, 2), target (b, 2))`` batches."""
    n = len(data)
    order = torch.randperm(n, generator=generator) if shuffle else torch.arange(n)
    order = order.to(data.scans.device)
    stop = n - (n % batch) if drop_last and n >= batch else n
    for i in range(0, stop, batch):
        idx = order[i:i + batch]
        yield (data.scans.index_select(0, idx).float(), data.goals.index_select(0, idx),
               data.targets.index_select(0, idx))


def synthetic_dataset(n: int, beams: int = 720, seed: int = 0, worlds: int = 4) -> DemoDataset:
    """A learnable synthetic data set (for benchmarks and tests that must not depend on the simulator).

    The "expert" turns toward the goal and slows down when the front of the scan is close.
    """
    from lics.data.features import InputSpec

    rng = np.random.default_rng(seed)
    scans = np.clip(rng.gamma(2.0, 1.5, size=(n, beams)), 0.1, 5.0).astype(np.float32)
    ang = rng.uniform(-np.pi, np.pi, n)
    goals = np.stack([np.cos(ang), np.sin(ang)], 1).astype(np.float32)
    front = scans[:, beams * 2 // 5: beams * 3 // 5].min(axis=1)
    v = np.clip(front / 2.5, 0.0, 1.0) * 2.0 * np.maximum(np.cos(ang), 0.0)
    w = np.clip(2.0 * ang, -3.14, 3.14)
    actions = np.stack([v, w], 1).astype(np.float32)
    per = max(1, n // worlds)
    bag_index = np.minimum(np.arange(n) // per, worlds - 1).astype(np.int32)
    bags = [{"name": "synthetic_%d.bag" % i, "world": "synthetic_%d" % i, "expert": "synthetic", "noise_sigma": 0.0,
             "max_v": 2.0, "max_w": 3.14, "label_topic": "/lics/expert_cmd", "samples": int((bag_index == i).sum())}
            for i in range(worlds)]
    return DemoDataset(scans.astype(np.float16), goals, actions, np.zeros_like(actions), bag_index, bags,
                       InputSpec(beams=beams))

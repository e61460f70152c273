"""Splits of a world folder (``test50``, ``train``, ``all``, ``dynabarn``, lists and ranges) and iterating over them."""

from __future__ import annotations

import logging
import os
import re
from typing import Iterable, List, Optional, Sequence, Union

from lics.world.barn_files import find_world_indices, load_world
from lics.world.dynabarn import DYNABARN_INDICES
from lics.world.model import (
    PathLike,
    World,
    WorldError,
)

log = logging.getLogger("lics.world")


# ----------------------------------------------------------------------------------------------------------
# Splits


def split_indices(split: Union[str, Sequence[int]], folder: Optional[PathLike] = None) -> List[int]:
    """World indices of a split.

    Args:
        split: ``"test50"`` (0, 6, …, 294: the harness's test set), ``"train"`` (the other 250), ``"all"``
            (0..299; in a folder, every world there), ``"dynabarn"`` (300..359: the harness's DynaBARN worlds,
            read from a DynaBARN folder), an explicit list ``"3,5,7"``, a range ``"0-9"`` (inclusive), a mix
            ``"0-4,10"``, or a sequence of ints.
        folder: when given, the split is restricted to the worlds present there (``all`` = every world in the
            folder), and an explicitly named index that is missing is an error.

    Returns:
        Sorted unique indices.
    """
    present: Optional[List[int]] = find_world_indices(folder) if folder is not None else None
    named = False
    if isinstance(split, str):
        s = split.strip()
        if s == "test50":
            idx = [i for i in range(300) if i % 6 == 0]
        elif s == "train":
            idx = [i for i in range(300) if i % 6 != 0]
        elif s == "dynabarn":
            idx = list(DYNABARN_INDICES)
        elif s == "all":
            idx = list(present) if present is not None else list(range(300))
        else:
            idx = _parse_index_list(s)
            named = True
    else:
        try:
            idx = [int(i) for i in split]
        except (TypeError, ValueError):
            raise WorldError("split %r is not a list of world indices" % (split,)) from None
        named = True
    idx = sorted(set(idx))
    if present is not None:
        have = set(present)
        if named:
            missing = [i for i in idx if i not in have]
            if missing:
                raise WorldError("worlds %s are not in %s" % (missing[:10], os.fspath(folder)))
        else:
            idx = [i for i in idx if i in have]
    return idx


def _parse_index_list(s: str) -> List[int]:
    out: List[int] = []
    for part in s.split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)\s*-\s*(\d+)", part)
        if m:
            a, b = int(m.group(1)), int(m.group(2))
            if b < a:
                raise WorldError("world range %r is empty (end < start)" % part)
            out.extend(range(a, b + 1))
        elif re.fullmatch(r"\d+", part):
            out.append(int(part))
        else:
            raise WorldError(
                "cannot parse split %r: use test50, train, all, dynabarn, a list '3,5,7' or a range '0-9'" % (s,)
            )
    return out


def iter_worlds(folder: PathLike, indices: Iterable[int]) -> Iterable[World]:
    """Loads each world of ``indices`` from ``folder`` in turn."""
    for i in indices:
        yield load_world(folder, i)

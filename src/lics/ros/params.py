"""Loading a node's config dataclass from ROS parameters, once, with the types checked.

Each node has one frozen config dataclass with defaults and a ``check()``; :func:`load_config` reads every field
from the node's private namespace (``~name``) through a ``get(name, default)`` callable, so the same code is
tested with a plain dict and run with ``rospy.get_param``.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, Callable, Dict, Type, TypeVar

__all__ = ["ParamError", "dict_getter", "load_config", "rospy_getter"]

T = TypeVar("T")


class ParamError(ValueError):
    """A parameter has the wrong type or fails the config's ``check()``; the text names it."""


def _coerce(name: str, value: Any, kind: Any) -> Any:
    if kind is bool or kind == "bool":
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0"):
            return value.lower() in ("true", "1")
        if isinstance(value, int) and value in (0, 1):
            return bool(value)
    elif kind is int or kind == "int":
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
    elif kind is float or kind == "float":
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif kind is str or kind == "str":
        if isinstance(value, str):
            return value
    elif kind is dict or str(kind).startswith(("Dict", "dict", "typing.Dict")):
        if isinstance(value, dict):
            return dict(value)
        if value in ("", None):
            return {}
    else:
        return value
    raise ParamError("parameter ~%s=%r must be of type %s" % (name, value, getattr(kind, "__name__", kind)))


def load_config(cls: Type[T], get: Callable[[str, Any], Any]) -> T:
    """Builds ``cls`` (a dataclass) from ``get(field_name, default)`` and runs its ``check()``.

    Raises:
        ParamError: a wrong type, or the message of the config's own check.
    """
    hints = typing.get_type_hints(cls)
    values: Dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.name.startswith("_") or not f.init:
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
            default = f.default_factory()  # type: ignore[misc]
        else:
            default = None
        raw = get(f.name, default)
        kind = hints.get(f.name, type(default))
        values[f.name] = raw if raw is default else _coerce(f.name, raw, kind)
    try:
        cfg = cls(**values)
        check = getattr(cfg, "check", None)
        if check is not None:
            check()
    except ParamError:
        raise
    except (ValueError, TypeError) as exc:
        raise ParamError(str(exc)) from exc
    return cfg


def dict_getter(params: Dict[str, Any]) -> Callable[[str, Any], Any]:
    """``get`` over a plain dict (tests)."""
    return lambda name, default: params.get(name, default)


def rospy_getter(namespace: str = "~") -> Callable[[str, Any], Any]:
    """``get`` over ``rospy.get_param(namespace + name, default)``."""
    import rospy

    return lambda name, default: rospy.get_param(namespace + name, default)

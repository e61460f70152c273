"""What every ``lics`` subcommand shares: user errors, option parsing, output-path checks, the cache folder.

A user error (a bad value, a missing file, an output folder that cannot be written) is one line on stderr
that names the option and the value, and exit status 2; :func:`lics.cli.main` turns :class:`UserError` (and
the domain errors each command catches) into that line, never a traceback.
"""

from __future__ import annotations

import os
import tempfile
from typing import Any, Dict, List, Sequence

__all__ = [
    "UserError",
    "add_dynamics_arguments",
    "dynamics_from_args",
    "cache_dir",
    "check_input_file",
    "check_model",
    "check_output_dir",
    "check_output_file",
    "parse_floats",
    "parse_options",
    "parse_policy_options",
]


class UserError(ValueError):
    """A bad command-line value; the message names the option and the value and says what happens."""


def cache_dir(*parts: str) -> str:
    """``$LICS_CACHE`` (default ``$XDG_CACHE_HOME/lics``, i.e. ``~/.cache/lics``) joined with ``parts``."""
    root = os.environ.get("LICS_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "lics"
    )
    return os.path.join(root, *parts)


def parse_options(items: Sequence[str], option: str = "--opt") -> Dict[str, Any]:
    """``["a=1", "b=x"]`` → ``{"a": 1, "b": "x"}`` (ints, floats, true/false recognised; ``-`` → ``_``).

    Raises:
        UserError: an item that is not ``KEY=VALUE`` (the message names ``option``).
    """
    out: Dict[str, Any] = {}
    for item in items:
        key, sep, val = item.partition("=")
        if not sep or not key:
            raise UserError("%s %r: expected KEY=VALUE, e.g. %s lookahead=1.5" % (option, item, option))
        v: Any = val
        low = val.lower()
        if low in ("true", "false"):
            v = low == "true"
        else:
            for cast in (int, float):
                try:
                    v = cast(val)
                    break
                except ValueError:
                    pass
        out[key.replace("-", "_")] = v
    return out


def parse_policy_options(
    items: Sequence[str], policies: Sequence[str], option: str = "--policy-opt"
) -> Dict[str, Dict[str, Any]]:
    """``["model=m.pt", "fsmt:lookahead=1"]`` → ``{policy: {key: value}}`` (unprefixed → every policy).

    Raises:
        UserError: an item that is not ``[POLICY:]KEY=VALUE`` or names a policy that is not run.
    """
    out: Dict[str, Dict[str, Any]] = {p: {} for p in policies}
    for item in items:
        key, _, _ = item.partition("=")
        target, sep, _ = key.partition(":")
        if sep:
            if target not in out:
                raise UserError(
                    "%s %r names policy %r, which is not run (%s)" % (option, item, target, ", ".join(policies))
                )
            out[target].update(parse_options([item[len(target) + 1 :]], option))
        else:
            for p in out:
                out[p].update(parse_options([item], option))
    return {p: o for p, o in out.items() if o}


def parse_floats(text: str, option: str, unit: str = "") -> List[float]:
    """``"1.4,2.0"`` → ``[1.4, 2.0]``.

    Raises:
        UserError: an empty list or an item that is not a finite number (the message names ``option``).
    """
    items = [x.strip() for x in str(text).split(",") if x.strip()]
    out: List[float] = []
    for item in items:
        try:
            v = float(item)
        except ValueError:
            v = float("nan")
        if v != v or v in (float("inf"), float("-inf")):
            raise UserError(
                "%s %r: %r is not a number; expected comma-separated numbers%s, e.g. %s 1.4,2.0"
                % (option, text, item, " in " + unit if unit else "", option)
            )
        out.append(v)
    if not out:
        raise UserError("%s %r: expected at least one number, e.g. %s 1.4,2.0" % (option, text, option))
    return out


def _writable_dir(path: str, option: str, shown: str) -> None:
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise UserError("%s %s: cannot create folder %s (%s); nothing was done" % (option, shown, path,
                                                                                   exc.strerror or exc)) from None
    if not os.path.isdir(path):
        raise UserError("%s %s: %s is not a folder; nothing was done" % (option, shown, path))
    try:  # os.access is not enough (read-only mounts, ACLs): write and remove a probe file
        fd, probe = tempfile.mkstemp(prefix=".lics-write-probe-", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise UserError("%s %s: cannot write into %s (%s); nothing was done" % (option, shown, path,
                                                                               exc.strerror or exc)) from None


def check_output_dir(path: str, option: str = "--out") -> str:
    """Creates the output folder ``path`` if needed and checks it is writable, before any work starts.

    Raises:
        UserError: the folder cannot be created or written (the message names ``option`` and ``path``).
    """
    _writable_dir(os.path.abspath(path), option, path)
    return path


def check_output_file(path: str, option: str = "--out") -> str:
    """Checks that the file ``path`` can be written (its folder is created if needed), before any work starts.

    Raises:
        UserError: ``path`` is a folder, or its folder cannot be created or written.
    """
    if not path:
        raise UserError("%s: empty path" % option)
    if os.path.isdir(path):
        raise UserError("%s %s: is a folder, expected a file path; nothing was done" % (option, path))
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise UserError("%s %s: the file exists and is not writable; nothing was done" % (option, path))
    _writable_dir(os.path.dirname(os.path.abspath(path)), option, path)
    return path


def check_input_file(path: str, option: str, hint: str = "") -> str:
    """Checks that ``path`` is an existing file.

    Raises:
        UserError: it does not exist or is a folder (the message names ``option``, ``path`` and ``hint``).
    """
    if not os.path.isfile(path):
        what = "is a folder" if os.path.isdir(path) else "no such file"
        raise UserError("%s %s: %s%s" % (option, path, what, "; " + hint if hint else ""))
    return path


def check_model(path: str, option: str = "--model") -> str:
    """The LiCS model file ``path`` (a relative path is also looked up in the package root), checked to exist.

    ``option`` ending in ``=`` (``--policy-opt lics:model=``) is written right before the path.

    Raises:
        UserError: no such file (the message names ``option`` and ``path``).
    """
    found = str(path)
    if not (os.path.isabs(found) or os.path.exists(found)):  # as lics.learning.policy.resolve_model_path, torch-free
        in_package = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", found)
        if os.path.exists(in_package):
            found = os.path.abspath(in_package)
    if not os.path.isfile(found):
        what = "is a folder" if os.path.isdir(found) else "no such file"
        shown = option + str(path) if option.endswith("=") else "%s %s" % (option, path)
        raise UserError("%s: %s (the shipped model is models/lics.pt); nothing was run" % (shown, what))
    return found


def add_dynamics_arguments(parser: Any, default: str = "gazebo") -> None:
    """``--dynamics NAME`` and ``--dynamics-opt KEY=VALUE`` (repeatable), as every simulating command has them."""
    from lics.sim.dynamics import DYNAMICS_KEYS, profile_names

    parser.add_argument("--dynamics", default=default, metavar="NAME",
                        help="the robot's dynamics profile: %s (default %s)" % (", ".join(profile_names()), default))
    parser.add_argument("--dynamics-opt", action="append", default=[], metavar="KEY=VALUE",
                        help="override one value of the profile (repeatable); keys: %s" % ", ".join(DYNAMICS_KEYS))


def dynamics_from_args(args: Any) -> Any:
    """The :class:`lics.sim.dynamics.Dynamics` that ``--dynamics`` / ``--dynamics-opt`` name.

    Raises:
        UserError: an unknown profile or key, or a value out of range.
    """
    from lics.sim.dynamics import DynamicsError, resolve_dynamics

    try:
        return resolve_dynamics(getattr(args, "dynamics", None), list(getattr(args, "dynamics_opt", None) or []))
    except DynamicsError as exc:
        raise UserError("--dynamics %s: %s; nothing was run" % (getattr(args, "dynamics", None), exc)) from None

"""The report's outputs: ``report.json``, ``tables.md``, the PNGs, and the model-card / README blocks."""

from __future__ import annotations

import json
import logging
import os
import re
import time as _time
from typing import Any, Dict, List, Optional, Sequence

from lics.fileutil import atomic_write_text
from lics.report.plots import dynabarn_picture, plot_speed_sweep, trajectory_grid
from lics.report.records import MARKER_BEGIN, MARKER_END, ReportError, TrialRecord
from lics.report.tables import TABLES, ReportConfig, build_report, render_markdown

log = logging.getLogger("lics.report")

# ----------------------------------------------------------------------------------------------------------
# Model card and output


def replace_section(text: str, name: str, body: str) -> str:
    """Replaces what lies between ``<!-- BEGIN name -->`` and ``<!-- END name -->`` with ``body``.

    The markers stay; everything outside them is kept byte for byte. When the markers are missing they are
    appended at the end (after one blank line).

    Raises:
        ReportError: only one of the two markers, or the END marker before the BEGIN marker, or a marker
            twice.
    """
    if not re.match(r"^[A-Za-z0-9_.\-]+$", name):
        raise ReportError("section name %r may use letters, digits and _ . - only" % name)
    begin, end = MARKER_BEGIN % name, MARKER_END % name
    nb, ne = text.count(begin), text.count(end)
    body = body.rstrip("\n") + "\n"
    if nb == 0 and ne == 0:
        sep = "" if not text else ("\n" if text.endswith("\n") else "\n\n")
        if text.endswith("\n") and not text.endswith("\n\n"):
            sep = "\n"
        return text + sep + begin + "\n" + body + end + "\n"
    if nb != 1 or ne != 1:
        raise ReportError("the model card must hold %s and %s once each (found %d and %d)" % (begin, end, nb, ne))
    i, j = text.index(begin), text.index(end)
    if j < i:
        raise ReportError("%s comes before %s in the model card" % (end, begin))
    return text[: i + len(begin)] + "\n" + body + text[j:]


def write_report(
    records: Sequence[TrialRecord],
    sources: List[Dict[str, Any]],
    out: str,
    config: Optional[ReportConfig] = None,
    command: str = "",
    grid: Optional[Dict[str, Any]] = None,
    model_card: Optional[str] = None,
    section: str = "results",
    assets: Optional[str] = None,
    card_tables: Sequence[str] = TABLES,
    readme: Optional[str] = None,
    readme_tables: Sequence[str] = ("table1",),
) -> Dict[str, Any]:
    """Builds the report and writes ``out/report.json``, ``out/tables.md``, ``out/speed_sweep.png`` and
    ``out/trajectories.png``; optionally fills the model card's section.

    Args:
        records, sources: from :func:`load_results`.
        out: output folder.
        config: table settings.
        command: this report's command line (kept in the JSON and listed under the tables).
        grid: keyword arguments of :func:`trajectory_grid` (``policies``, ``worlds``, ``speed``, ``planner``,
            ``world_dir``, ``world_loader``, ``rerun``), or None to skip the trajectory grid. ``{}`` = defaults.
        model_card: markdown file whose ``section`` is replaced with the tables, the plots and the commands.
        section: the marker name in the model card.
        assets: with ``model_card``: folder that receives a copy of ``report.json``, ``tables.md`` and the PNGs,
            which the card links to (default: a folder named ``section`` next to the model card, so the card
            never points into an ignored build folder); ``""`` = link to ``out`` itself.
        card_tables: the tables that go into the model card's section (``tables.md`` always has all of them).
        readme: with ``model_card``: a second markdown file (the README) whose ``section`` gets ``readme_tables``
            and the speed-sweep plot, linked to the same copies.
        readme_tables: the tables for ``readme`` (default the headline, Table I).

    Returns:
        The report dict (as written to ``report.json``).
    """
    import shutil

    t0 = _time.time()
    bad = [t for t in list(card_tables) + list(readme_tables) if t not in TABLES]
    if bad:
        raise ReportError("unknown table(s) %s; choose from %s" % (", ".join(bad), ", ".join(TABLES)))
    report = build_report(records, config, sources)
    os.makedirs(out, exist_ok=True)
    report["command"] = command
    report["created"] = _time.strftime("%Y-%m-%dT%H:%M:%SZ", _time.gmtime())
    files: Dict[str, str] = {}
    sweep = plot_speed_sweep(report, os.path.join(out, "speed_sweep.png"))
    if sweep:
        files["speed_sweep"] = sweep
    static = [r for r in records if r.protocol != "dynabarn"]
    if grid is not None and static:
        g = trajectory_grid(static, report, os.path.join(out, "trajectories.png"), **grid)
        if g:
            report["trajectories"] = g
            files["trajectories"] = g["path"]
    if grid is not None and report.get("dynabarn"):
        dg = {k: grid[k] for k in ("world_dir", "world_loader") if k in grid}
        dyna = [r for r in records if r.protocol == "dynabarn"]
        pic = dynabarn_picture(dyna, os.path.join(out, "dynabarn_trial.png"), **dg)
        if pic:
            report["dynabarn"]["picture"] = pic
            files["dynabarn_trial"] = pic["path"]
    commands = [s["command"] for s in sources if s.get("command")]
    missing = [s["path"] for s in sources if not s.get("command")]
    if missing:
        commands += ["# (no command recorded in %s)" % p for p in missing]
    if command:
        commands.append(command)
    md = render_markdown(report, commands)
    files["tables"] = os.path.join(out, "tables.md")
    files["report"] = os.path.join(out, "report.json")
    atomic_write_text(files["tables"], md)
    text = None
    if model_card:
        try:
            text = ""
            if os.path.exists(model_card):
                with open(model_card) as f:
                    text = f.read()
        except OSError as exc:
            raise ReportError("cannot read %s: %s" % (model_card, exc)) from None
        readme_text = None
        if readme:
            try:
                with open(readme) as f:
                    readme_text = f.read()
            except OSError as exc:
                raise ReportError("cannot read %s: %s" % (readme, exc)) from None
            files["readme"] = readme
        card_dir = os.path.dirname(os.path.abspath(model_card))
        target = os.path.join(card_dir, section) if assets is None else (assets or out)
        report["model_card"] = {"path": model_card, "section": section, "assets": target}
        files["model_card"] = model_card
    report["files"] = files
    report["wall_s"] = round(_time.time() - t0, 2)
    atomic_write_text(files["report"], json.dumps(report, indent=1, sort_keys=False, allow_nan=False) + "\n")
    if model_card and text is not None:
        target = report["model_card"]["assets"]
        if os.path.abspath(target) != os.path.abspath(out):
            os.makedirs(target, exist_ok=True)
            for key in ("report", "tables", "speed_sweep", "trajectories", "dynabarn_trial"):
                if key in files:
                    shutil.copyfile(files[key], os.path.join(target, os.path.basename(files[key])))

        def section_body(card: str, tables: Sequence[str], grid_png: bool) -> str:
            rel = os.path.relpath(os.path.abspath(target), os.path.dirname(os.path.abspath(card)))
            body = (md if tuple(tables) == TABLES else render_markdown(report, commands, tables)).rstrip("\n")
            if sweep:
                body += "\n\n![success, time and score against max speed](%s)" % os.path.join(rel, "speed_sweep.png")
            if grid_png and "trajectories" in files:
                body += "\n\n![example trajectories](%s)" % os.path.join(rel, "trajectories.png")
            return "_Generated by `lics report` on %s; every number is in `%s`._\n\n%s\n" % (
                report["created"],
                os.path.join(rel, "report.json"),
                body,
            )

        atomic_write_text(model_card, replace_section(text, section, section_body(model_card, card_tables, True)))
        if readme and readme_text is not None:
            atomic_write_text(readme, replace_section(readme_text, section, section_body(readme, readme_tables, False)))
    return report

"""The repository speaks of the package (its versions, commits and dates), not of how it was built.

Every git-tracked text file is searched for words about the building of the package: work sessions, issue
numbers, the build machine, the people who wrote it. Binary files and the JSON data under
``models/reproduce/`` are left out; so is this file, which has to spell the patterns.
"""

from __future__ import annotations

import os
import re
import subprocess
from typing import List, Tuple

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
THIS = os.path.relpath(os.path.abspath(__file__), REPO)

# (pattern, what it is). Case-insensitive. Code words that merely contain "session" (onnxruntime's
# InferenceSession, subprocess's start_new_session, the module lics.teleop.sessions) are not matched: the patterns
# need prose around the word.
FORBIDDEN: List[Tuple[str, str]] = [
    (r"\bsessions?[ -]?\d+", "a numbered work session"),
    (r"\b(?:this|that|the|each|every|a|one|another|previous|next|earlier|later|last|first|second|third|in|per"
     r"|same|whole|current|final) (?:work )?sessions?\b(?!\s*(?:options|object|=|\())", "a work session"),
    (r"(?<![\w./])sessions(?![\w./])", "work sessions"),
    (r"(?<![\w./])session's\b", "a work session"),
    (r"\bissues? ?#? ?\d+", "an issue number"),
    (r"\bissue-\d+", "an issue number"),
    (r"(?<![\w&#\"'/])#\d{1,3}(?![\w.])(?!\s*[=:])", "an issue number"),
    (r"\b(?:this|the|a|development|build|dev) VMs?\b", "the build machine"),
    (r"\bthis machine\b", "the build machine"),
    (r"\bbuild machine\b", "the build machine"),
    (r"\bengineers? [A-Z]\b", "a person"),
    (r"\b(?:the|our) lead\b", "a person"),
]
PATTERNS = [(re.compile(p, re.IGNORECASE), why) for p, why in FORBIDDEN]
# Checked in a test of their own, so that its failure is told apart from one in the code.
KNOWN_PENDING = {"README.md", "models/MODEL_CARD.md"}


def _tracked_text_files() -> List[str]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, check=True, timeout=60).stdout
    except (OSError, subprocess.CalledProcessError) as exc:  # an exported tree without .git
        pytest.skip("not a git checkout (%s): the tracked files are unknown" % exc)
    files = []
    for rel in out.decode("utf-8", "replace").split("\0"):
        if not rel or rel == THIS:
            continue
        if rel.startswith("models/reproduce/") and rel.endswith(".json"):
            continue
        path = os.path.join(REPO, rel)
        if not os.path.isfile(path):
            continue
        with open(path, "rb") as f:
            head = f.read(8192)
        if b"\0" in head:  # binary: checkpoints, PNGs, ONNX
            continue
        files.append(rel)
    return files


def find_forbidden(text: str) -> List[Tuple[int, str, str]]:
    """``(line number, matched text, what it is)`` for every forbidden phrase in ``text``."""
    hits = []
    for n, line in enumerate(text.splitlines(), 1):
        for rx, why in PATTERNS:
            for m in rx.finditer(line):
                hits.append((n, m.group(0), why))
    return hits


def _hits(rel: str) -> List[str]:
    with open(os.path.join(REPO, rel), encoding="utf-8", errors="replace") as f:
        text = f.read()
    return ["%s:%d: %r (%s)" % (rel, n, s, why) for n, s, why in find_forbidden(text)]


def test_patterns_catch_the_words_and_spare_code():
    # Each phrase the patterns must catch, beside the wording the repository uses instead (a version, a commit,
    # a date). The phrases are written in pieces ("sess" "ion"), so that this file itself does not read as talk of
    # how the package was built; the strings the assertions see are the same.
    pairs = [("as in sess" "ion 3", "as in lics 0.2.0"), ("every sess" "ion-4 row", "every row of 2026-12-18"),
             ("iss" "ue #5's note", "the note of commit d212787"), ("see #" "14", "see docs/noetic.md"),
             ("blocked on this V" "M", "not run: no Noetic apt repository"),
             ("engine" "er D's module", "the module of 0dc8412"), ("iss" "ue 7 experiments", "the 2026-12-18 runs"),
             ("the iss" "ue-7 pipeline", "the pipeline of lics 0.2.0"),
             ("tuned over five sess" "ions", "tuned from 2026-12-12 to 2026-12-18"),
             ("on the development V" "M", "on a 2-vCPU AMD EPYC host"),
             ("measured on this mach" "ine", "measured at commit 0dc8412")]
    bad = [b for b, _ in pairs]
    for s in (g for _, g in pairs):
        assert not find_forbidden(s), (s, find_forbidden(s))
    for s in bad:
        assert find_forbidden(s), s
    good = ["self.session = ort.InferenceSession(data, so)", "so = ort.SessionOptions()",
            "Popen(args, start_new_session=True)", 'color="#1f77b4"', "#include <ros/ros.h>",
            "# 1. the first step", "world #12a", "issue a warning", "the leading edge",
            "python -m lics.teleop.sessions data/human", "from lics.teleop.sessions import sort_bags"]
    for s in good:
        assert not find_forbidden(s), (s, find_forbidden(s))


def test_tracked_files_speak_of_the_package():
    hits = [h for rel in _tracked_text_files() if rel not in KNOWN_PENDING for h in _hits(rel)]
    assert not hits, "words about how the package was built:\n" + "\n".join(hits[:40])


def test_readme_and_model_card_speak_of_the_package():
    tracked = set(_tracked_text_files())
    hits = [h for rel in sorted(KNOWN_PENDING & tracked) for h in _hits(rel)]
    assert not hits, "words about how the package was built (%d places):\n%s" % (len(hits), "\n".join(hits[:40]))

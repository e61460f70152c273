#!/usr/bin/env python3
"""What the run time's encoder graph costs for other Transformer shapes: one JSON document.

For each configuration (the shipped ``ModelConfig`` defaults and variations of it) the tool builds the network
with random weights (seed 0; the cost does not depend on the weights), writes its encoder graph as ``lics
export`` does for the split form (:func:`lics.learning.onnx_graph.build` with ``encoder_only=True``) and times
batch-1 onnxruntime calls on one thread, the configurations interleaved over several rounds so that a host
whose speed drifts slows them all alike. Each result is the median over rounds of each round's p50, with its
ratio to the shipped shape. Needs torch (the development set).

Example::

    .venv/bin/python tools/encoder_cost.py --out build/bench/encoder_cost.json
    .venv/bin/python tools/encoder_cost.py --config p18=patches=18 --config l2=enc_layers=2 --out cost.json
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import time
from typing import Any, Dict, List, Tuple

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_CONFIGS = ["shipped=", "patches18=patches=18", "patches24=patches=24", "ffn128=ffn=128",
                   "enc_layers2=enc_layers=2", "patches18_ffn128=patches=18,ffn=128"]


def parse_config(text: str) -> Dict[str, Any]:
    """``NAME=KEY=VALUE,KEY=VALUE`` (``NAME=`` alone: the defaults) -> ``{"name": ..., "options": {...}}``."""
    name, sep, rest = text.partition("=")
    if not sep or not name:
        raise ValueError("--config %r: expected NAME=KEY=VALUE,... (NAME= for the defaults)" % text)
    options: Dict[str, int] = {}
    for item in filter(None, rest.split(",")):
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError("--config %r: %r is not KEY=VALUE" % (text, item))
        try:
            options[key] = int(value)
        except ValueError:
            raise ValueError("--config %r: %s=%r is not an integer" % (text, key, value)) from None
    return {"name": name, "options": options}


def _session(options: Dict[str, int]) -> Tuple[Any, int]:
    """The encoder graph of a random network of these ``ModelConfig`` fields in the run time's onnxruntime
    session (:class:`lics.inference.runners.OnnxRunner`, one thread), and the network's parameter count."""
    import torch

    from lics.inference.runners import OnnxRunner
    from lics.learning import onnx_graph
    from lics.learning.models import ModelConfig, build_model, count_parameters

    torch.manual_seed(0)
    model = build_model(ModelConfig(**options)).eval()
    runner = OnnxRunner(onnx_graph.build(model, encoder_only=True), threads=1, inputs=("scan",))
    return runner.session, count_parameters(model)


def _p50_us(session: Any, scan: np.ndarray, calls: int) -> float:
    out = [session.get_outputs()[0].name]
    for _ in range(calls // 10):
        session.run(out, {"scan": scan})
    ts: List[float] = []
    for _ in range(calls):
        t = time.perf_counter()
        session.run(out, {"scan": scan})
        ts.append(time.perf_counter() - t)
    return float(np.median(ts)) * 1e6


def main(argv: List[str] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", action="append", default=None,
                        help="NAME=KEY=VALUE,... of ModelConfig fields (repeatable; default: the shipped shape and "
                             "five variations)")
    parser.add_argument("--rounds", type=int, default=6, help="interleaved rounds (default 6)")
    parser.add_argument("--calls", type=int, default=1500, help="timed calls per configuration and round")
    parser.add_argument("--out", required=True, help="the JSON file to write")
    args = parser.parse_args(argv)
    if args.rounds < 1 or args.calls < 10:
        parser.error("--rounds=%d must be >= 1 and --calls=%d >= 10" % (args.rounds, args.calls))
    try:
        configs = [parse_config(c) for c in (args.config or DEFAULT_CONFIGS)]
    except ValueError as exc:
        parser.error(str(exc))
    sys.path.insert(0, os.path.join(ROOT, "src"))
    import onnxruntime

    built = [_session(c["options"]) for c in configs]
    runners = [b[0] for b in built]
    scan = np.random.default_rng(0).uniform(0.0, 5.0, (1, 720)).astype(np.float32)
    rounds: List[List[float]] = [[] for _ in configs]
    for r in range(args.rounds):
        for i, s in enumerate(runners):
            rounds[i].append(round(_p50_us(s, scan, args.calls), 1))
        print("round %d: %s" % (r + 1, ", ".join("%s %.1f us" % (c["name"], rounds[i][-1])
                                                    for i, c in enumerate(configs))), flush=True)
    base = float(np.median(rounds[0]))
    results = [{"name": c["name"], "options": c["options"], "parameters": built[i][1],
                "encoder_us_p50": round(float(np.median(rounds[i])), 1),
                "ratio_to_first": round(float(np.median(rounds[i])) / base, 3), "rounds_us_p50": rounds[i]}
               for i, c in enumerate(configs)]
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    doc = {"command": " ".join(["tools/encoder_cost.py"] + (argv if argv is not None else sys.argv[1:])),
           "commit": commit.stdout.strip() or None, "date": datetime.date.today().isoformat(),
           "onnxruntime": onnxruntime.__version__, "python": sys.version.split()[0],
           "note": "encoder graph only (scan in, encoder output out), batch 1, one thread; random weights",
           "results": results}
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(doc, f, indent=1, sort_keys=True)
        f.write("\n")
    for row in results:
        print("%-18s %7.1f us  x%.2f  (%d parameters)" % (row["name"], row["encoder_us_p50"], row["ratio_to_first"],
                                                          row["parameters"]))
    print("wrote %s" % args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

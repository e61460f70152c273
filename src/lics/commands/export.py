"""``lics export``: a checkpoint to ONNX and/or TorchScript for a CPU-only robot computer.

``--onnx`` (the default) writes the run-time artifact: ``NAME.onnx`` and its manifest ``NAME.runtime.json``
(architecture, input spec, action scales, the sha256 of the ONNX bytes and of the checkpoint, probe outputs),
which the torch-free run time (``LicsPolicy``, ``lics_node``) loads and verifies, and for a pre-norm Transformer
the split form ``NAME.runtime.npz`` that the run time prefers (:mod:`lics.inference.decoder`).
Inputs: ``scan`` (B, H) float32 cleaned ranges in metres,
``goal`` (B, 2) float32 unit vector; output ``action`` (B, 2) normalised (v, ω) (multiply by the checkpoint's
action scales).
"""

from __future__ import annotations

import argparse
import json
import os

from lics.commands.common import UserError, check_model, check_output_file

__all__ = ["EXAMPLES", "add_arguments", "run"]

EXAMPLES = """
  lics export --model models/lics.pt --onnx                 # writes models/lics.onnx
  lics export --model models/lics.pt --onnx out/lics.onnx --torchscript out/lics.ts --bench
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", default="models/lics.pt", help="checkpoint (default models/lics.pt)")
    parser.add_argument("--onnx", nargs="?", const="", default=None, metavar="PATH",
                        help="write the run-time artifact: ONNX + NAME.runtime.json (+ NAME.runtime.npz, the "
                             "split form of a pre-norm Transformer; default path: the checkpoint's with .onnx)")
    parser.add_argument("--torchscript", nargs="?", const="", default=None, metavar="PATH",
                        help="write frozen TorchScript (default path: the checkpoint's with .ts)")
    parser.add_argument("--dynamic-batch", action="store_true",
                        help="export the batched graph (inputs (B, H), (B, 2)); default: the faster batch-1 graph")
    parser.add_argument("--bench", action="store_true", help="time batch-1 inference of each back-end (1 thread)")


def run(args: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from lics.learning.checkpoint import CheckpointError, load_checkpoint
    from lics.learning.export import (
        ExportError,
        OnnxRunner,
        TorchRunner,
        TorchScriptRunner,
        export_runtime,
        export_torchscript,
        inference_graph,
        time_runner,
    )

    if args.onnx is None and args.torchscript is None and not args.bench:
        args.onnx = ""
    model_path = check_model(args.model, "--model")
    stem = os.path.splitext(model_path)[0]
    if args.onnx is not None:
        check_output_file(args.onnx or stem + ".onnx", "--onnx")
    if args.torchscript is not None:
        check_output_file(args.torchscript or stem + ".ts", "--torchscript")
    out = {"model": args.model}
    try:
        ck = load_checkpoint(model_path)
        beams = ck.config.beams
        runners = [TorchRunner(ck.model, beams)]
        graph, batch1 = (ck.model, False) if args.dynamic_batch else inference_graph(ck.model)
        out["batch"] = "1" if batch1 else "dynamic"
        if args.onnx is not None:
            written = export_runtime(model_path, onnx_path=args.onnx or None, dynamic_batch=args.dynamic_batch)
            out.update(written)
            with open(written["onnx"], "rb") as f:
                runners.append(OnnxRunner(None, beams, onnx_bytes=f.read()))
        if args.torchscript is not None:
            path = args.torchscript or stem + ".ts"
            module = export_torchscript(graph, beams, path=path)
            out["torchscript"] = path
            runners.append(TorchScriptRunner(ck.model, beams, module=module, batch1=batch1))
        elif args.bench:
            runners.append(TorchScriptRunner(ck.model, beams))
        if args.bench:
            if args.onnx is None:
                runners.append(OnnxRunner(ck.model, beams))
            torch.set_num_threads(1)
            out["bench_us_p50"] = {}
            for r in runners:
                us = time_runner(r, beams, calls=2000)
                out["bench_us_p50"][r.name] = round(float(np.median(us)), 1)
    except (CheckpointError, ExportError) as exc:
        raise UserError(str(exc)) from None
    print(json.dumps(out, indent=1, sort_keys=True))
    return 0

"""Benchmark: wall time to record a demo of `--seconds` simulated seconds at 30 Hz, 640×480.

    python -m fmimic_sim bench [--task stack_block] [--seconds 9]
"""

from __future__ import annotations

import json
import os
import tempfile
import time

from .recorder import Options, record


def main(args) -> int:
    out = args.out or os.path.join(tempfile.mkdtemp(prefix="fmimic-bench-"), "demo.mcap")
    opts = Options(width=640, height=480, fps=30.0, min_seconds=args.seconds)
    t0 = time.perf_counter()
    result = record(args.task, "seen", 0, out, opts)
    wall = time.perf_counter() - t0
    size = os.path.getsize(out)
    print(json.dumps({"task": args.task, "sim_seconds": round(result["sim_seconds"], 2),
                      "frames": result["frames"], "wall_seconds": round(wall, 2),
                      "frames_per_second": round(result["frames"] / wall, 2),
                      "file_mb": round(size / 1e6, 1), "success": result["success"], "path": out}))
    if args.out is None:
        os.remove(out)
    return 0

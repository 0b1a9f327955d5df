"""Benchmark: robot-bridge observe round trip over loopback (a bridge process and a client
session connected by TCP on 127.0.0.1).

    python -m fmimic_sim.bridge_bench [--requests 2000] [--task pick_up_cup]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import time

import cbor2
import numpy as np
import zenoh

from . import protocol as p
from .bridge import zenoh_config


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fmimic_sim.bridge_bench")
    ap.add_argument("--requests", type=int, default=2000)
    ap.add_argument("--task", default="pick_up_cup")
    args = ap.parse_args(argv)
    port = _free_port()
    env = dict(os.environ, PYTHONPATH=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    proc = subprocess.Popen([sys.executable, "-m", "fmimic_sim.bridge", "--robot", "bench",
                             "--listen", f"tcp/127.0.0.1:{port}"], stdout=subprocess.PIPE, env=env, text=True)
    try:
        if not proc.stdout.readline().startswith("ready"):
            raise RuntimeError("bridge did not start")
        key = p.Keys().robot("bench", "command")
        with zenoh.open(zenoh_config([], [f"tcp/127.0.0.1:{port}"])) as session:
            def call(cmd, rid):
                payload = cbor2.dumps({"schema_version": 1, "request_id": rid, "command": cmd})
                for reply in session.get(key, payload=payload, timeout=10.0):
                    return p.decode(reply.ok.payload.to_bytes())
                return None
            deadline = time.monotonic() + 10
            while call({"reset": {"task": args.task, "variant": "seen", "seed": 0}}, 0) is None:
                if time.monotonic() > deadline:
                    raise RuntimeError("no reply to reset")
            for i in range(50):  # warm-up
                call("observe", i)
            times = []
            for i in range(args.requests):
                t0 = time.perf_counter()
                r = call("observe", 1000 + i)
                times.append(time.perf_counter() - t0)
                assert r is not None and r["request_id"] == 1000 + i
        ms = np.array(times) * 1e3
        print(json.dumps({"bench": "bridge_observe_round_trip", "requests": args.requests, "task": args.task,
                          "p50_ms": round(float(np.percentile(ms, 50)), 3),
                          "p90_ms": round(float(np.percentile(ms, 90)), 3),
                          "p99_ms": round(float(np.percentile(ms, 99)), 3)}))
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    return 0


if __name__ == "__main__":
    sys.exit(main())

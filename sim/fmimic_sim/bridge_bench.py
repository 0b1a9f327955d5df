"""Benchmark: robot-bridge observe round trip over loopback (a bridge process and a client
session connected by TCP on 127.0.0.1), against the reference of a bare Zenoh query to an
echo queryable in another process (the transport's own round trip) in the same run.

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


_ECHO = """
import sys, time, zenoh
from fmimic_sim.bridge import zenoh_config
with zenoh.open(zenoh_config([sys.argv[1]], [])) as s:
    q = s.declare_queryable("bench/echo")
    print("ready", flush=True)
    while True:
        query = q.try_recv()
        if query is None:
            time.sleep(0.0002)
            continue
        query.reply(query.key_expr, query.payload.to_bytes() if query.payload is not None else b"")
"""


def _percentiles(times: list[float]) -> dict:
    ms = np.array(times) * 1e3
    return {f"p{k}_ms": round(float(np.percentile(ms, k)), 3) for k in (50, 90, 99)}


def _echo_round_trip(n: int, env: dict) -> dict:
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-c", _ECHO, f"tcp/127.0.0.1:{port}"], stdout=subprocess.PIPE,
                            env=env, text=True)
    try:
        if not proc.stdout.readline().startswith("ready"):
            raise RuntimeError("echo server did not start")
        with zenoh.open(zenoh_config([], [f"tcp/127.0.0.1:{port}"])) as session:
            payload = b"x" * 64
            deadline = time.monotonic() + 10
            while not list(session.get("bench/echo", payload=payload, timeout=1.0)):
                if time.monotonic() > deadline:
                    raise RuntimeError("no reply from the echo server")
            times = []
            for i in range(n + 50):
                t0 = time.perf_counter()
                got = [r for r in session.get("bench/echo", payload=payload, timeout=10.0)]
                if i >= 50 and got:
                    times.append(time.perf_counter() - t0)
        return _percentiles(times)
    finally:
        proc.terminate()
        proc.wait(timeout=10)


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
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    bridge = _percentiles(times)
    echo = _echo_round_trip(args.requests, env)
    print(json.dumps({"bench": "bridge_observe_round_trip", "requests": args.requests, "task": args.task,
                      "bridge": bridge, "zenoh_echo_reference": echo,
                      "p50_ratio": round(bridge["p50_ms"] / echo["p50_ms"], 2)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())

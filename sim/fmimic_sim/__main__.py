"""Command line: `python -m fmimic_sim tasks|record|bench|serve`."""

from __future__ import annotations

import argparse
import json
import os
import sys

os.environ.setdefault("MUJOCO_GL", "osmesa")


def _cmd_tasks(args) -> int:
    from . import registry

    rows = registry.listing()
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        for r in rows:
            print(f"{r['name']:<24} {','.join(r['variants']):<12} {r['text']}")
    return 0


def _cmd_record(args) -> int:
    from .recorder import Options, record

    opts = Options(width=args.width, height=args.height, fps=args.fps, hand=args.hand,
                   moving_camera=args.moving_camera, color_format=args.color_format,
                   depth_format=args.depth_format, min_seconds=args.min_seconds,
                   depth_noise_mm=args.depth_noise_mm, occlude=args.occlude,
                   occlude_objects=tuple(o for o in args.occlude_objects.split(",") if o),
                   perturb_seed=args.perturb_seed)
    result = record(args.task, args.variant, args.seed, args.out, opts)
    print(json.dumps(result))
    return 0 if result["success"] else 2


def _cmd_bench(args) -> int:
    from .bench import main as bench_main

    return bench_main(args)


def main(argv: list[str] | None = None) -> int:
    from .errors import SimError

    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["serve"]:
        from .bridge import main as serve_main

        return serve_main(argv[1:])

    p = argparse.ArgumentParser(prog="fmimic_sim", description=__doc__)
    sp = p.add_subparsers(dest="cmd", required=True)
    sp.add_parser("serve", help="serve a simulated robot over Zenoh (see `serve --help`)", add_help=False)
    t = sp.add_parser("tasks", help="list tasks and their variants")
    t.add_argument("--json", action="store_true")
    t.set_defaults(func=_cmd_tasks)
    r = sp.add_parser("record", help="record a scripted demo to MCAP")
    r.add_argument("--task", required=True)
    r.add_argument("--variant", default="seen")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--out", required=True)
    r.add_argument("--width", type=int, default=640)
    r.add_argument("--height", type=int, default=480)
    r.add_argument("--fps", type=float, default=30.0)
    r.add_argument("--hand", action="store_true", help="write synthetic hand keypoints instead of the gripper")
    r.add_argument("--moving-camera", action="store_true")
    r.add_argument("--color-format", choices=["raw", "png", "jpeg"], default="raw")
    r.add_argument("--depth-format", choices=["16UC1", "32FC1"], default="16UC1")
    r.add_argument("--min-seconds", type=float, default=0.0,
                   help="keep recording (gripper holding still) until this much time has passed")
    r.add_argument("--depth-noise-mm", type=float, default=0.0,
                   help="Gaussian depth noise (σ, mm) on every valid depth pixel")
    r.add_argument("--occlude", type=float, default=0.0,
                   help="fraction of frames in which the objects are half occluded")
    r.add_argument("--occlude-objects", default="",
                   help="comma-separated objects the occluder covers (default: every object but the table)")
    r.add_argument("--perturb-seed", type=int, default=None,
                   help="seed of the noise and the occluders (default: --seed)")
    r.set_defaults(func=_cmd_record)
    b = sp.add_parser("bench", help="time recording a 9 s, 30 Hz, 640×480 demo")
    b.add_argument("--task", default="stack_block")
    b.add_argument("--seconds", type=float, default=9.0)
    b.add_argument("--out", default=None)
    b.set_defaults(func=_cmd_bench)
    args = p.parse_args(argv)
    try:
        return args.func(args)
    except (SimError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())

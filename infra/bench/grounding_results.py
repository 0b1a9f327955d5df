"""Grounds a recorded demo of every sim task and variant and puts the table into docs/RESULTS.md.

    python infra/bench/grounding_results.py --fmimic target/release/fmimic [--width 320 --height 240 --fps 10]
        [--seeds 0,1] [--tasks a,b] [--skip reach_target] [--record-args "--depth-noise-mm 5 --occlude 0.2"]
        [--demo-dir DIR]
        [--json-dir DIR] [--print-only]

Each demo is recorded by the sim's scripted demonstrator (`fmimic sim record`), grounded by
`fmimic ground --eval`, and scored against the recording's ground truth: the segments against video
parsing's own rules on the true geometry (the true shapes at their true poses), or against the
sim's physical contacts where a recording lacks that geometry (the `reference` of each score). The table replaces the
section "## Grounding on sim demos" of the results file (up to the next "## " heading); the
rest of the file is kept.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import pathlib
import shlex
import subprocess
import sys
import tempfile


def run(cmd: list[str]) -> str:
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode not in (0, 2):
        raise RuntimeError(f"{' '.join(cmd)} failed: {out.stderr.strip()[-400:]}")
    return out.stdout


def fmt(x: float) -> str:
    return "–" if x is None or x != x else f"{x:.1f}"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--fmimic", required=True)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--fps", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=None, help="one seed (same as --seeds N)")
    ap.add_argument("--seeds", default="0", help="comma-separated seeds: one demo per task, variant and seed")
    ap.add_argument("--tasks", default="", help="comma-separated tasks (default: all)")
    ap.add_argument("--skip", default="reach_target",
                    help="comma-separated tasks left out (default: reach_target, no objects and no segments)")
    ap.add_argument("--json-dir", default="", help="keep each demo's `fmimic ground --eval` output here")
    ap.add_argument("--record-args", default="", help="further `fmimic sim record` flags, e.g. perturbations")
    ap.add_argument("--demo-dir", help="keep the recorded demos here and reuse them on the next run "
                    "(named by task, variant, seed and a hash of the recording flags)")
    ap.add_argument("--build", default="", help="the build the table was measured with (shown in the text)")
    ap.add_argument("--print-only", action="store_true", help="print the table, leave the results file")
    ap.add_argument("--smooth", action="store_true", help="ground with track smoothing")
    ap.add_argument("--out", default=str(pathlib.Path(__file__).resolve().parents[2] / "docs" / "RESULTS.md"))
    args = ap.parse_args()
    seeds = [args.seed] if args.seed is not None else [int(x) for x in args.seeds.split(",") if x]
    tasks = json.loads(run([args.fmimic, "sim", "tasks", "--json"]))
    wanted = [t for t in args.tasks.split(",") if t]
    if wanted:
        unknown = sorted(set(wanted) - {t["name"] for t in tasks})
        if unknown:
            ap.error(f"unknown tasks: {', '.join(unknown)}")
        tasks = [t for t in tasks if t["name"] in wanted]
    skipped = {t for t in args.skip.split(",") if t}
    tasks = [t for t in tasks if t["name"] not in skipped]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for t in tasks:
            for variant in t["variants"]:
                for seed in seeds:
                    record = ["--width", str(args.width), "--height", str(args.height), "--fps", str(args.fps)] \
                        + shlex.split(args.record_args)
                    tag = hashlib.sha256(" ".join(record).encode()).hexdigest()[:8]
                    demo = pathlib.Path(args.demo_dir or tmp) / f"{t['name']}-{variant}-{seed}-{tag}.mcap"
                    if not (args.demo_dir and demo.exists()):
                        demo.parent.mkdir(parents=True, exist_ok=True)
                        partial = demo.with_name(demo.stem + ".partial.mcap")
                        run([args.fmimic, "sim", "record", "--task", t["name"], "--variant", variant,
                             "--seed", str(seed), "--out", str(partial)] + record)
                        partial.rename(demo)
                    try:
                        text = run([args.fmimic, "--data", tmp, "ground", str(demo), "--eval"]
                                   + (["--smooth"] if args.smooth else []))
                        e = json.loads(text)
                        if args.json_dir:
                            keep = pathlib.Path(args.json_dir)
                            keep.mkdir(parents=True, exist_ok=True)
                            (keep / f"{t['name']}-{variant}-{seed}.json").write_text(text)
                    except RuntimeError as err:
                        rows.append((t["name"], variant, seed, None, str(err).splitlines()[-1][:80]))
                        continue
                    finally:
                        if not args.demo_dir:
                            demo.unlink(missing_ok=True)
                    rows.append((t["name"], variant, seed, e, ""))
                    print(t["name"], variant, seed, "done", file=sys.stderr)
    seeds_text = f"seed {seeds[0]}" if len(seeds) == 1 else f"seeds {', '.join(map(str, seeds))}"
    flags = f" `{args.record_args}`" if args.record_args else ""
    build = f" {args.build}." if args.build else ""
    section = [
        "## Grounding on sim demos",
        "",
        f"`python infra/bench/grounding_results.py --fmimic FMIMIC --seeds {','.join(map(str, seeds))}"
        f"{' --record-args ' + repr(args.record_args) if args.record_args else ''}` — one demo per task, variant and "
        f"seed ({seeds_text}), {args.width}×{args.height} at {args.fps:g} Hz{flags}, recorded by the scripted "
        f"demonstrator and scored by `fmimic ground --eval` against the recording's ground truth.{build} Object "
        "errors are over every frame of every segment in which the object is tracked. `t` and `rot` are taken "
        "modulo the object model's symmetry (a cup has no true rotation about its axis); `t raw` is the plain "
        "distance of the origins and `tilt` the angle between the estimated and the true z axes (a symmetric "
        "object tracked as its turned-over copy shows there). True segments: video parsing's own rules (ε = 2 cm "
        "markers, γ, grasp markers from the opening, approach markers, tool sweeps) on the true geometry — the "
        "objects' shapes at their true poses and the gripper at its true pose and opening, each counted only in "
        "the frames the camera sees it — labelled by the same rule as the pipeline (`evaluation::expected_segments`); "
        "a recording without that geometry is scored against the sim's physical contacts (`ref` column). Boundary "
        "errors are over the segments whose labels match the true segment at the same position.",
        "",
        "| task | variant | seed | segments (true) | labels right | boundary err max (frames) | object t med / p95 mm "
        "| t raw med / p95 mm | rot med / p95 ° | tilt med / p95 ° | gripper t med mm | total s | ref |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, variant, seed, e, err in rows:
        if e is None:
            section.append(f"| {name} | {variant} | {seed} | error: {err} | | | | | | | | | |")
            continue
        s, tr, g = e["segments"], e["tracking"], e["gripper"]
        pair = lambda k: f"{fmt(tr[k]['median'])} / {fmt(tr[k]['p95'])}"  # noqa: E731
        section.append(
            f"| {name} | {variant} | {seed} | {s['count']} ({s['expected_count']}) | "
            f"{'yes' if s['labels_correct'] else 'no'} | {s['boundary_error_frames_max']} | "
            f"{pair('translation_mm')} | {pair('translation_raw_mm')} | {pair('rotation_deg')} | {pair('tilt_deg')} | "
            f"{fmt(g['translation_mm']['median'])} | {e['timing_s']['total']:.2f} | "
            f"{'geometry' if s.get('reference', {}).get('kind') == 'true_geometry' else 'contacts'} |"
        )
    ok = sum(1 for *_, e, _ in rows if e and e["segments"]["labels_correct"])
    within = sum(1 for *_, e, _ in rows if e and e["segments"]["labels_correct"]
                 and e["segments"]["boundary_error_frames_max"] <= 3)
    section += ["", f"Labels right in {ok} of {len(rows)} demos; boundaries within ±3 frames in {within} of them.", ""]
    print("\n".join(section))
    if args.print_only:
        return 0
    out = pathlib.Path(args.out)
    text = out.read_text() if out.exists() else "# Results\n\n"
    lines = text.split("\n")
    try:
        start = lines.index("## Grounding on sim demos")
        end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
        lines[start:end] = section
    except ValueError:
        lines[1:1] = ["", *section]
    out.write_text("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Grounds a recorded demo of every sim task and variant and writes the table to docs/RESULTS.md.

    python infra/bench/grounding_results.py --fmimic target/release/fmimic [--width 320 --height 240 --fps 10]

Each demo is recorded by the sim's scripted demonstrator (`fmimic sim record`), grounded by
`fmimic ground --eval`, and scored against the recording's ground truth.
"""

from __future__ import annotations

import argparse
import json
import pathlib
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
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--smooth", action="store_true", help="ground with track smoothing")
    ap.add_argument("--out", default=str(pathlib.Path(__file__).resolve().parents[2] / "docs" / "RESULTS.md"))
    args = ap.parse_args()
    tasks = json.loads(run([args.fmimic, "sim", "tasks", "--json"]))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for t in tasks:
            for variant in t["variants"]:
                demo = pathlib.Path(tmp) / f"{t['name']}-{variant}.mcap"
                run([args.fmimic, "sim", "record", "--task", t["name"], "--variant", variant, "--seed", str(args.seed),
                     "--width", str(args.width), "--height", str(args.height), "--fps", str(args.fps), "--out", str(demo)])
                try:
                    e = json.loads(run([args.fmimic, "--data", tmp, "ground", str(demo), "--eval"]
                                       + (["--smooth"] if args.smooth else [])))
                except RuntimeError as err:
                    rows.append((t["name"], variant, None, str(err).splitlines()[-1][:80]))
                    continue
                rows.append((t["name"], variant, e, ""))
                print(t["name"], variant, "done", file=sys.stderr)
    lines = [
        "# Results",
        "",
        "## Grounding on sim demos",
        "",
        f"`python infra/bench/grounding_results.py --fmimic target/release/fmimic` — one demo per task and variant "
        f"(seed {args.seed}), {args.width}×{args.height} at {args.fps:g} Hz, recorded by the scripted demonstrator and "
        "scored by `fmimic ground --eval` against the recording's ground truth. Object errors are over every frame of "
        "every segment in which the object is tracked; rotation errors of rotationally symmetric objects (cups, plates, "
        "fruit) are not meaningful (no true rotation about their axis) and are shown as measured.",
        "",
        "| task | variant | segments (true) | labels right | boundary err max (frames) | object t med / p95 mm | object rot med / p95 ° | total s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, variant, e, err in rows:
        if e is None:
            lines.append(f"| {name} | {variant} | error: {err} | | | | | |")
            continue
        s, tr = e["segments"], e["tracking"]
        lines.append(
            f"| {name} | {variant} | {s['count']} ({s['expected_count']}) | {'yes' if s['labels_correct'] else 'no'} | "
            f"{s['boundary_error_frames_max']} | {fmt(tr['translation_mm']['median'])} / {fmt(tr['translation_mm']['p95'])} | "
            f"{fmt(tr['rotation_deg']['median'])} / {fmt(tr['rotation_deg']['p95'])} | {e['timing_s']['total']:.2f} |"
        )
    ok = sum(1 for _, _, e, _ in rows if e and e["segments"]["labels_correct"])
    lines += ["", f"Labels right in {ok} of {len(rows)} demos.", ""]
    pathlib.Path(args.out).write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

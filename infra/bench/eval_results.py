"""`fmimic eval` over the whole task suite, one process per task (in parallel), on several demo-seed
ranges; prints one table per range and one summary, and writes the merged JSON.

    python infra/bench/eval_results.py --fmimic target/release/fmimic --ranges 300-304,5200-5204,91000-91004
        [--tasks a,b | all] [--jobs 2] [--episodes 20] [--seed 1000] [--variants seen,unseen]
        [--demos 1,5] [--bias-mm 3 --bias-deg 1.5] [--baselines replay] [--out DIR]

Each (range, task) pair is its own `fmimic --data OUT/<range>/<task> eval --tasks <task> --json`
run, so its fleet, bank and recorded demos are its own; the reports are merged here: success
is averaged over the tasks per variant and demo count (a task whose learning failed counts 0),
the reported × true matrices and the failure kinds are summed. Nothing is tuned here: the
numbers are `fmimic eval`'s.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import pathlib
import subprocess
import sys


def tasks_of(fmimic: str, names: str) -> list[str]:
    if names != "all":
        return [t for t in names.split(",") if t]
    out = subprocess.run([fmimic, "sim", "tasks", "--json"], capture_output=True, text=True, check=True)
    value = json.loads(out.stdout)
    return sorted(t["name"] for t in value) if isinstance(value, list) else sorted(value)


def run_one(args, rng: str, task: str) -> dict:
    data = pathlib.Path(args.out) / rng / task
    data.mkdir(parents=True, exist_ok=True)
    cmd = [args.fmimic, "--data", str(data), "eval", "--tasks", task, "--demo-seeds", rng,
           "--demos", args.demos, "--episodes", str(args.episodes), "--seed", str(args.seed),
           "--variants", args.variants, "--noise-mm", str(args.noise_mm), "--noise-deg", str(args.noise_deg),
           "--bias-mm", str(args.bias_mm), "--bias-deg", str(args.bias_deg), "--json"]
    if args.baselines:
        cmd += ["--baselines", args.baselines]
    with open(data / "eval.log", "w") as log:
        out = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=log, text=True)
    if out.returncode != 0:
        tail = (data / "eval.log").read_text()[-600:]
        raise RuntimeError(f"{task} on demo seeds {rng}: fmimic eval exited {out.returncode}: {tail}")
    return json.loads(out.stdout)


AGREEMENT_KEYS = ("reported_success_true_success", "reported_success_true_failure",
                  "reported_failure_true_success", "reported_failure_true_failure")


def merge(reports: dict[str, dict], variants: list[str], demos: list[int]) -> dict:
    tasks = {}
    for r in reports.values():
        tasks.update(r["tasks"])
    success, replay = {}, {}
    agreement = dict.fromkeys(AGREEMENT_KEYS, 0)
    failures: dict[str, int] = {}
    for v in variants:
        for n in demos:
            cells = [t["by_demos"].get(str(n), {}).get("by_variant", {}).get(v) for t in tasks.values()]
            success.setdefault(v, {})[n] = sum(c["success"] if c else 0.0 for c in cells) / max(len(cells), 1)
            if any(c and c.get("replay_success") is not None for c in cells):
                replay.setdefault(v, {})[n] = sum((c or {}).get("replay_success") or 0.0 for c in cells) / max(len(cells), 1)
            for c in cells:
                if not c:
                    continue
                for k in AGREEMENT_KEYS:
                    agreement[k] += c["agreement"][k]
                for k, count in c["failures"].items():
                    failures[k] = failures.get(k, 0) + count
    total = sum(agreement.values())
    agree = agreement["reported_success_true_success"] + agreement["reported_failure_true_failure"]
    return {"tasks": tasks, "success": success, "replay_success": replay, "agreement": agreement,
            "agreement_rate": agree / total if total else 1.0, "failures": failures}


def cell_text(task: dict, n: int, v: str, replay: bool) -> str:
    c = task["by_demos"].get(str(n), {})
    cell = c.get("by_variant", {}).get(v)
    if cell is None:
        return " no skill" if c.get("learn_error") else " –"
    a = cell["agreement"]
    total = sum(a[k] for k in AGREEMENT_KEYS)
    rate = (a["reported_success_true_success"] + a["reported_failure_true_failure"]) / total if total else 1.0
    text = f" {cell['success']:.2f}"
    if replay:
        r = cell.get("replay_success")
        text += f" / {r:.2f}" if r is not None else " / –"
    return text + f" ({rate:.2f})"


def print_range(rng: str, merged: dict, variants: list[str], demos: list[int], replay: bool) -> None:
    head = " | ".join(f"{n} demo(s)" for n in demos)
    print(f"\n### demo seeds {rng}\n")
    print(f"| task | variant | {head} |")
    print("|---|---|" + "---|" * len(demos))
    for name, t in sorted(merged["tasks"].items()):
        for v in variants:
            print(f"| {name} | {v} |" + " |".join(cell_text(t, n, v, replay) for n in demos) + " |")
    for v in variants:
        row = []
        for n in demos:
            text = f" **{merged['success'][v][n]:.2f}**"
            if replay and v in merged["replay_success"]:
                text += f" / {merged['replay_success'][v][n]:.2f}"
            row.append(text)
        print(f"| **overall** | {v} |" + " |".join(row) + " |")
    a = merged["agreement"]
    print(f"\nreported × true (success/success, success/failure, failure/success, failure/failure): "
          f"{a['reported_success_true_success']}, {a['reported_success_true_failure']}, "
          f"{a['reported_failure_true_success']}, {a['reported_failure_true_failure']} — agreement "
          f"{merged['agreement_rate']:.3f}")
    kinds = sorted(merged["failures"].items(), key=lambda kv: (-kv[1], kv[0]))[:12]
    if kinds:
        print("\nfailures by kind:")
        for k, count in kinds:
            print(f"- {count} × {k}")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--fmimic", required=True)
    ap.add_argument("--ranges", required=True, help="comma-separated demo-seed ranges A-B")
    ap.add_argument("--tasks", default="all")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--variants", default="seen,unseen")
    ap.add_argument("--demos", default="1,5")
    ap.add_argument("--noise-mm", type=float, default=5.0)
    ap.add_argument("--noise-deg", type=float, default=2.0)
    ap.add_argument("--bias-mm", type=float, default=0.0)
    ap.add_argument("--bias-deg", type=float, default=0.0)
    ap.add_argument("--baselines", default="")
    ap.add_argument("--out", default="eval-results")
    args = ap.parse_args()
    ranges = [r for r in args.ranges.split(",") if r]
    tasks = tasks_of(args.fmimic, args.tasks)
    variants = args.variants.split(",")
    demos = [int(n) for n in args.demos.split(",")]
    reports: dict[str, dict[str, dict]] = {r: {} for r in ranges}
    with cf.ThreadPoolExecutor(max_workers=args.jobs) as pool:
        futures = {pool.submit(run_one, args, r, t): (r, t) for r in ranges for t in tasks}
        for f in cf.as_completed(futures):
            r, t = futures[f]
            reports[r][t] = f.result()
            print(f"done: {t} on demo seeds {r}", file=sys.stderr, flush=True)
    merged = {r: merge(reports[r], variants, demos) for r in ranges}
    print(f"`{' '.join(sys.argv)}`")
    print(f"\nsuccess (sim predicate){' / replay baseline' if args.baselines else ''} and, in brackets, "
          f"the share of episodes whose report agrees with it; {args.episodes} episodes per cell from seed "
          f"{args.seed}; noise σ {args.noise_mm} mm / {args.noise_deg}°, bias {args.bias_mm} mm / {args.bias_deg}°")
    for r in ranges:
        print_range(r, merged[r], variants, demos, bool(args.baselines))
    out = pathlib.Path(args.out) / "merged.json"
    out.write_text(json.dumps(merged, indent=1))
    print(f"\n(JSON: {out})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

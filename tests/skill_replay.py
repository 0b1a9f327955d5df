#!/usr/bin/env python3
"""Learned skills replayed open-loop through the robot bridge on fresh seeds.

For each task: record N scripted demos (seen variant, seeds 0..N-1), learn them with
`fmimic learn`, then for each evaluation seed reset the simulated robot, read the true object
poses from it (perception noise off), ask `fmimic skill plan` for the open-loop plan on that
scene (with the object boxes and models the edge would perceive, from the bridge's
`object_boxes`), send every step as a bridge command (`set_gripper`, `move_to`) and ask the
task's success predicate. Prints a table (or JSON) of success per task and number of demos.

    python tests/skill_replay.py --fmimic target/release/fmimic --tasks pick_up_cup --demos 1,5 --episodes 20

The bridge's command handlers run in-process (the same code `fmimic sim serve` puts on Zenoh).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "sim"))

from fmimic_sim import protocol as p  # noqa: E402
from fmimic_sim.bridge import BridgeConfig, RobotSim  # noqa: E402

SPEED_M_S = 0.25
SPEED_RAD_S = 1.5


def record(fmimic: str, task: str, seed: int, out: Path, width: int, height: int, fps: float) -> None:
    cmd = [fmimic, "sim", "record", "--task", task, "--variant", "seen", "--seed", str(seed),
           "--out", str(out), "--width", str(width), "--height", str(height), "--fps", str(fps)]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def pose_json(packed: bytes) -> dict:
    t, q = p.unpack_pose(packed)
    return {"translation": [float(x) for x in t], "rotation_xyzw": [float(x) for x in q]}


def category(name: str) -> str:
    """A category word from an object name, as the edge names a perceived box's (`block_2` ->
    `block`: edge/src/robot/object_boxes.rs)."""
    return name.rstrip("0123456789_")


def perceived_properties(boxes: dict) -> dict[str, dict]:
    """The object properties the edge perceives from the robot's `object_boxes` reply
    (`properties_of_boxes`), by name, as `ObjectProperties` JSON."""
    return {b["name"]: {"name": b["name"], "category": category(b["name"]),
                        "bbox_size_m": [float(x) for x in b["bbox_size_m"]],
                        "object_from_bbox": pose_json(b["object_from_bbox"]), "mesh": None}
            for b in boxes["objects"]}


def perceived_models(boxes: dict) -> dict[str, dict]:
    """The models the robot perceives its objects with (`object_boxes`' `model`), by name, as
    `ObjectMesh` JSON."""
    return {b["name"]: {"schema_version": b["model"]["schema_version"],
                        "vertices": p.unpack_f64(b["model"]["vertices"]).reshape(-1, 3).tolist(),
                        "triangles": b["model"]["triangles"]}
            for b in boxes["objects"] if b.get("model")}


def scene_of(observation: dict, properties: dict[str, dict], models: dict[str, dict] | None = None) -> list[dict]:
    scene = []
    for o in observation["objects"]:
        obj = {"name": o["name"], "world_from_object": pose_json(o["world_from_object"])}
        if o["name"] in properties:
            obj["properties"] = properties[o["name"]]
            if models and o["name"] in models:
                obj["model"] = models[o["name"]]
        scene.append(obj)
    return scene


def run_episode(fmimic: str, learned: Path, task: str, seed: int, work: Path) -> dict:
    sim = RobotSim(BridgeConfig("replay", noise_translation_m=0.0, noise_rotation_rad=0.0))
    obs = sim.handle({"command": {"reset": {"task": task, "variant": "seen", "seed": seed}}})["observation"]
    scene_path = work / f"scene-{seed}.json"
    # The boxes the edge would ask the robot for (`object_boxes`), as it perceives them.
    boxes = sim.handle({"command": "object_boxes"})["object_boxes"]
    scene_path.write_text(json.dumps(scene_of(obs, perceived_properties(boxes), perceived_models(boxes))))
    planned = subprocess.run([fmimic, "skill", "plan", "--skills", str(learned), "--scene", str(scene_path), "--json"],
                             capture_output=True, text=True)
    if planned.returncode != 0:
        return {"seed": seed, "success": False, "error": planned.stderr.strip()[-300:]}
    planned = json.loads(planned.stdout)
    steps = planned["steps"]
    for step in steps:
        ((kind, fields),) = step.items()
        if kind == "set_gripper":
            sim.handle({"command": {"set_gripper": {"width_m": fields["width_m"], "max_force_n": fields["max_force_n"]}}})
        else:
            pose = fields["world_from_gripper"]
            packed = p.pack_pose(pose["translation"], pose["rotation_xyzw"])
            try:
                sim.handle({"command": {"move_to": {"world_from_gripper": packed, "max_linear_speed_m_s": SPEED_M_S,
                                                    "max_angular_speed_rad_s": SPEED_RAD_S}}})
            except Exception as e:  # a refused command (out of workspace) fails the episode
                return {"seed": seed, "success": False, "error": f"{fields['label']}: {e}"}
    success = sim.handle({"command": "query_success"})["success"]["success"]
    result = {"seed": seed, "success": bool(success), "steps": len(steps)}
    if planned.get("symmetry_turns_rad"):
        result["symmetry_turns_rad"] = planned["symmetry_turns_rad"]
        result["infeasible_as_given"] = planned.get("infeasible_as_given")
    if not planned.get("feasibility", {}).get("feasible", True):
        result["plan_problem"] = planned["feasibility"]["first_problem"]
    return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmimic", default=str(ROOT / "target" / "release" / "fmimic"))
    ap.add_argument("--tasks", required=True)
    ap.add_argument("--demos", default="1")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=1000)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--fps", type=float, default=10.0)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--demo-dir", help="where the recordings TASK-SEED.mcap are kept and reused (default: a temporary folder)")
    args = ap.parse_args(argv)
    results = []
    with tempfile.TemporaryDirectory(prefix="fmimic-replay-") as tmp:
        work = Path(tmp)
        for task in args.tasks.split(","):
            for n in [int(x) for x in args.demos.split(",")]:
                demos = []
                for seed in range(n):
                    path = (Path(args.demo_dir) if args.demo_dir else work) / f"{task}-{seed}.mcap"
                    if not path.exists():
                        record(args.fmimic, task, seed, path, args.width, args.height, args.fps)
                    demos.append(str(path))
                learned = work / f"{task}-{n}.json"
                t0 = time.time()
                out = subprocess.run([args.fmimic, "--data", str(work / "data"), "learn", *demos, "--out", str(learned), "--json"],
                                     capture_output=True, text=True)
                learn_s = time.time() - t0
                if out.returncode != 0:
                    results.append({"task": task, "demos": n, "error": out.stderr.strip()[-400:], "success": 0.0, "episodes": []})
                    continue
                summary = json.loads(out.stdout)
                episodes = [run_episode(args.fmimic, learned, task, s, work)
                            for s in range(args.first_seed, args.first_seed + args.episodes)]
                ok = sum(e["success"] for e in episodes)
                results.append({"task": task, "demos": n, "success": ok / len(episodes), "episodes": episodes,
                                "learn_s": learn_s, "skills": summary["skills"]})
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        print("| task | demos | success | skills (family, reproduction mm) | learn s |")
        print("|---|---|---|---|---|")
        for r in results:
            skills = "; ".join(
                f"{s['phase']}" + (f" {s['family']} {s['reproduction_error_mm']:.1f}" if s.get("family") else "")
                + (" (no program)" if s.get("program_error") else "")
                for s in r.get("skills", []))
            err = f" error: {r['error'][:80]}" if "error" in r else ""
            print(f"| {r['task']} | {r['demos']} | {r['success']:.2f} | {skills}{err} | {r.get('learn_s', 0):.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

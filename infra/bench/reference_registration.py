#!/usr/bin/env python3
"""Open3D reference for the registration kernels, on the clouds our example writes.

    cargo build --release -p fmimic-shared --example registration_reference
    ~/.cache/fmimic/venv/bin/python infra/bench/reference_registration.py DIR

Runs our example (RAYON_NUM_THREADS=1, then all cores) and this script's Open3D part
(OMP_NUM_THREADS=1, then all cores) in subprocesses, so the thread settings take effect before
each library starts, then prints a markdown table: accuracy against the ground truth and time,
ours vs Open3D. Parameters are read from DIR/params.json (written by our example), so both
sides use the same correspondence distances, criteria, normals and FPFH neighbourhoods.
"""
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "target" / "release" / "examples" / "registration_reference"


def error(estimate, truth):
    e = np.linalg.inv(estimate) @ truth
    angle = np.degrees(np.arccos(np.clip((np.trace(e[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))
    return float(np.linalg.norm(e[:3, 3]) * 1e3), float(angle)


def normals_away_from_centroid(o3d, cloud, radius, max_nn):
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=max_nn))
    pts, nrm = np.asarray(cloud.points), np.asarray(cloud.normals)
    flip = np.einsum("ij,ij->i", nrm, pts - pts.mean(axis=0)) < 0.0
    nrm[flip] *= -1.0
    cloud.normals = o3d.utility.Vector3dVector(nrm)


def run_open3d(directory: Path, out: Path):
    import open3d as o3d

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    o3d.utility.random.seed(0)
    params = json.loads((directory / "params.json").read_text())
    reg = o3d.pipelines.registration
    load = lambda p: o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.load(p)))
    p_icp, p_glob = params["icp"], params["global"]
    p2plane = reg.TransformationEstimationPointToPlane()

    icp_rows = []
    for k in range(params["icp_cases"]):
        case = directory / f"icp_{k}"
        source, target, truth = load(case / "source.npy"), load(case / "target.npy"), np.load(case / "truth.npy")
        t0 = time.perf_counter()
        normals_away_from_centroid(o3d, target, p_icp["normal_radius"], p_icp["normal_max_nn"])
        normals_ms = (time.perf_counter() - t0) * 1e3
        criteria = reg.ICPConvergenceCriteria(p_icp["relative_fitness"], p_icp["relative_rmse"], p_icp["max_iterations"])
        t0 = time.perf_counter()
        coarse = reg.registration_icp(source, target, p_icp["coarse_distance"], np.eye(4), p2plane, criteria)
        fine = reg.registration_icp(source, target, p_icp["fine_distance"], coarse.transformation, p2plane, criteria)
        icp_ms = (time.perf_counter() - t0) * 1e3
        mm, deg = error(fine.transformation, truth)
        icp_rows.append(dict(case=k, translation_mm=mm, rotation_deg=deg, fitness=fine.fitness,
                             inlier_rmse=fine.inlier_rmse, normals_ms=normals_ms, icp_ms=icp_ms))

    global_rows = []
    v = p_glob["voxel"]
    for k in range(params["global_cases"]):
        case = directory / f"global_{k}"
        source, target, truth = load(case / "source.npy"), load(case / "target.npy"), np.load(case / "truth.npy")
        t0 = time.perf_counter()
        feats = []
        for cloud in (source, target):
            down = cloud.voxel_down_sample(v)
            normals_away_from_centroid(o3d, down, p_glob["normal_radius"], p_glob["normal_max_nn"])
            fpfh = reg.compute_fpfh_feature(down, o3d.geometry.KDTreeSearchParamHybrid(radius=p_glob["fpfh_radius"], max_nn=p_glob["fpfh_max_nn"]))
            feats.append((down, fpfh))
        features_ms = (time.perf_counter() - t0) * 1e3
        (sd, sf), (td, tf) = feats
        d = p_glob["distance"]
        t0 = time.perf_counter()
        glob = reg.registration_ransac_based_on_feature_matching(
            sd, td, sf, tf, p_glob["mutual_filter"], d, reg.TransformationEstimationPointToPoint(False), 3,
            [reg.CorrespondenceCheckerBasedOnEdgeLength(p_glob["edge_length"]), reg.CorrespondenceCheckerBasedOnDistance(d)],
            reg.RANSACConvergenceCriteria(p_glob["max_iterations"], p_glob["confidence"]))
        global_ms = (time.perf_counter() - t0) * 1e3
        t0 = time.perf_counter()
        normals_away_from_centroid(o3d, target, p_glob["refine_normal_radius"], 30)
        refined = reg.registration_icp(source, target, p_glob["refine_distance"], glob.transformation, p2plane,
                                       reg.ICPConvergenceCriteria(max_iteration=p_glob["refine_max_iterations"]))
        refine_ms = (time.perf_counter() - t0) * 1e3
        gmm, gdeg = error(glob.transformation, truth)
        mm, deg = error(refined.transformation, truth)
        global_rows.append(dict(case=k, global_translation_mm=gmm, global_rotation_deg=gdeg, translation_mm=mm,
                                rotation_deg=deg, fitness=refined.fitness, inlier_rmse=refined.inlier_rmse,
                                features_ms=features_ms, global_ms=global_ms, refine_ms=refine_ms))
    out.write_text(json.dumps(dict(version=o3d.__version__, icp=icp_rows, global_=global_rows)))


def summary(rows, key):
    values = np.array([r[key] for r in rows])
    return float(np.median(values)), float(values.max())


def main():
    if len(sys.argv) >= 3 and sys.argv[1] == "--open3d-only":
        run_open3d(Path(sys.argv[2]), Path(sys.argv[3]))
        return
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    directory = Path(sys.argv[1])
    cores = os.cpu_count() or 1
    ours, theirs = {}, {}
    for threads in (1, cores):
        env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
        subprocess.run([str(EXAMPLE), str(directory)], env=env, check=True)
        ours[threads] = json.loads((directory / f"ours_threads{threads}.json").read_text())
        out = directory / f"open3d_threads{threads}.json"
        env = dict(os.environ, OMP_NUM_THREADS=str(threads))
        subprocess.run([sys.executable, __file__, "--open3d-only", str(directory), str(out)], env=env, check=True)
        theirs[threads] = json.loads(out.read_text())

    o, t = ours[1], theirs[1]
    ok = lambda rows: sum(r["translation_mm"] < 5.0 and r["rotation_deg"] < 2.0 for r in rows)
    print(f"Open3D {t['version']}, {len(o['icp'])} ICP cases, {len(o['global'])} global cases, {cores} cores\n")
    print("| measure | ours | Open3D |")
    print("|---|---|---|")
    for name, key in (("translation error, mm", "translation_mm"), ("rotation error, deg", "rotation_deg")):
        a, b = summary(o["icp"], key), summary(t["icp"], key)
        print(f"| point-to-plane ICP {name} (median / max) | {a[0]:.3f} / {a[1]:.3f} | {b[0]:.3f} / {b[1]:.3f} |")
    for name, key in (("global only, translation mm", "global_translation_mm"), ("global only, rotation deg", "global_rotation_deg"),
                      ("global + ICP, translation mm", "translation_mm"), ("global + ICP, rotation deg", "rotation_deg")):
        a, b = summary(o["global"], key), summary(t["global_"], key)
        print(f"| FPFH + RANSAC {name} (median / max) | {a[0]:.2f} / {a[1]:.2f} | {b[0]:.2f} / {b[1]:.2f} |")
    n = len(o["global"])
    print(f"| global + ICP within 5 mm / 2° | {ok(o['global'])} / {n} | {ok(t['global_'])} / {n} |")
    print("\n| time per case, ms (median) | threads | ours | Open3D | Open3D / ours |")
    print("|---|---|---|---|---|")
    for threads in (1, cores):
        o, t = ours[threads], theirs[threads]
        for name, rows_o, rows_t, key in (
            ("normals (5k points)", o["icp"], t["icp"], "normals_ms"),
            ("point-to-plane ICP, 2 stages", o["icp"], t["icp"], "icp_ms"),
            ("downsample + normals + FPFH, both clouds", o["global"], t["global_"], "features_ms"),
            ("RANSAC global registration", o["global"], t["global_"], "global_ms"),
            ("refinement (normals + ICP)", o["global"], t["global_"], "refine_ms"),
        ):
            a, b = summary(rows_o, key)[0], summary(rows_t, key)[0]
            print(f"| {name} | {threads} | {a:.2f} | {b:.2f} | {b / a:.2f} |")


if __name__ == "__main__":
    main()

"""Reference for the object tracking loop: Open3D point-to-plane ICP, frame to frame, on the
clouds `cloud/examples/grounding_speed.rs` exports (the same subsample our tracker uses, the same
model points and normals, the same first pose), with the same constant-velocity prediction and
the same two stages (3 d, then d, at most 40 iterations each). Open3D has no re-detection: a
frame it loses keeps the last pose. Errors are taken modulo the object's symmetry as
`object_symmetry.rs` does.

    OMP_NUM_THREADS=2 python infra/bench/reference_tracking.py OUT_DIR OBJECT...
"""

import json
import sys
import time

import numpy as np
import open3d as o3d


def iso(pose):
    w, x, y, z = pose["q"]
    m = np.eye(4)
    m[:3, :3] = o3d.geometry.get_rotation_matrix_from_quaternion([w, x, y, z])
    m[:3, 3] = pose["t"]
    return m


def angle(r):
    return float(np.degrees(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0))))


def rotation_between(a, b):
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3) if c > 0 else None
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k * (1.0 / (1.0 + c))


def symmetric_error(est, ref, sym):
    """(translation mm, rotation deg) of `est` against `ref` modulo the symmetry."""
    x = np.linalg.inv(ref) @ est
    r_x = x[:3, :3]
    c = np.array(sym["center"])

    def with_rs(r_s):
        origin = ref[:3, :3] @ (c - r_s @ c) + ref[:3, 3]
        return float(np.linalg.norm(est[:3, 3] - origin)) * 1e3, angle(r_s.T @ r_x)

    if sym["spherical"]:
        return with_rs(r_x)
    best = None
    for q in sym["discrete"]:
        d = o3d.geometry.get_rotation_matrix_from_quaternion(q)
        if sym["axis"] is not None:
            a = np.array(sym["axis"])
            m_a = r_x @ (d.T @ a)
            w = rotation_between(m_a, a)
            if w is None:
                continue
            e = with_rs(w @ r_x)
        else:
            e = with_rs(d)
        if best is None or e[1] < best[1]:
            best = e
    return best if best is not None else with_rs(np.eye(3))


def track(doc, points):
    target = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(doc["model_points"])))
    target.normals = o3d.utility.Vector3dVector(np.array(doc["model_normals"]))
    d = doc["tracking_distance_m"]
    criteria = o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=40)
    last = iso(doc["first_pose"])
    previous = None
    errors = []
    started = time.perf_counter()
    for f in doc["frames"]:
        if f["frame"] < doc["first_frame"]:
            continue
        source_points = points[f["offset"] : f["offset"] + f["count"]]
        if len(source_points) < doc["min_points"]:
            continue
        source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(source_points))
        if f["frame"] == doc["first_frame"]:
            pose = last
        else:
            predicted = last if previous is None else last @ np.linalg.inv(previous) @ last
            object_from_camera = np.linalg.inv(predicted)
            fitness = 0.0
            for distance in (3.0 * d, d):
                estimation = o3d.pipelines.registration.TransformationEstimationPointToPlane(
                    o3d.pipelines.registration.HuberLoss(distance / 2.0)
                )
                r = o3d.pipelines.registration.registration_icp(
                    source, target, distance, object_from_camera, estimation, criteria
                )
                object_from_camera = r.transformation
                fitness = r.fitness
            pose = np.linalg.inv(object_from_camera)
            if fitness >= 0.5:
                previous, last = last, pose
            else:
                previous = None
        if f["truth"] is not None:
            errors.append(symmetric_error(pose, iso(f["truth"]), doc["symmetry"]))
    seconds = time.perf_counter() - started
    t = np.array([e[0] for e in errors])
    r = np.array([e[1] for e in errors])
    return {
        "seconds": seconds,
        "frames": len(errors),
        "translation_mm_median": float(np.median(t)),
        "translation_mm_p95": float(np.percentile(t, 95, method="closest_observation")),
        "rotation_deg_median": float(np.median(r)),
        "rotation_deg_p95": float(np.percentile(r, 95, method="closest_observation")),
    }


def main():
    out, objects = sys.argv[1], sys.argv[2:]
    report = {"open3d": o3d.__version__}
    for name in objects:
        doc = json.load(open(f"{out}/{name}.json"))
        points = np.fromfile(f"{out}/{name}.bin", dtype="<f8").reshape(-1, 3)
        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
        report[name] = track(doc, points)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()

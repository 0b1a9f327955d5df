"""Solves the same object-track smoothing graphs as `pose_smoothing.rs` with GTSAM and compares.

    cargo run --release -p fmimic-cloud --example smoothing_reference -- tracks.json DEMO.mcap…
    python infra/bench/reference_smoothing.py tracks.json

Per chain of a track: variables X_k (Pose3) for every frame; for each ICP estimate Z_k a rotation
factor Log(R_Z⁻¹ R_k) and a translation factor t_k − t_Z, each with a robust Huber noise model of
σ / fitness; for each three consecutive frames a zero-acceleration factor on rotation
Log((R_{k−1}⁻¹ R_k)⁻¹ R_k⁻¹ R_{k+1}) and on translation t_{k+1} − 2 t_k + t_{k−1}, σ × dt².
All are `gtsam.CustomFactor`s (Python callbacks), so GTSAM's time includes that overhead.
Prints the largest pose difference between the two solutions and both solve times.
"""

from __future__ import annotations

import json
import sys
import time

import gtsam
import numpy as np


def hat(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def so3_right_jacobian_inverse(phi):
    """J_r⁻¹(φ) = I + ½ φ^ + (1/θ² − (1 + cos θ) / (2 θ sin θ)) φ^²."""
    theta = np.linalg.norm(phi)
    c = 1.0 / 12.0 + theta**2 / 720.0 if theta < 1e-4 else 1.0 / theta**2 - (1 + np.cos(theta)) / (2 * theta * np.sin(theta))
    k = hat(phi)
    return np.eye(3) + 0.5 * k + c * k @ k


def pose(p):
    w, x, y, z = p["q"]
    return gtsam.Pose3(gtsam.Rot3.Quaternion(w, x, y, z), np.array(p["t"], dtype=float))


def unary_rotation(z: gtsam.Pose3):
    rz = z.rotation()

    def error(this, values, jacobians):
        x = values.atPose3(this.keys()[0])
        r = gtsam.Rot3.Logmap(rz.between(x.rotation()))
        if jacobians is not None:
            j = np.zeros((3, 6))
            j[:, :3] = so3_right_jacobian_inverse(r)
            jacobians[0] = j
        return r

    return error


def unary_translation(z: gtsam.Pose3):
    tz = z.translation()

    def error(this, values, jacobians):
        x = values.atPose3(this.keys()[0])
        if jacobians is not None:
            j = np.zeros((3, 6))
            j[:, 3:] = x.rotation().matrix()
            jacobians[0] = j
        return x.translation() - tz

    return error


def motion_rotation(this, values, jacobians):
    a, b, c = (values.atPose3(k).rotation() for k in this.keys())
    da, db = a.between(b), b.between(c)
    e = da.between(db)
    r = gtsam.Rot3.Logmap(e)
    if jacobians is not None:
        jr = so3_right_jacobian_inverse(r)
        db_t, e_t = db.matrix().T, e.matrix().T
        for i, m in enumerate((jr @ db_t, -jr @ (e_t + db_t), jr)):
            j = np.zeros((3, 6))
            j[:, :3] = m
            jacobians[i] = j
    return r


def motion_translation(this, values, jacobians):
    a, b, c = (values.atPose3(k) for k in this.keys())
    if jacobians is not None:
        for i, (p, s) in enumerate(((a, 1.0), (b, -2.0), (c, 1.0))):
            j = np.zeros((3, 6))
            j[:, 3:] = s * p.rotation().matrix()
            jacobians[i] = j
    return c.translation() - 2.0 * b.translation() + a.translation()


def solve(chain, params):
    dt = chain["frame_period_s"]
    first, last = chain["first_frame"], chain["last_frame"]
    huber = gtsam.noiseModel.mEstimator.Huber.Create(params["huber_k"])
    graph = gtsam.NonlinearFactorGraph()
    initial = gtsam.Values()
    measured = {m["frame"]: m for m in chain["measurements"]}
    previous = None
    for f in range(first, last + 1):
        if f in measured:
            previous = pose(measured[f])
        initial.insert(f, previous)
    for f, m in measured.items():
        z, fit = pose(m), m["fitness"]
        for sigma, fn in ((params["prior_sigma_rad"], unary_rotation(z)), (params["prior_sigma_m"], unary_translation(z))):
            noise = gtsam.noiseModel.Robust.Create(huber, gtsam.noiseModel.Isotropic.Sigma(3, sigma / fit))
            graph.add(gtsam.CustomFactor(noise, [f], fn))
    rot_noise = gtsam.noiseModel.Isotropic.Sigma(3, params["angular_acceleration_sigma_rad_s2"] * dt * dt)
    lin_noise = gtsam.noiseModel.Isotropic.Sigma(3, params["acceleration_sigma_m_s2"] * dt * dt)
    for f in range(first + 1, last):
        graph.add(gtsam.CustomFactor(rot_noise, [f - 1, f, f + 1], motion_rotation))
        graph.add(gtsam.CustomFactor(lin_noise, [f - 1, f, f + 1], motion_translation))
    lm = gtsam.LevenbergMarquardtParams()
    lm.setRelativeErrorTol(params["relative_tolerance"])
    lm.setAbsoluteErrorTol(0.0)
    lm.setMaxIterations(params["max_iterations"])
    t0 = time.perf_counter()
    optimizer = gtsam.LevenbergMarquardtOptimizer(graph, initial, lm)
    result = optimizer.optimize()
    seconds = time.perf_counter() - t0
    return result, seconds, graph.error(result), optimizer.iterations()


def main() -> int:
    doc = json.load(open(sys.argv[1]))
    params = doc["params"]
    rows, worst_t, worst_r, rust_ms, gtsam_ms = [], 0.0, 0.0, {}, 0.0
    for c in doc["chains"]:
        result, seconds, err, iters = solve(c, params)
        dt_max, dr_max = 0.0, 0.0
        for s in c["smoothed"]:
            ours, theirs = pose(s), result.atPose3(s["frame"])
            dt_max = max(dt_max, np.linalg.norm(ours.translation() - theirs.translation()))
            dr_max = max(dr_max, np.linalg.norm(gtsam.Rot3.Logmap(ours.rotation().between(theirs.rotation()))))
        worst_t, worst_r = max(worst_t, dt_max), max(worst_r, dr_max)
        rust_ms[(c["demo"], c["object"])] = c["track_solve_ms_median"]
        gtsam_ms += seconds * 1e3
        rows.append((c["demo"], c["object"], c["first_frame"], c["last_frame"], len(c["measurements"]),
                     c["iterations"], iters, c["final_cost"], err, dt_max, dr_max, seconds * 1e3))
    print("| demo | object | frames | estimates | iterations ours / GTSAM | cost ours / GTSAM | max Δt m | max ΔR rad | GTSAM ms |")
    print("|---|---|---|---|---|---|---|---|---|")
    for d, o, f0, f1, n, it, git, cost, gcost, dtm, drm, ms in rows:
        print(f"| {d} | {o} | {f0}–{f1} | {n} | {it} / {git} | {cost:.6g} / {gcost:.6g} | {dtm:.2e} | {drm:.2e} | {ms:.1f} |")
    total_rust = sum(rust_ms.values())
    print(f"\nchains {len(rows)}: max Δt {worst_t:.2e} m, max ΔR {worst_r:.2e} rad; "
          f"solve time ours {total_rust:.1f} ms (whole tracks, median of 5), GTSAM {gtsam_ms:.1f} ms, "
          f"GTSAM / ours {gtsam_ms / max(total_rust, 1e-9):.1f}×")
    return 0


if __name__ == "__main__":
    sys.exit(main())

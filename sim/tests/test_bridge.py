"""The robot bridge over real Zenoh sessions on loopback: commands work, bad requests get error
replies, and the bridge keeps serving. Every wait is bounded."""

import math
import os
import socket
import subprocess
import sys
import tempfile
import time

import cbor2
import mujoco
import numpy as np
import pytest
import zenoh

from fmimic_sim import protocol as p
from fmimic_sim.bridge import BridgeConfig, RobotSim, handle_bytes, quat_xyzw, rot_exp, rot_of_xyzw, zenoh_config

TIMEOUT_S = 20.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _bridge_env() -> dict:
    """The environment a bridge subprocess runs in: this checkout's `fmimic_sim` importable."""
    return dict(os.environ, PYTHONPATH=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _start_bridge(robot: str, attempts: int = 3) -> tuple[subprocess.Popen, int]:
    """Starts a Zenoh bridge listening on a free loopback port and waits for its "ready" line.

    The port is free when asked for but another process may take it before the bridge binds it;
    a bridge that exits before it is ready is retried on a new port, and the last one's stderr
    names the cause when every attempt fails."""
    env = _bridge_env()
    errors = []
    for _ in range(attempts):
        port = _free_port()
        log = tempfile.TemporaryFile(mode="w+")  # a file, not a pipe: a chatty bridge never blocks
        proc = subprocess.Popen(
            [sys.executable, "-m", "fmimic_sim.bridge", "--robot", robot, "--listen", f"tcp/127.0.0.1:{port}"],
            stdout=subprocess.PIPE, stderr=log, env=env, text=True,
        )
        deadline = time.monotonic() + TIMEOUT_S
        line = ""
        while time.monotonic() < deadline and not line.startswith("ready") and proc.poll() is None:
            line = proc.stdout.readline()
        if line.startswith("ready"):
            return proc, port
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=TIMEOUT_S)
        log.seek(0)
        errors.append(f"port {port}: exit {proc.returncode}: {log.read()[-2000:]}")
    raise RuntimeError(f"bridge {robot} did not become ready:\n" + "\n".join(errors))


def _request(rid: int, command) -> bytes:
    return cbor2.dumps({"schema_version": 1, "request_id": rid, "command": command})


def _reply(data: bytes) -> tuple[str, dict]:
    msg = p.decode(data)
    return p.variant(msg["response"])


@pytest.fixture(scope="module")
def bridge():
    proc, port = _start_bridge("r_test")
    session = zenoh.open(zenoh_config([], [f"tcp/127.0.0.1:{port}"]))
    key = p.Keys().robot("r_test", "command")

    def call(payload: bytes) -> tuple[str, dict]:
        deadline = time.monotonic() + TIMEOUT_S
        while time.monotonic() < deadline:  # the first query may race the route setup
            for reply in session.get(key, payload=payload, timeout=TIMEOUT_S):
                assert reply.ok is not None, "bridge answered with a Zenoh error"
                return _reply(reply.ok.payload.to_bytes())
            time.sleep(0.05)
        raise TimeoutError("no reply from the bridge")

    yield call, proc
    session.close()
    proc.terminate()
    proc.wait(timeout=TIMEOUT_S)


def test_command_before_reset_is_refused(bridge):
    call, _ = bridge
    name, fields = call(_request(1, "observe"))
    assert name == "error" and fields["code"] == "not_reset"


def test_reset_observe_move_and_grip(bridge):
    call, _ = bridge
    name, fields = call(_request(2, {"reset": {"task": "pick_up_cup", "variant": "seen", "seed": 3}}))
    assert name == "observation", fields
    names = [o["name"] for o in fields["objects"]]
    assert "cup" in names

    # Perceived poses scatter around the truth with the configured σ = 5 mm.
    from fmimic_sim import reset
    truth = reset("pick_up_cup", 3, "seen").body_pose("cup")[0]
    seen = []
    for i in range(40):
        _, obs = call(_request(10 + i, "observe"))
        cup = next(o for o in obs["objects"] if o["name"] == "cup")
        seen.append(p.unpack_pose(cup["world_from_object"])[0])
    err = np.array(seen) - truth
    assert np.all(np.abs(err.mean(axis=0)) < 0.004), err.mean(axis=0)
    assert 0.002 < err.std() < 0.009, err.std()

    goal = np.array([0.05, -0.05, 0.25])
    q = [1.0, 0.0, 0.0, 0.0]  # Rx(pi): fingers down
    name, fields = call(_request(60, {"move_to": {"world_from_gripper": p.pack_pose(goal, q),
                                                  "max_linear_speed_m_s": 0.3, "max_angular_speed_rad_s": 2.0}}))
    assert name == "motion" and fields["reached"], fields
    t, _ = p.unpack_pose(fields["observation"]["gripper"]["world_from_gripper"])
    assert np.linalg.norm(t - goal) < 0.005

    name, fields = call(_request(61, {"set_gripper": {"width_m": 0.02, "max_force_n": 20.0}}))
    assert name == "motion" and abs(fields["observation"]["gripper"]["width_m"] - 0.02) < 0.003

    # Down onto the table: contact is felt before the distance runs out.
    name, fields = call(_request(62, {"move_until_contact": {"direction_in_world": [0, 0, -1], "max_distance_m": 0.24,
                                                             "speed_m_s": 0.1, "force_threshold_n": 3.0}}))
    assert name == "motion" and fields["reached"] and fields["in_contact"], fields
    t, _ = p.unpack_pose(fields["observation"]["gripper"]["world_from_gripper"])
    assert t[2] < 0.05

    name, fields = call(_request(63, "query_success"))
    assert name == "success" and fields["success"] is False


@pytest.mark.parametrize(
    "payload, code",
    [
        (b"\xff\x00garbage", "bad_request"),
        (cbor2.dumps({"schema_version": 9, "request_id": 1, "command": "observe"}), "bad_request"),
        (_request(5, {"reset": {"task": "no_such_task", "variant": "seen", "seed": 1}}), "unknown_task"),
        (_request(5, {"reset": {"task": "pick_up_cup", "variant": "seen", "seed": -4}}), "bad_request"),
        (_request(5, {"reset": {"task": "pick_up_cup", "variant": "sideways", "seed": 1}}), "bad_request"),
        (_request(5, {"teleport": {}}), "bad_request"),
        (_request(5, {"move_to": {"world_from_gripper": p.pack_pose([3.0, 0, 0.2], [1, 0, 0, 0]),
                                  "max_linear_speed_m_s": 0.2, "max_angular_speed_rad_s": 1.0}}), "out_of_workspace"),
        (_request(5, {"move_to": {"world_from_gripper": b"\x00" * 10,
                                  "max_linear_speed_m_s": 0.2, "max_angular_speed_rad_s": 1.0}}), "bad_request"),
        (_request(5, {"set_gripper": {"width_m": math.nan, "max_force_n": 1.0}}), "bad_request"),
    ],
)
def test_bad_requests_get_error_replies_and_the_bridge_keeps_serving(bridge, payload, code):
    call, proc = bridge
    call(_request(99, {"reset": {"task": "reach_target", "variant": "seen", "seed": 1}}))
    name, fields = call(payload)
    assert name == "error" and fields["code"] == code, fields
    assert proc.poll() is None
    name, _ = call(_request(100, "observe"))
    assert name == "observation"


def test_handle_bytes_never_raises_on_hostile_input():
    sim = RobotSim(BridgeConfig("r"))
    rng = np.random.default_rng(0)
    for n in range(200):
        junk = rng.integers(0, 256, size=int(rng.integers(0, 64)), dtype=np.uint8).tobytes()
        name, fields = _reply(handle_bytes(sim, junk))
        assert name == "error"
    deep = b"\x81" * 5000 + b"\x00"  # 5000 nested arrays
    assert _reply(handle_bytes(sim, deep))[0] == "error"


def test_several_bridges_serve_side_by_side():
    """Two bridges on one machine, each its own robot and scene, queried from one session."""
    procs, ports = [], []
    try:
        for i in range(2):
            proc, port = _start_bridge(f"side{i}")
            procs.append(proc)
            ports.append(port)
        session = zenoh.open(zenoh_config([], [f"tcp/127.0.0.1:{p}" for p in ports]))
        try:
            def call(robot: str, payload: bytes):
                deadline = time.monotonic() + TIMEOUT_S
                while time.monotonic() < deadline:
                    for reply in session.get(p.Keys().robot(robot, "command"), payload=payload, timeout=TIMEOUT_S):
                        return _reply(reply.ok.payload.to_bytes())
                    time.sleep(0.05)
                raise TimeoutError(robot)

            tasks = {"side0": "pick_up_cup", "side1": "stack_block"}
            for robot, task in tasks.items():
                name, fields = call(robot, _request(1, {"reset": {"task": task, "variant": "seen", "seed": 2}}))
                assert name == "observation", fields
            for robot, task in tasks.items():
                _, obs = call(robot, _request(2, "observe"))
                names = {o["name"] for o in obs["objects"]}
                assert ("cup" in names) == (task == "pick_up_cup"), names
        finally:
            session.close()
    finally:
        for proc in procs:
            proc.terminate()
            proc.wait(timeout=TIMEOUT_S)


def test_a_taken_port_is_a_clear_error():
    """A bridge whose listen endpoint is taken says which, and exits; no traceback."""
    env = _bridge_env()
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        endpoint = f"tcp/127.0.0.1:{taken.getsockname()[1]}"
        done = subprocess.run([sys.executable, "-m", "fmimic_sim.bridge", "--robot", "r_taken", "--listen", endpoint],
                              capture_output=True, env=env, text=True, timeout=TIMEOUT_S)
    assert done.returncode == 2, done
    assert "cannot open the Zenoh session" in done.stderr and endpoint in done.stderr, done.stderr
    assert "Traceback" not in done.stderr, done.stderr


def _stdio_call(proc, payload: bytes) -> tuple[str, dict]:
    proc.stdin.write(len(payload).to_bytes(4, "little") + payload)
    proc.stdin.flush()
    header = proc.stdout.read(4)
    assert len(header) == 4, "bridge closed its stdout"
    return _reply(proc.stdout.read(int.from_bytes(header, "little")))


def test_stdio_mode_serves_length_prefixed_frames_and_ends_with_stdin():
    """`--stdio`: the same handlers over the process's pipes; bad frames get error replies."""
    env = _bridge_env()
    proc = subprocess.Popen(
        [sys.executable, "-m", "fmimic_sim.bridge", "--robot", "r_stdio", "--stdio", "--noise-mm", "0",
         "--noise-deg", "0"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
    )
    try:
        name, fields = _stdio_call(proc, _request(1, "observe"))
        assert name == "error" and fields["code"] == "not_reset", fields
        name, fields = _stdio_call(proc, _request(2, {"reset": {"task": "pick_up_cup", "variant": "seen", "seed": 3}}))
        assert name == "observation", fields
        cup = next(o for o in fields["objects"] if o["name"] == "cup")
        t, _ = p.unpack_pose(cup["world_from_object"])
        assert abs(t[2]) < 0.01, t  # the cup's origin is its bottom, on the table top (z = 0)
        name, fields = _stdio_call(proc, b"\xff\x00garbage")
        assert name == "error" and fields["code"] == "bad_request", fields
        name, fields = _stdio_call(proc, _request(3, "query_success"))
        assert name == "success" and fields["success"] is False
        proc.stdin.close()
        assert proc.wait(timeout=TIMEOUT_S) == 0
        assert b"serving on stdio" in proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=TIMEOUT_S)


def test_stdio_mode_refuses_an_oversized_frame():
    env = _bridge_env()
    proc = subprocess.Popen([sys.executable, "-m", "fmimic_sim.bridge", "--robot", "r_big", "--stdio"],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env)
    try:
        proc.stdin.write((p.MAX_MESSAGE_BYTES + 1).to_bytes(4, "little"))
        proc.stdin.flush()
        header = proc.stdout.read(4)
        name, fields = _reply(proc.stdout.read(int.from_bytes(header, "little")))
        assert name == "error" and "exceeds" in fields["message"], fields
        assert proc.wait(timeout=TIMEOUT_S) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=TIMEOUT_S)


def _object_boxes(sim: RobotSim, rid: int) -> dict:
    name, fields = _reply(handle_bytes(sim, _request(rid, "object_boxes")))
    assert name == "object_boxes", fields
    return {o["name"]: o for o in fields["objects"]}


def test_object_boxes_bound_each_objects_geoms_in_its_body_frame():
    sim = RobotSim(BridgeConfig("r_boxes"))
    name, fields = _reply(handle_bytes(sim, _request(1, "object_boxes")))
    assert name == "error" and fields["code"] == "not_reset"
    _reply(handle_bytes(sim, _request(2, {"reset": {"task": "take_lid_off_saucepan", "variant": "seen",
                                                   "seed": 1004}})))
    boxes = _object_boxes(sim, 3)
    observed = [o["name"] for o in sim.observation()["objects"]]
    assert sorted(boxes) == sorted(observed)
    m = sim.ep.model
    # The lid: a disc 4 mm wider than the pan (radius + wall) a side, 6 mm thick, under a knob
    # reaching 33 mm up (the sim builds cylinders as meshes: their box is of their vertices).
    lid, pan = boxes["lid"], boxes["saucepan"]
    t, q = p.unpack_pose(lid["object_from_bbox"])
    r = pan["bbox_size_m"][1] / 2 + 0.004
    assert np.allclose(lid["bbox_size_m"], [2 * r, 2 * r, 0.036], atol=1e-3)  # polygon sides
    assert np.allclose(t, [0.0, 0.0, 0.015], atol=1e-6) and np.allclose(q, [0, 0, 0, 1])
    # The saucepan's box reaches out along x to the end of its handle.
    t, _ = p.unpack_pose(pan["object_from_bbox"])
    g = m.geom("saucepan_handle").id
    handle_end = m.geom_pos[g][0] + m.geom_aabb[g][0] + m.geom_aabb[g][3]
    assert abs(t[0] + pan["bbox_size_m"][0] / 2 - handle_end) < 1e-6
    # Fixed per episode: perception noise lies in the poses, not in the boxes.
    assert _object_boxes(sim, 4) == boxes


def test_object_boxes_carry_the_model_each_object_is_perceived_with():
    sim = RobotSim(BridgeConfig("r_models"))
    for task, seed in (("peg_insertion", 1000), ("put_fruit_on_plate", 3), ("pick_up_cup", 2)):
        _reply(handle_bytes(sim, _request(1, {"reset": {"task": task, "variant": "seen", "seed": seed}})))
        for name, box in _object_boxes(sim, 2).items():
            model = box["model"]
            assert model["schema_version"] == 1
            v = p.unpack_f64(model["vertices"]).reshape(-1, 3)
            tri = np.array(model["triangles"])
            assert tri.ndim == 2 and tri.shape[1] == 3 and 0 <= tri.min() and tri.max() < len(v), name
            # The model's bounds are the box (spheres and cylinders as polyhedra inside it).
            t, _ = p.unpack_pose(box["object_from_bbox"])
            lo, hi = t - np.array(box["bbox_size_m"]) / 2, t + np.array(box["bbox_size_m"]) / 2
            assert np.all(v.min(axis=0) >= lo - 1e-6) and np.all(v.max(axis=0) <= hi + 1e-6), (task, name)
            assert np.allclose(v.max(axis=0) - v.min(axis=0), box["bbox_size_m"], atol=0.002), (task, name)


def test_a_bridge_without_object_boxes_refuses_it_as_a_bad_request():
    # What an edge meets at an older bridge: an unknown command is a bad request.
    sim = RobotSim(BridgeConfig("r_old"))
    name, fields = _reply(handle_bytes(sim, _request(1, "describe_the_universe")))
    assert name == "error" and fields["code"] == "bad_request"


# --- per-episode perception bias --------------------------------------------------------------

BIAS_M, BIAS_RAD = 0.02, math.radians(6.0)
SIGMA_M, SIGMA_RAD = 0.005, math.radians(2.0)  # the bridge's default noise
# A 3-vector of independent N(0, s²/n) components exceeds 5 s/√n with probability ~1e-5.
K_SIGMA = 5.0


def _sim(noise: bool, bias: bool, robot: str = "r_bias") -> RobotSim:
    return RobotSim(BridgeConfig(robot, noise_translation_m=SIGMA_M if noise else 0.0,
                                 noise_rotation_rad=SIGMA_RAD if noise else 0.0,
                                 bias_translation_m=BIAS_M if bias else 0.0,
                                 bias_rotation_rad=BIAS_RAD if bias else 0.0))


def _reset_bytes(sim: RobotSim, task: str, seed: int, rid: int = 1) -> bytes:
    return handle_bytes(sim, _request(rid, {"reset": {"task": task, "variant": "seen", "seed": seed}}))


def _observation(reply: bytes) -> dict:
    name, fields = _reply(reply)
    assert name in ("observation", "motion"), fields
    return fields if name == "observation" else fields["observation"]


def _rot_log(R: np.ndarray) -> np.ndarray:
    """The rotation vector of `R` (angle in [0, π] times its axis)."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    if q[0] < 0:
        q = -q
    s = np.linalg.norm(q[1:])
    return np.zeros(3) if s < 1e-15 else 2.0 * math.atan2(s, q[0]) * q[1:] / s


def _errors(sim: RobotSim, obs: dict) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per object, the perceived pose's error against the sim's true one, in the world frame:
    (perceived − true position, perceived rotation · true rotationᵀ)."""
    out = {}
    for o in obs["objects"]:
        t, q = p.unpack_pose(o["world_from_object"])
        true_t, true_R = sim.ep.body_pose(o["name"])
        out[o["name"]] = (t - true_t, rot_of_xyzw(q) @ true_R.T)
    return out


def test_bias_is_exactly_its_size_and_the_same_in_every_reply_of_an_episode():
    sim = _sim(noise=False, bias=True)
    goal = p.pack_pose([0.05, -0.05, 0.25], [1.0, 0.0, 0.0, 0.0])
    requests = [lambda: _reset_bytes(sim, "stack_block", 2), lambda: handle_bytes(sim, _request(2, "observe")),
                lambda: handle_bytes(sim, _request(3, {"move_to": {"world_from_gripper": goal,
                                                                   "max_linear_speed_m_s": 0.3,
                                                                   "max_angular_speed_rad_s": 2.0}}))]
    first = None
    for request in requests:
        # Against the truth as the reply was made: a motion may nudge the objects.
        errors = _errors(sim, _observation(request()))
        assert len(errors) >= 2, errors
        for name, (dt, dR) in errors.items():
            assert abs(np.linalg.norm(dt) - BIAS_M) < 1e-12, (name, dt)
            assert abs(np.linalg.norm(_rot_log(dR)) - BIAS_RAD) < 1e-9, (name, dR)
        if first is None:
            first = errors
        for name, (dt, dR) in errors.items():
            assert np.allclose(dt, first[name][0], atol=1e-12) and np.allclose(dR, first[name][1], atol=1e-12), name
    # One draw per object: no two objects share a direction or an axis.
    names = sorted(first)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            assert np.dot(first[a][0], first[b][0]) / BIAS_M**2 < 0.99, (a, b)
            assert np.dot(_rot_log(first[a][1]), _rot_log(first[b][1])) / BIAS_RAD**2 < 0.99, (a, b)
    # The boxes are in each object's body frame: the bias lies in the poses, not in them.
    plain = _sim(noise=False, bias=False)
    _reset_bytes(plain, "stack_block", 2)
    assert _object_boxes(sim, 4) == _object_boxes(plain, 4)


def test_bias_does_not_average_away_over_noisy_replies():
    n = 400
    exact = _sim(noise=False, bias=True)
    _reset_bytes(exact, "stack_block", 5)
    bias = _errors(exact, exact.observation())
    for with_bias in (False, True):
        sim = _sim(noise=True, bias=with_bias)
        _reset_bytes(sim, "stack_block", 5)
        samples = [_errors(sim, _observation(handle_bytes(sim, _request(10 + i, "observe")))) for i in range(n)]
        for name, (b_t, b_R) in bias.items():
            dt = np.array([s[name][0] for s in samples])
            dR = [s[name][1] for s in samples]
            want_t, want_R = (b_t, b_R) if with_bias else (np.zeros(3), np.eye(3))
            # The mean of n replies is within K σ/√n of the bias (of the truth without one), in
            # each half of the episode as over all of it.
            for part, tol in ((dt, K_SIGMA * SIGMA_M / math.sqrt(n)),
                              (dt[: n // 2], K_SIGMA * SIGMA_M / math.sqrt(n // 2)),
                              (dt[n // 2:], K_SIGMA * SIGMA_M / math.sqrt(n // 2))):
                assert np.linalg.norm(part.mean(axis=0) - want_t) < tol, (name, with_bias, part.mean(axis=0), want_t)
            if with_bias:
                assert abs(np.linalg.norm(dt.mean(axis=0)) - BIAS_M) < K_SIGMA * SIGMA_M / math.sqrt(n), name
            # Rotations: the noise is what is left after taking the bias off; its rotation
            # vectors average to zero within K σ/√n, so the mean error rotation is the bias.
            noise = np.array([_rot_log(R @ want_R.T) for R in dR])
            assert np.linalg.norm(noise.mean(axis=0)) < K_SIGMA * SIGMA_RAD / math.sqrt(n), (name, with_bias)
            u, _, vt = np.linalg.svd(np.mean(dR, axis=0))
            mean_R = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
            angle = np.linalg.norm(_rot_log(mean_R))
            assert abs(angle - (BIAS_RAD if with_bias else 0.0)) < K_SIGMA * SIGMA_RAD / math.sqrt(n), (name, angle)


def test_bias_differs_between_seeds_and_repeats_with_the_seed():
    exact = _sim(noise=False, bias=True)
    _reset_bytes(exact, "stack_block", 1)
    one = _errors(exact, exact.observation())
    _reset_bytes(exact, "stack_block", 2)
    two = _errors(exact, exact.observation())
    for name in one:
        assert np.dot(one[name][0], two[name][0]) / BIAS_M**2 < 0.99, name
        assert np.dot(_rot_log(one[name][1]), _rot_log(two[name][1])) / BIAS_RAD**2 < 0.99, name
    # The same seed gives the same replies, noise and bias, in this bridge and in a new one.
    sim, other = _sim(noise=True, bias=True), _sim(noise=True, bias=True)
    first = [_reset_bytes(sim, "stack_block", 1)] + [handle_bytes(sim, _request(2 + i, "observe")) for i in range(3)]
    _reset_bytes(sim, "stack_block", 2)
    for s in (sim, other):
        again = [_reset_bytes(s, "stack_block", 1)] + [handle_bytes(s, _request(2 + i, "observe")) for i in range(3)]
        assert again == first


def test_without_bias_replies_are_the_noise_stream_alone_and_bias_leaves_its_draws_alone():
    seed = 7
    plain, biased, exact = _sim(True, False), _sim(True, True), _sim(False, True)
    replies = {id(s): [_reset_bytes(s, "stack_block", seed)] for s in (plain, biased, exact)}
    for s in (plain, biased):
        replies[id(s)] += [handle_bytes(s, _request(10 + i, "observe")) for i in range(5)]
    bias = _errors(exact, _observation(replies[id(exact)][0]))
    # The noise as the bridge has drawn it since before it had a bias: its own stream of the
    # episode seed, per reply and object a translation then a rotation vector.
    rng = np.random.default_rng([seed, 0x0B5E])
    for reply_plain, reply_biased in zip(replies[id(plain)], replies[id(biased)], strict=True):
        obs_plain = _observation(reply_plain)
        for o in obs_plain["objects"]:
            true_t, true_R = plain.ep.body_pose(o["name"])
            want = p.pack_pose(true_t + rng.normal(0.0, SIGMA_M, 3),
                               quat_xyzw(rot_exp(rng.normal(0.0, SIGMA_RAD, 3)) @ true_R))
            assert o["world_from_object"] == want, o["name"]
        # With the bias on, each reply is the same noise on the biased pose.
        noise = _errors(plain, obs_plain)
        for name, (dt, dR) in _errors(biased, _observation(reply_biased)).items():
            assert np.allclose(dt, noise[name][0] + bias[name][0], atol=1e-12), name
            assert np.allclose(dR, noise[name][1] @ bias[name][1], atol=1e-12), name


def _stdio_replies(flags: list[str], payloads: list[bytes]) -> list[bytes]:
    proc = subprocess.Popen([sys.executable, "-m", "fmimic_sim.bridge", "--robot", "r_flags", "--stdio", *flags],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            env=_bridge_env())
    try:
        out = []
        for payload in payloads:
            proc.stdin.write(len(payload).to_bytes(4, "little") + payload)
            proc.stdin.flush()
            header = proc.stdout.read(4)
            assert len(header) == 4, "bridge closed its stdout"
            out.append(proc.stdout.read(int.from_bytes(header, "little")))
        proc.stdin.close()
        assert proc.wait(timeout=TIMEOUT_S) == 0
        return out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=TIMEOUT_S)


def test_bias_flags_reach_the_bridge_and_zero_is_no_bias():
    goal = p.pack_pose([0.05, -0.05, 0.25], [1.0, 0.0, 0.0, 0.0])
    payloads = [_request(1, {"reset": {"task": "stack_block", "variant": "seen", "seed": 3}}), _request(2, "observe"),
                _request(3, {"move_to": {"world_from_gripper": goal, "max_linear_speed_m_s": 0.3,
                                         "max_angular_speed_rad_s": 2.0}})]
    assert _stdio_replies(["--bias-mm", "0", "--bias-deg", "0"], payloads) == _stdio_replies([], payloads)
    # 20 mm and 6° on noise-free replies: the bridge's in-process twin sees the same errors.
    replies = _stdio_replies(["--noise-mm", "0", "--noise-deg", "0", "--bias-mm", "20", "--bias-deg", "6"],
                             payloads[:2])
    exact = _sim(noise=False, bias=True)
    _reset_bytes(exact, "stack_block", 3)
    for reply in replies:
        for name, (dt, dR) in _errors(exact, _observation(reply)).items():
            assert abs(np.linalg.norm(dt) - 0.02) < 1e-12, name
            assert abs(np.linalg.norm(_rot_log(dR)) - math.radians(6.0)) < 1e-9, name


@pytest.mark.parametrize("flag, value", [("--bias-mm", "-1"), ("--bias-mm", "nan"), ("--bias-mm", "1000"),
                                         ("--bias-deg", "-0.5"), ("--bias-deg", "inf"), ("--bias-deg", "720"),
                                         ("--noise-mm", "nan"), ("--noise-deg", "-1")])
def test_bad_perception_flags_are_refused(flag, value):
    for entry in (["fmimic_sim.bridge"], ["fmimic_sim", "serve"]):
        done = subprocess.run([sys.executable, "-m", *entry, "--robot", "r_bad", "--stdio", flag, value],
                              stdin=subprocess.DEVNULL, capture_output=True, env=_bridge_env(), text=True,
                              timeout=TIMEOUT_S)
        assert done.returncode == 2, done
        assert f"{flag} {float(value)}" in done.stderr, done.stderr
        assert "Traceback" not in done.stderr, done.stderr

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
import numpy as np
import pytest
import zenoh

from fmimic_sim import protocol as p
from fmimic_sim.bridge import BridgeConfig, RobotSim, handle_bytes, zenoh_config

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

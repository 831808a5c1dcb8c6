"""The robot over ROS 2: the simulator served by `llmhrc sim ros2-bridge` in another process, driven
by ``Ros2Robot`` over real DDS (loopback discovery, a domain per test, an own network namespace
where the machine allows it)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from llmhrc.core import Failure
from llmhrc.core.config import ConfigError
from llmhrc.robot.ros2.convert import MessageError, image_array, timed_points
from llmhrc.robot.ros2.dds import ros_available
from llmhrc.robot.ros2.mapping import HSR_JOINTS, Ros2Mapping

LLMHRC = str(Path(sys.executable).with_name("llmhrc"))
MISSING = ros_available()
needs_ros = pytest.mark.skipif(
    MISSING is not None and os.environ.get("LLMHRC_SKIP_ROS2") == "1", reason=f"LLMHRC_SKIP_ROS2=1: {MISSING}"
)


@pytest.fixture
def ros_env(monkeypatch: pytest.MonkeyPatch):
    """A DDS domain of this test's own, discovery on loopback only."""
    if MISSING is not None:
        pytest.fail(f"{MISSING} (make test installs it; LLMHRC_SKIP_ROS2=1 skips these tests)")
    from llmhrc.robot.ros2.dds import claim_domain

    domain, release = claim_domain(1, 59)  # held for the test: tests in parallel never share one
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    yield dict(os.environ)
    release()


class Bridge:
    """`llmhrc sim ros2-bridge` as a child process, stopped by its PID."""

    def __init__(self, env: dict[str, str], task: str = "warm_up_apple", seed: int = 0) -> None:
        self.proc = subprocess.Popen(
            [LLMHRC, "sim", "ros2-bridge", "--task", task, "--seed", str(seed)],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )

    def kill(self, sig: int = signal.SIGKILL) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=5)


@pytest.fixture
def bridge(ros_env: dict[str, str]):
    b = Bridge(ros_env)
    yield b
    b.kill(signal.SIGTERM)


def _connect():
    from llmhrc.runtime.setup import ros2_task

    return ros2_task()


# ---------------------------------------------------------------------- without a robot


def test_mapping_reads_robot_ros2_and_refuses_unknown_keys(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = tmp_path / "config.toml"
    cfg.write_text('[robot.ros2]\nnamespace = "/hsrb"\nspeed = 0.5\njoints = { arm_lift = "torso_joint" }\n')
    monkeypatch.setenv("LLMHRC_CONFIG", str(cfg))
    monkeypatch.setenv("LLMHRC_ROS2_ODOM", "/base/odom")
    m = Ros2Mapping.load()
    assert m.name(m.joint_states) == "/hsrb/joint_states" and m.name(m.odom) == "/base/odom"
    assert m.speed == 0.5 and m.joint("arm_lift") == "torso_joint" and m.joint("arm_flex") == HSR_JOINTS["arm_flex"]
    cfg.write_text('[robot.ros2]\njoint_state = "js"\n')
    with pytest.raises(ConfigError, match=r"joint_state in .* is not a setting"):
        Ros2Mapping.load()
    cfg.write_text('[robot.ros2]\njoints = { elbow = "e" }\n')
    with pytest.raises(ConfigError, match="unknown joints"):
        Ros2Mapping.load()


class _Img:
    def __init__(self, arr: np.ndarray, enc: str, data: bytes | None = None) -> None:
        self.height, self.width = arr.shape[:2]
        self.encoding, self.is_bigendian = enc, 0
        self.step = arr.strides[0]
        self.data = arr.tobytes() if data is None else data


def test_images_read_back_in_every_encoding_and_short_data_is_an_error() -> None:
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (4, 5, 3), dtype=np.uint8)
    assert np.array_equal(image_array(_Img(rgb, "rgb8")), rgb)
    assert np.array_equal(image_array(_Img(rgb[..., ::-1].copy(), "bgr8")), rgb)
    depth = rng.random((4, 5)).astype(np.float32)
    assert np.array_equal(image_array(_Img(depth, "32FC1")), depth)
    mm = (depth * 1000).astype(np.uint16)
    assert np.allclose(image_array(_Img(mm, "16UC1")), mm / 1000.0)
    with pytest.raises(MessageError, match="too short"):
        image_array(_Img(rgb, "rgb8", data=rgb.tobytes()[:-1]))
    with pytest.raises(MessageError, match="not one of"):
        image_array(_Img(rgb, "yuv422"))


def test_trajectory_timing_and_the_rest_after_a_pause() -> None:
    from llmhrc.robot.ros2.bridge import _setpoint
    from llmhrc.robot.ros2.robot import _rest

    pts = timed_points([np.array([1.0]), np.array([3.0])], [1.0, 2.0])
    assert [t for t, _ in pts] == [1.0, 3.0]
    start = np.array([0.0])
    assert _setpoint(start, pts, 0.5)[0] == pytest.approx(0.5) and _setpoint(start, pts, 2.0)[0] == pytest.approx(2.0)
    assert _setpoint(start, pts, 9.0)[0] == 3.0
    one = [(2.0, np.array([1.0]))]
    assert _setpoint(start, one, 0.5)[0] == pytest.approx(0.15625)  # smooth, as the simulator's single moves
    # 1.5 s into [(1 s, 1), (3 s, 3)], paused at 1.2: the point left is 1.8 away at 1 rad/s
    rest = _rest({"head": pts}, 1.5, {"head": np.array([1.2])}, np.ones(8))
    assert [(round(t, 6), float(q[0])) for t, q in rest["head"]] == [(1.8, 3.0)]
    assert _rest({"head": pts}, 3.5, {"head": np.array([3.0])}, np.ones(8)) == {}


# ---------------------------------------------------------------------- over DDS


@needs_ros
def test_missing_robot_is_a_clear_error_and_nothing_hangs(ros_env: dict[str, str], monkeypatch) -> None:
    from llmhrc.runtime.setup import SessionError

    monkeypatch.setenv("LLMHRC_ROS2_READY_TIMEOUT_S", "2")
    t0 = time.monotonic()
    with pytest.raises(SessionError, match="did not come up within 2 s: no joint states"):
        _connect()
    assert time.monotonic() - t0 < 15


@needs_ros
def test_stop_mid_motion_over_ros_holds_within_100_ms(bridge: Bridge) -> None:
    robot, world = _connect()
    try:
        scene = world.known_scene()
        latencies = []
        # three stops (their median: shared cores), each on a long move across the table
        for target in ("apple", "microwave_handle", "apple"):
            out: list = []
            start = robot.time
            th = threading.Thread(target=lambda t=target, o=out: o.append(robot.move_to_position(t, scene)))
            th.start()
            deadline = time.monotonic() + 10
            while robot.time < start + 0.5 and time.monotonic() < deadline:  # under way
                time.sleep(0.005)
            asked = time.perf_counter()
            robot.stop_event.set()
            th.join(20)
            assert out and out[0].failure is Failure.STOPPED, out
            latencies.append(robot.stop_observed_at() - asked)
            at_stop = robot.q()
            time.sleep(0.3)  # the base brakes from up to 0.2 m/s
            held = robot.q()
            assert np.max(np.abs(held - at_stop)) < 0.03
            time.sleep(0.5)
            assert np.max(np.abs(robot.q() - held)) < 0.002  # and then holds
            robot.reset_stop()
        assert float(np.median(latencies)) < 0.1, f"stops took {[round(x * 1000) for x in latencies]} ms"
        assert robot.look_at("microwave", scene).ok  # and it moves again after a reset
    finally:
        robot.close()


@needs_ros
def test_bridge_killed_mid_motion_is_a_clear_failure_not_a_hang(bridge: Bridge) -> None:
    robot, world = _connect()
    try:
        scene = world.known_scene()
        out: list = []
        th = threading.Thread(target=lambda: out.append(robot.move_to_position("apple", scene)))
        th.start()
        time.sleep(0.3)
        bridge.kill()
        th.join(15)
        assert not th.is_alive(), "the motion hung after the robot died"
        assert out[0].failure is Failure.TIMEOUT and "stopped answering" in out[0].detail
    finally:
        robot.close()


@needs_ros
def test_bridge_killed_mid_teleoperation_ends_the_drive_with_the_reason_not_a_hang(bridge: Bridge) -> None:
    from llmhrc.robot.ros2.link import RobotLinkError
    from llmhrc.teleop import TeleopCommand, drive

    class Forward:  # a person pushing the hand forward, for ever
        name = "forward"

        def command(self, state):
            return TeleopCommand((0.03, 0.0, 0.0), (0.0, 0.0, 0.0))

    robot, _ = _connect()
    try:
        out: list = []

        def teleoperate() -> None:
            try:
                drive(robot, Forward(), max_seconds=600.0)
            except RobotLinkError as e:
                out.append(e)

        th = threading.Thread(target=teleoperate)
        th.start()
        time.sleep(1.0)
        bridge.kill()
        th.join(15)
        assert not th.is_alive(), "teleoperation went on driving a dead robot"
        assert out and "stopped answering" in str(out[0])
    finally:
        robot.close()


@needs_ros
def test_goals_from_many_threads_go_out_on_the_link_thread_and_a_failing_callback_does_not_end_it(
    bridge: Bridge,
) -> None:
    robot, _world = _connect()
    link = robot.link
    m = link.mapping
    client = link.actions["head"]
    threads: set[str] = set()
    # rclpy's ActionClient is not thread-safe: each request must go out on the link's executor thread
    for name in ("send_goal_async", "_cancel_goal_async", "_get_result_async"):
        real = getattr(client, name)
        setattr(client, name, lambda *a, _r=real, **k: (threads.add(threading.current_thread().name), _r(*a, **k))[1])

    def boom(_sample) -> None:
        link.on_joints.remove(boom)
        raise RuntimeError("a subscriber's bug")

    try:
        link.on_joints.append(boom)  # raises once on the link's thread
        names = [m.joint("head_pan"), m.joint("head_tilt")]
        errors: list[str] = []
        answered = []

        def worker() -> None:
            for k in range(15):
                try:
                    q = link.joints().positions
                    h = link.send("head", link.trajectory_goal(names, [(0.1, np.array([q[n] for n in names]))]))
                    _fut, done = link.result_future(h)
                    if k % 2:
                        assert link.cancel([h], 3.0)
                    answered.append(done.wait(5.0))
                except Exception as e:
                    errors.append(repr(e))

        workers = [threading.Thread(target=worker) for _ in range(4)]
        for w in workers:
            w.start()
        for w in workers:
            w.join(60)
        assert not errors and len(answered) == 60 and all(answered), errors[:3]
        assert threads == {"ros2-link"}, f"goals were sent from {threads}"
        assert boom not in link.on_joints and link._thread.is_alive()
        before = link.joints().wall
        time.sleep(0.3)
        assert link.joints().wall > before  # still taking joint states after the failed callback
    finally:
        robot.close()


@needs_ros
def test_camera_frame_over_ros_is_posed_as_the_simulator_sees_it(bridge: Bridge) -> None:
    robot, world = _connect()
    try:
        assert robot.look_at("microwave", world.known_scene()).ok
        frame = robot.camera_frame()
        assert frame.rgb.shape == (480, 640, 3) and frame.depth.shape == (480, 640)
        assert float(np.median(frame.depth[frame.depth > 0])) > 0.3
        w = world._mirror.world  # the bridge's simulator as its state topic shows it
        world._mirror.sync(after=robot.time)
        cam = w.model.camera("head_rgbd").id
        assert np.linalg.norm(frame.T_cw[:3, 3] - w.data.cam_xpos[cam]) < 0.01
    finally:
        robot.close()


def _netns_prefix() -> list[str]:
    """``unshare -n`` with loopback up, where this machine allows it (root); else nothing."""
    if os.geteuid() != 0 or not shutil.which("unshare") or not shutil.which("ip"):
        return []
    ok = subprocess.run(["unshare", "-n", "sh", "-c", "ip link set lo up"], capture_output=True, timeout=10)
    return ["unshare", "-n"] if ok.returncode == 0 else []


def _in_two_processes(env: dict[str, str], task: str, command: str, library: Path, runs: Path) -> dict:
    """The bridge in one process, `llmhrc run --robot ros2 COMMAND --yes --json` in another, both in
    one private network namespace where possible; the run's JSON outcome."""
    script = (
        f"ip link set lo up 2>/dev/null; {LLMHRC} sim ros2-bridge --task {task} --seed 0 & B=$!; "
        f'{LLMHRC} run --robot ros2 "{command}" --yes --json --library {library} --runs-dir {runs}; R=$?; '
        "kill $B; wait $B; exit $R"
    )
    # a session of its own: on a timeout the whole group goes (bash, the bridge, the run, its LLM server)
    proc = subprocess.Popen(
        [*_netns_prefix(), "bash", "-c", script],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        stdout, stderr = proc.communicate(timeout=540)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=30)
        pytest.fail(f"no outcome within 540 s:\n{stdout[-3000:]}\n{stderr[-3000:]}")
    lines = [ln for ln in stdout.splitlines() if ln.startswith("{")]
    assert lines, f"no outcome (rc {proc.returncode}):\n{stdout[-3000:]}\n{stderr[-3000:]}"
    return json.loads(lines[-1])


@needs_ros
def test_warm_up_apple_over_ros2_on_yolo_holds_in_the_simulator(ros_env: dict[str, str], tmp_path: Path) -> None:
    out = _in_two_processes(ros_env, "warm_up_apple", "warm up the apple", tmp_path / "lib.sqlite", tmp_path)
    assert out["final"] == "done" and out["success"], out.get("reason")


@needs_ros
def test_a_skill_taught_over_ros_is_replayed_over_ros(ros_env: dict[str, str], tmp_path: Path) -> None:
    """Roast the apple: the oven's door cannot be opened with the basic library, so the run stops for
    help; the scripted person teaches it through Ros2Robot (servoing, recorded from joint states),
    the skill is saved and the run resumes with dmp_publish over ROS."""
    lib = tmp_path / "lib.sqlite"
    out = _in_two_processes(ros_env, "roast_apple", "roast the apple", lib, tmp_path)
    assert out["final"] == "done" and out["success"], out.get("reason")
    from llmhrc.skills.dmp_library import DMPLibrary

    with DMPLibrary.open(lib) as library:
        assert any("oven" in s.name for s in library.skills())


@needs_ros
def test_the_bridge_puts_its_simulator_back_to_a_snapshot(bridge: Bridge) -> None:
    from llmhrc.robot.abilities import Snapshots
    from llmhrc.robot.ros2.sim_robot import Ros2SimRobot

    robot, world = _connect()
    try:
        assert isinstance(robot, Ros2SimRobot) and isinstance(robot, Snapshots)
        scene = world.known_scene()
        before, pose = robot.snapshot(), robot.end_effector_pose().p
        assert robot.move_to_position("apple", scene).ok
        assert robot.gripper_control("close").ok and robot.held is not None
        assert np.linalg.norm(robot.end_effector_pose().p - pose) > 0.3
        robot.restore(before)
        assert robot.held is None  # what this side knew is put back too
        assert np.linalg.norm(robot.end_effector_pose().p - pose) < 0.005
        assert robot.look_at("microwave", scene).ok  # and it moves on from there
        with pytest.raises(TypeError, match="snapshot of this robot"):
            robot.restore(object())
    finally:
        robot.close()


def test_a_bad_start_fact_for_the_bridge_is_a_usage_error(ros_env: dict[str, str]) -> None:
    p = subprocess.run([LLMHRC, "sim", "ros2-bridge", "--start", "inside(apple"], env=ros_env, capture_output=True,
                       text=True, timeout=60)  # fmt: skip
    assert p.returncode == 2 and "--start" in p.stderr


@needs_ros
def test_eval_over_ros2_runs_each_trial_through_its_own_bridge(ros_env: dict[str, str], tmp_path: Path) -> None:
    p = subprocess.run(
        [LLMHRC, "eval", "--tasks", "warm_up_apple", "--trials", "1", "--without-hrc-trials", "0", "--workers", "1",
         "--detector", "yolo", "--robot", "ros2", "--out", str(tmp_path)],
        env=ros_env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    import csv

    rows = list(csv.DictReader((tmp_path / "trials.csv").open()))
    # the trial ran over ROS to its end (perceived on the bridge's images, planned, executed); whether
    # the kitchen's physics let it succeed is the benchmark's to count (bench/ros2_bench.py)
    assert len(rows) == 1 and rows[0]["failure"] != "error", {k: rows[0][k] for k in ("failure", "detail")}
    assert float(rows[0]["perceive_s"]) > 0 and rows[0]["goal"], rows[0]


@needs_ros
def test_a_pause_over_ros_holds_the_robot_and_resume_finishes_the_motion(bridge: Bridge) -> None:
    from llmhrc.runtime.control import RunControl

    robot, world = _connect()
    try:
        control = RunControl()
        control.attach(robot)
        scene = world.known_scene()
        out: list = []
        th = threading.Thread(target=lambda: out.append(robot.move_to_position("apple", scene)))
        th.start()
        time.sleep(0.4)
        control.pause()
        assert control.wait_held(5.0)
        time.sleep(0.5)  # the controllers were cancelled: the robot stands
        held = robot.q()
        time.sleep(0.5)
        assert np.max(np.abs(robot.q() - held)) < 0.002 and th.is_alive()
        control.resume()
        th.join(30)
        assert out and out[0].ok, out
        assert np.linalg.norm(robot.end_effector_pose().p - world.known_scene().get("apple").p) < 0.05
    finally:
        robot.close()


@needs_ros
def test_llmhrc_teach_over_ros2_learns_and_replays_the_skill(ros_env: dict[str, str], tmp_path: Path) -> None:
    """`llmhrc teach open_oven --robot ros2`: the first try fails, the bridge is put back to its
    snapshot, the scripted person demonstrates through Ros2Robot, the DMPs are saved and the rest of
    the sub-task runs with dmp_publish over ROS: the door is open in the bridge's simulator."""
    b = Bridge(ros_env, task="open_oven", seed=2)
    try:
        p = subprocess.run(
            [LLMHRC, "teach", "open_oven", "--robot", "ros2", "--seed", "2", "--json",
             "--library", str(tmp_path / "l.sqlite")],
            env=ros_env, capture_output=True, text=True, timeout=400,
        )  # fmt: skip
    finally:
        b.kill(signal.SIGTERM)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    assert lines, p.stdout[-2000:] + p.stderr[-2000:]
    report = json.loads(lines[-1])
    assert report["taught"] and report["success"], report
    assert report["sequence"][:2] == ["dmp_publish(open_oven_handle)", "dmp_publish(open_oven_handle_ex)"]


@needs_ros
def test_the_stereo_pair_comes_over_ros_only_while_vr_looks_and_both_eyes_differ(bridge: Bridge) -> None:
    from llmhrc.robot.abilities import StreamsStereo
    from llmhrc.runtime.stereo_view import StereoView

    robot, world = _connect()

    def sent() -> int:  # stereo pairs the bridge has rendered and published, from its state topic
        time.sleep(0.3)
        return int(world._mirror._latest["stereo_sent"])

    try:
        assert isinstance(robot, StreamsStereo)
        assert sent() == 0
        view = StereoView(robot, mono=lambda: None, idle_s=60.0)
        assert view.stereo and view.jpeg() is None  # nothing rendered yet, and no head camera given
        pairs: list[tuple[np.ndarray, np.ndarray]] = []

        def keep(left: np.ndarray, right: np.ndarray) -> None:
            pairs.append((left, right))

        view.touch()  # a VR message: the robot subscribes to the pair
        robot.on_stereo.append(keep)
        assert robot.look_at((1.0, 0.5, 0.8)).ok
        robot.settle(5.0)  # the clock runs (up to 10x real time): pairs at 20 Hz of both clocks
        deadline = time.monotonic() + 10
        while (len(pairs) < 3 or view.count < 3) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert len(pairs) >= 3 and view.count >= 3, (len(pairs), view.count)
        left, right = pairs[-1]
        assert left.shape == right.shape == (480, 640, 3)
        assert float(np.abs(left.astype(int) - right.astype(int)).mean()) > 1.0  # two eyes, not one image twice
        number, jpeg = view.jpeg()
        assert number >= 3 and jpeg[:2] == b"\xff\xd8"

        # at a pause the headset still turns the head (robot.abilities.StepsWhileHeld): a head goal
        pan, tilt = np.radians(30.0), np.radians(-20.0)
        robot.step_held((pan, tilt))
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and max(abs(a - b) for a, b in zip(robot._head(), (pan, tilt))) > 0.02:
            time.sleep(0.05)
        assert np.allclose(robot._head(), (pan, tilt), atol=0.035)

        robot.on_stereo.remove(keep)
        view.detach()  # out of VR: the robot unsubscribes, and the bridge stops rendering the pair
        assert not robot.link._stereo_subs
        time.sleep(0.5)  # the bridge looks at its subscribers every 0.2 s
        n = sent()
        assert robot.look_at((1.0, -0.5, 0.8)).ok
        robot.settle(2.0)
        assert sent() == n
    finally:
        robot.close()

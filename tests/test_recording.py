"""Recordings read back without a viewer (rerun.chunk.RrdReader), and `wam-tt replay` on bad input."""

import json
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pytest
import typer
from rerun.chunk import RrdReader
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from wam_tt import recording
from wam_tt.camera_model import cameras_from_config
from wam_tt.config import load
from wam_tt.episode import run_trial
from wam_tt.robot.model import RobotModel
from wam_tt.world import scene as scene_mod

JOINTS = [f"wam_j{i}" for i in range(1, 8)]
LINKS = [f"wam_link{i}" for i in range(1, 8)] + ["racket"]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    # the world the brain believes: the filter's ellipsoid is a statement about it (realistic: bench_perception)
    cfg = load(None, ['realism.profile="ideal"'])
    result, episode = run_trial(cfg, "launcher", 0, keep_episode=True)
    path = recording.record_episode(cfg, result, episode, tmp_path_factory.mktemp("rrd") / "trial.rrd")
    return cfg, result, episode, path


@pytest.fixture(scope="module")
def chunks(recorded):
    return RrdReader(recorded[3]).stream().to_chunks()


def temporal(chunks, entity: str) -> pa.Table:
    """All rows of `entity` along sim_time, in time order (the store may split an entity into several chunks)."""
    parts = [c.to_record_batch() for c in chunks if c.entity_path == f"/{entity}" and not c.is_static]
    assert parts, f"no temporal data at {entity}"
    table = pa.Table.from_batches(parts, schema=parts[0].schema) if len(parts) == 1 else pa.concat_tables(
        [pa.Table.from_batches([p]) for p in parts], promote_options="permissive")
    return table.sort_by(recording.TIMELINE)


def sim_time(table: pa.Table) -> np.ndarray:
    return table[recording.TIMELINE].cast(pa.int64()).to_numpy() * 1e-9


def rows(table: pa.Table, component: str) -> list:
    return table[component].to_pylist()


def test_one_recording_of_wam_tt_with_a_blueprint(recorded):
    reader = RrdReader(recorded[3])
    (rec,) = reader.recordings()
    assert rec.application_id == recording.APPLICATION_ID
    assert len(reader.blueprints()) == 1


def test_each_episode_gets_its_own_recording_id(recorded, tmp_path):
    cfg, result, episode, path = recorded
    again = recording.record_episode(cfg, result, episode, tmp_path / "again.rrd")
    ids = {RrdReader(p).recordings()[0].recording_id for p in (path, again)}
    assert len(ids) == 2
    assert not list(tmp_path.glob(".*.tmp"))  # written beside the target, then renamed


def test_the_entities_are_there(chunks):
    paths = {c.entity_path.lstrip("/") for c in chunks}
    expected = {recording.BALL_TRUE, recording.BALL_ESTIMATE, recording.BALL_PATH, recording.STAGES,
                recording.JUDGE, "world/scene/table", "world/scene/net", "world/scene/floor",
                *(f"world/cameras/cam{i}" for i in range(4)),
                *(f"{recording.ROBOT}/{link}" for link in LINKS),
                *(f"{root}/{j}" for root in (recording.POSITION, recording.VELOCITY, recording.TORQUE) for j in JOINTS)}
    assert expected <= paths, expected - paths
    # the link geoms, as primitives under their bodies
    link_geoms = [c for c in chunks if c.entity_path.startswith(f"/{recording.ROBOT}/wam_link3/")]
    assert any("Capsules3D:radii" in c.to_record_batch().schema.names for c in link_geoms)
    cameras = [c for c in chunks if c.entity_path == "/world/cameras/cam0"]
    assert any("Pinhole:image_from_camera" in c.to_record_batch().schema.names for c in cameras)


def test_every_series_has_one_row_per_control_tick(recorded, chunks):
    episode = recorded[2]
    entities = [recording.BALL_TRUE, *(f"{recording.ROBOT}/{link}" for link in LINKS),
                *(f"{root}/{j}" for root in (recording.POSITION, recording.VELOCITY, recording.TORQUE) for j in JOINTS)]
    for entity in entities:
        table = temporal(chunks, entity)
        assert table.num_rows == len(episode.time), entity
        np.testing.assert_allclose(sim_time(table), episode.time, atol=1e-9, err_msg=entity)


def test_the_logged_ball_path_is_the_episode_ball(recorded, chunks):
    episode = recorded[2]
    logged = np.array([r[0] for r in rows(temporal(chunks, recording.BALL_TRUE), "Points3D:positions")])
    np.testing.assert_array_equal(logged, episode.ball_pos.astype(np.float32))


def test_the_estimate_is_the_filters_after_each_frame_and_there_only_while_tracking(recorded, chunks):
    episode = recorded[2]
    table = temporal(chunks, recording.BALL_ESTIMATE)
    np.testing.assert_allclose(sim_time(table), episode.frame_time, atol=1e-9)
    logged = rows(table, "Points3D:positions")
    tracking = ~np.isnan(episode.filter_pos).any(axis=1)
    assert [len(r) for r in logged] == tracking.astype(int).tolist()
    assert 0 < tracking.sum() < len(tracking)
    estimate = np.array([r[0] for r in logged if r])
    np.testing.assert_array_equal(estimate, episode.filter_pos[tracking].astype(np.float32))
    # and it is the ball: within 2 cm of the true ball at the frame's capture time (median)
    assert np.median(np.linalg.norm(estimate - truth_at(episode, episode.frame_time[tracking]), axis=1)) < 0.02


def test_joint_series_are_actual_desired_and_torque_with_limits(recorded, chunks):
    cfg, _, episode, _ = recorded
    limits = RobotModel.from_config(cfg.robot, cfg.racket).torque_limits
    j = 3
    q = np.array(rows(temporal(chunks, f"{recording.POSITION}/{JOINTS[j]}"), "Scalars:scalars"))
    np.testing.assert_allclose(q, np.column_stack([episode.q[:, j], episode.q_des[:, j]]))
    tau = np.array(rows(temporal(chunks, f"{recording.TORQUE}/{JOINTS[j]}"), "Scalars:scalars"))
    np.testing.assert_allclose(tau[:, 0], episode.torque[:, j])
    bounds = temporal(chunks, f"{recording.TORQUE}/{JOINTS[j]}/{recording.LIMITS}")
    np.testing.assert_allclose(sim_time(bounds), episode.time[[0, -1]], atol=1e-9)
    np.testing.assert_allclose(np.array(rows(bounds, "Scalars:scalars")), [[limits[j], -limits[j]]] * 2)


def test_stages_and_judge_events_are_text_events(recorded, chunks):
    result, episode = recorded[1], recorded[2]
    stages = temporal(chunks, recording.STAGES)
    assert [t[0].removeprefix("stage: ") for t in rows(stages, "TextLog:text")] == [n for _, n in episode.stages]
    np.testing.assert_allclose(sim_time(stages), [t for t, _ in episode.stages], atol=1e-9)
    judge = [t[0] for t in rows(temporal(chunks, recording.JUDGE), "TextLog:text")]
    assert len(judge) == len(episode.verdict.events) + 1 and judge[-1] == f"outcome: {result.outcome}"


def test_link_and_geom_poses_compose_to_mujocos_geom_pose(recorded, chunks):
    """Body pose over time x static geom pose in the body = MuJoCo's geom pose: the quaternion order is right."""
    cfg, _, episode, _ = recorded
    scene = scene_mod.build(cfg)
    data = mujoco.MjData(scene.model)
    link = temporal(chunks, f"{recording.ROBOT}/racket")
    (geom,) = [c.to_record_batch() for c in chunks if c.entity_path == f"/{recording.ROBOT}/racket/racket_handle"]
    local_t = np.array(geom["Transform3D:translation"].to_pylist()[0][0])
    local_q = Rotation.from_quat(geom["Transform3D:quaternion"].to_pylist()[0][0])
    for k in (0, len(episode.time) // 2, len(episode.time) - 1):
        data.qpos[scene.arm_qpos] = episode.q[k]
        mujoco.mj_kinematics(scene.model, data)
        body_t = np.array(link["Transform3D:translation"][k].as_py()[0])
        body_q = Rotation.from_quat(link["Transform3D:quaternion"][k].as_py()[0])
        handle = scene.model.geom("racket_handle").id
        np.testing.assert_allclose(body_t + body_q.apply(local_t), data.geom_xpos[handle], atol=1e-5)
        np.testing.assert_allclose((body_q * local_q).as_matrix(), data.geom_xmat[handle].reshape(3, 3), atol=1e-5)


def test_vectorised_link_poses_equal_mujocos_kinematics():
    cfg = load()
    scene = scene_mod.build(cfg)
    model = scene.model
    bodies = [b for b in range(model.nbody) if model.body_weldid[b] != 0
              and model.body_rootid[b] != model.body_rootid[scene.ball_body]]
    q = np.random.default_rng(3).uniform(-3.0, 3.0, (50, len(scene.arm_joint_ids)))
    positions, quaternions = recording.link_poses(model, scene.arm_joint_ids, bodies, q)
    data = mujoco.MjData(model)
    for k in range(len(q)):
        data.qpos[scene.arm_qpos] = q[k]
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(positions[k], data.xpos[bodies], atol=1e-12)
        # q and -q are the same rotation
        sign = np.sign(np.sum(quaternions[k] * data.xquat[bodies], axis=1))[:, None]
        np.testing.assert_allclose(sign * quaternions[k], data.xquat[bodies], atol=1e-12)


def test_camera_frusta_look_at_their_targets(recorded, chunks):
    cfg = recorded[0]
    for i, spec in enumerate(cfg.perception.cameras):
        (pose,) = [c.to_record_batch() for c in chunks
                   if c.entity_path == f"/world/cameras/cam{i}" and "Transform3D:mat3x3" in c.to_record_batch().schema.names]
        position = np.array(pose["Transform3D:translation"].to_pylist()[0][0])
        # Rerun stores a 3x3 matrix column-major
        world_from_camera = np.array(pose["Transform3D:mat3x3"].to_pylist()[0][0]).reshape(3, 3).T
        forward = world_from_camera @ [0.0, 0.0, 1.0]  # the pinhole's +z (RDF camera axes)
        target = np.array(spec[3:]) - np.array(spec[:3])
        np.testing.assert_allclose(position, spec[:3], atol=1e-6)
        np.testing.assert_allclose(forward, target / np.linalg.norm(target), atol=1e-6)


def test_the_racket_moves(chunks):
    translations = np.array([r[0] for r in rows(temporal(chunks, f"{recording.ROBOT}/racket"),
                                                  "Transform3D:translation")])
    assert np.ptp(translations, axis=0).max() > 0.2  # the swing: tens of centimetres


# ------------------------------------------------------------------------------------------------ replay

def replay_app() -> typer.Typer:
    from wam_tt.cli import app

    return app


@pytest.fixture(params=["missing", "garbage", "truncated", "empty", "directory"])
def bad_rrd(request, recorded, tmp_path):
    path = tmp_path / "bad.rrd"
    if request.param == "garbage":
        path.write_bytes(b"this is not a recording")
    elif request.param == "truncated":
        path.write_bytes(recorded[3].read_bytes()[:5000])
    elif request.param == "empty":
        path.write_bytes(b"")
    elif request.param == "directory":
        path.mkdir()
    return path


def test_replay_of_a_bad_file_is_one_line_and_exit_2(bad_rrd):
    result = CliRunner().invoke(replay_app(), ["replay", str(bad_rrd)])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and str(bad_rrd) in lines[0], lines
    with pytest.raises(recording.RecordingError):
        recording.check_recording(bad_rrd)


def test_a_good_recording_passes_the_check(recorded):
    assert recording.check_recording(recorded[3]) == 1   # the one recording of the episode


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_web_replay_serves_the_viewer_on_localhost(recorded):
    viewer = recording.serve_web(recorded[3], free_port(), free_port())
    try:
        assert viewer.url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(viewer.url, timeout=10) as response:
            assert response.status == 200
    finally:
        viewer.stop()
    assert viewer.process.poll() is not None
    # the viewer binary (a child of `python -m rerun`) is gone too: nothing answers on the port any more
    with pytest.raises(OSError), socket.create_connection(("127.0.0.1", int(viewer.url.split(":")[2].split("/")[0])),
                                                         timeout=1):
        pass


def _descendants(pid: int) -> set[int]:
    """Every live process below `pid` (from /proc: Linux)."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue   # ended meanwhile
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    found, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.add(child)
            todo.append(child)
    return found


def _listeners(*ports: int) -> str:
    """Who listens on `ports` (ss), for the failure message."""
    try:
        out = subprocess.run(["ss", "-ltnp"], capture_output=True, text=True, check=False).stdout
    except OSError:
        return "(ss is not installed)"
    return "\n".join(line for line in out.splitlines() if any(f":{p} " in line for p in ports)) or "no listener"


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _interruptible() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads the process tree from /proc")
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP, signal.SIGKILL],
                         ids=["SIGTERM", "SIGINT", "SIGHUP", "SIGKILL"])
def test_web_replay_stopped_by_a_signal_leaves_no_server_behind(recorded, signum):
    web, grpc = free_port(), free_port()
    # the replay as a terminal's foreground command gets Ctrl-C: a suite started in the background (`cmd &` in a
    # script) runs with SIGINT ignored, which a child inherits and by convention keeps (it then ignores the signal)
    replay = subprocess.Popen([sys.executable, "-m", "wam_tt", "replay", str(recorded[3]), "--web", "--web-port",
                               str(web), "--grpc-port", str(grpc)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, preexec_fn=_interruptible)  # noqa: PLW1509 - one syscall
    try:
        url = replay.stdout.readline().strip()
        assert url.startswith(f"http://127.0.0.1:{web}/"), replay.stderr.read()
        server = _descendants(replay.pid)
        assert server, "the web viewer runs in child processes"
        replay.send_signal(signum)
        replay.wait(timeout=30)
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and any(_alive(pid) for pid in server):
            time.sleep(0.05)
        assert not [pid for pid in server if _alive(pid)], "server processes outlived wam-tt replay"
        # a leaked listener holds its port for good; the kernel's teardown of a killed one takes a moment
        while time.monotonic() < deadline + 5 and not (recording._port_free(web) and recording._port_free(grpc)):
            time.sleep(0.05)
        assert recording._port_free(web) and recording._port_free(grpc), _listeners(web, grpc)
    finally:
        if replay.poll() is None:
            replay.kill()
            replay.wait()


def test_web_replay_on_a_taken_port_says_so(recorded):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = CliRunner().invoke(replay_app(), ["replay", str(recorded[3]), "--web", "--web-port", str(port),
                                                   "--grpc-port", str(free_port())])
    assert result.exit_code == 1
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and f"port {port}" in lines[0], lines


def test_eval_records_the_first_trials_without_changing_them(tmp_path):

    def run(out, *extra):
        cmd = [sys.executable, "-m", "wam_tt", "eval", "--trials", "2", "--workers", "1", "--out", str(out),
               "--set", "trial.duration=0.4", *extra]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
        assert done.returncode == 0, done.stderr
        return [{k: v for k, v in json.loads(line).items() if k != "wall_s"}
                for line in (out / "trials.jsonl").read_text().splitlines()]

    recorded = run(tmp_path / "a", "--rrd-first", "1")
    plain = run(tmp_path / "b")
    assert recorded == plain
    files = sorted((tmp_path / "a" / "rrd").iterdir())
    assert [f.name for f in files] == ["trial_00000.rrd"]
    recording.check_recording(files[0])   # a valid recording (raises otherwise)


def test_eval_records_exactly_the_failures(tmp_path):
    def run(out, *extra):
        cmd = [sys.executable, "-m", "wam_tt", "eval", "--trials", "3", "--workers", "1", "--out", str(out),
               "--rrd-failures", *extra]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
        assert done.returncode == 0, done.stderr
        trials = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
        recorded = sorted(f.name for f in (out / "rrd").iterdir())
        return trials, recorded

    # cut short, no ball reaches the robot: every trial fails and is recorded
    trials, recorded = run(tmp_path / "short", "--set", "trial.duration=0.4")
    assert all(not t["returned"] for t in trials)
    assert recorded == [f"trial_{t['index']:05d}.rrd" for t in trials]
    # full trials: exactly those not returned are recorded
    trials, recorded = run(tmp_path / "full")
    assert recorded == [f"trial_{t['index']:05d}.rrd" for t in trials if not t["returned"]]


# ------------------------------------------------------------------------------------- what the brain saw

def truth_at(episode, times: np.ndarray) -> np.ndarray:
    """The true ball centre at `times`, interpolated between control ticks."""
    return np.column_stack([np.interp(times, episode.time, episode.ball_pos[:, k]) for k in range(3)])


def test_detections_are_in_each_camera_image_and_project_the_true_ball(recorded, chunks):
    cfg, _, episode, _ = recorded
    cameras = cameras_from_config(cfg.perception)
    total, near = 0, 0
    for cam in cameras:
        table = temporal(chunks, f"world/cameras/cam{cam.index}/{recording.DETECTIONS}")
        assert table.num_rows == len(episode.frame_time)   # one row per delivered frame, empty if not seen
        times = sim_time(table)
        for t, row in zip(times, rows(table, "Points2D:positions"), strict=True):
            for u, v in row:
                assert 0 <= u <= cam.width and 0 <= v <= cam.height
                # the true ball at the capture time projects within a few pixels of the detection (clutter
                # blobs aside)
                ball = truth_at(episode, np.array([t]))[0]
                near += np.linalg.norm(np.array(cam.project(ball)[:2]) - [u, v]) < 5.0
                total += 1
    assert total == len(episode.detections) > 100
    assert near > 0.9 * total


def test_triangulated_points_are_near_the_true_ball(recorded, chunks):
    episode = recorded[2]
    table = temporal(chunks, recording.BALL_TRIANGULATED)
    assert table.num_rows == len(episode.frame_time)
    points = rows(table, "Points3D:positions")
    seen = np.array([len(r) == 1 for r in points])
    assert seen.sum() > 50
    pos = np.array([r[0] for r in points if r])
    err = np.linalg.norm(pos - truth_at(episode, sim_time(table)[seen]), axis=1)
    assert np.median(err) < 0.01 and err.max() < 0.05


def test_the_3_sigma_ellipsoid_follows_the_filter_and_holds_the_ball(recorded, chunks):
    episode = recorded[2]
    table = temporal(chunks, recording.BALL_COVARIANCE)
    assert table.num_rows == len(episode.frame_time)
    centres = rows(table, "Ellipsoids3D:centers")
    tracking = np.array([len(r) == 1 for r in centres])
    assert tracking.sum() > 50 and not tracking.all()
    half = np.array([r[0] for r in rows(table, "Ellipsoids3D:half_sizes") if r])
    assert (half > 0).all() and (half < 0.2).all()
    # the logged axes times their 3σ sizes give back the filter's covariance
    quats = np.array([r[0] for r in rows(table, "Ellipsoids3D:quaternions") if r])
    axes = Rotation.from_quat(quats).as_matrix()
    cov = np.einsum("kij,kj,klj->kil", axes, (half / recording.SIGMAS) ** 2, axes)
    np.testing.assert_allclose(cov, episode.filter_cov[tracking], rtol=1e-3, atol=1e-9)
    # the true ball is inside most ellipsoids
    err = np.array([r[0] for r in centres if r]) - truth_at(episode, sim_time(table)[tracking])
    inside = np.einsum("ki,kij,kj->k", err, np.linalg.inv(episode.filter_cov[tracking]), err) <= recording.SIGMAS ** 2
    assert inside.mean() > 0.8


def test_innovations_are_a_time_series_of_small_residuals(recorded, chunks):
    episode = recorded[2]
    table = temporal(chunks, recording.INNOVATION)
    innovation = np.array(rows(table, "Scalars:scalars"))
    assert innovation.shape == (len(episode.innovation_time), 3) and len(innovation) > 50
    np.testing.assert_allclose(innovation, episode.innovation)
    assert np.median(np.linalg.norm(innovation, axis=1)) < 0.02


def test_the_planned_hit_and_racket_match_the_true_ball_at_the_hit(recorded, chunks):
    cfg, result, episode, _ = recorded
    assert result.hit and result.hit_time_s is not None
    hits = temporal(chunks, recording.PLAN_HIT)
    made = sim_time(hits)
    assert hits.num_rows == len(episode.plans) > 1
    # the plan in force at the hit: the last one made before it
    k = int(np.searchsorted(made, result.hit_time_s) - 1)
    (hit,) = rows(hits, "Points3D:positions")[k]
    plan = episode.plans[k][1]
    true_ball = truth_at(episode, np.array([plan.time]))[0]
    assert np.linalg.norm(np.array(hit) - true_ball) < 0.05
    # the predicted path ends at the hitting point and starts near the true ball when the plan was made
    (path,) = rows(temporal(chunks, recording.PLAN_PATH), "LineStrips3D:strips")[k]
    path = np.array(path)
    np.testing.assert_allclose(path[-1], hit, atol=2e-3)
    assert np.linalg.norm(path[0] - truth_at(episode, np.array([episode.plans[k][2][0]]))[0]) < 0.05
    # the planned racket: its axis along the plan's face normal, its centre one contact offset behind the ball
    (centre,) = rows(temporal(chunks, recording.PLAN_RACKET), "Cylinders3D:centers")[k]
    (quat,) = rows(temporal(chunks, recording.PLAN_RACKET), "Cylinders3D:quaternions")[k]
    normal = Rotation.from_quat(quat).apply([0.0, 0.0, 1.0])
    assert abs(np.dot(normal, plan.normal)) > 0.99   # either face of the blade
    offset = cfg.ball.radius + cfg.racket.thickness / 2
    assert np.linalg.norm(np.array(centre) + offset * plan.normal - np.array(hit)) < 0.02
    (vector,) = rows(temporal(chunks, recording.PLAN_RACKET_VEL), "Arrows3D:vectors")[k]
    np.testing.assert_allclose(np.array(vector) / recording.RACKET_VEL_SCALE, plan.racket_vel, rtol=1e-5)
    # after the stroke the plan is dropped: the last row is empty
    assert rows(hits, "Points3D:positions")[-1] == []


def test_the_blueprint_has_the_camera_views(recorded):
    cfg = recorded[0]
    blueprint = recording.default_blueprint(len(cfg.perception.cameras))
    assert blueprint is not None

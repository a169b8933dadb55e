"""The judge decides from MuJoCo's ground truth: shots fired at the held racket, and the rules on events."""

import numpy as np
import pytest

from wam_tt.config import load
from wam_tt.package_data import CONFIGS_DIR
from wam_tt.robot.control import InverseDynamicsController
from wam_tt.robot.model import RobotModel
from wam_tt.world.judge import Event, Judge, Referee
from wam_tt.world.launcher import BallState
from wam_tt.world.sim import World


@pytest.fixture(scope="module")
def rig():
    # the racket held still where the MPI setup rests it, 0.7 m behind the table's end: the shots below are
    # measured from there
    cfg = load(CONFIGS_DIR / "mpi_plane.toml")
    robot = RobotModel.from_config(cfg.robot, cfg.racket)
    return cfg, World(cfg), robot


def _shot(rig, vel, duration=2.0):
    """The arm holds its rest posture; the ball starts 5 cm in front of the racket face, on the table side."""
    cfg, world, robot = rig
    hold = np.array(cfg.robot.rest_posture)
    controller = InverseDynamicsController(robot, np.array(cfg.robot.kp), np.array(cfg.robot.kd))
    world.reset(BallState(np.array([3.0, 3.0, 0.5]), np.zeros(3), np.zeros(3)), hold)
    centre, rot = world.site_pose("racket_centre")
    normal = rot[:, 2] if rot[1, 2] > 0 else -rot[:, 2]
    world.set_ball(BallState(centre + 0.05 * normal, np.asarray(vel, float), np.zeros(3)))
    judge, zeros = Judge(world.scene), np.zeros(7)
    for _ in range(int(duration * 500)):
        q, qd = world.encoders()
        tau = controller.torque(q, qd, hold, zeros, zeros)
        for _ in range(2):
            world.step(tau)
            began = judge.observe(world.model, world.data, world.time)
            # what observe says began is what it added, stamped with this step's time
            assert all(e.time == world.time for e in judge.events[len(judge.events) - began:])
            assert all(e.time < world.time for e in judge.events[:len(judge.events) - began])
        if judge.decided:
            break
    return judge.verdict()


def test_the_rest_posture_faces_the_table(rig):
    cfg, _, robot = rig
    pos, rot = robot.racket_pose(np.array(cfg.robot.rest_posture))
    assert abs(rot[1, 2]) > 0.99          # the face looks along the table
    assert -2.3 < pos[1] < -2.0 and 0.9 < pos[2] < 1.2


@pytest.mark.parametrize(("vel", "outcome"), [
    ((0, -7, 3.0), "returned"),   # rebounds in an arc over the net onto the far half
    ((0, -6, 2.5), "net"),        # rebounds into the net and falls back
    ((0, -6, 0.5), "out"),        # rebounds onto the robot's own half
    ((0, -8, -3), "out"),         # rebounds down to the floor
    ((0, 6, 1), "missed"),        # flies away from the racket
])
def test_outcomes_of_shots_at_the_racket(rig, vel, outcome):
    verdict = _shot(rig, vel)
    assert verdict.outcome == outcome
    assert verdict.hit == (outcome != "missed")
    assert verdict.returned == (outcome == "returned")
    if outcome == "returned":
        x, y = verdict.landing_xy
        assert 0 < y < 1.37 and abs(x) < 0.7625
        assert verdict.hit_time is not None and verdict.hit_time < 0.02


def _referee(events):
    referee = Referee()
    for kind, y in events:
        referee.on_event(Event(time=0.0, kind=kind, pos=(0.0, y, 0.8), ball_vel=(0.0, 0.0, 0.0)))
    return referee.verdict()


def test_rules_on_event_sequences():
    assert _referee([("table", -1.0)]).outcome == "missed"
    assert _referee([("table", -1.0), ("racket", -2.2)]).outcome == "hit_not_returned"
    assert _referee([("racket", -2.2), ("table", 0.6)]).outcome == "returned"
    assert _referee([("racket", -2.2), ("net", 0.0), ("table", 0.3)]).outcome == "returned"
    assert _referee([("racket", -2.2), ("net", 0.0), ("table", -0.3)]).outcome == "net"
    assert _referee([("racket", -2.2), ("floor", 2.0)]).outcome == "out"
    assert _referee([("racket", -2.2), ("table", -0.5)]).outcome == "out"
    # the first contact after the hit decides; later bounces do not change it
    assert _referee([("racket", -2.2), ("table", 0.6), ("floor", 3.0)]).outcome == "returned"
    # a ball picked up from the floor is no hit
    assert _referee([("floor", -3.0), ("racket", -2.2)]).outcome == "missed"
    assert Referee().decided is False

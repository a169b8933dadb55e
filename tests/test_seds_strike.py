"""The strike driven by the hitting dynamical system (strategy.generator = "seds"), on the simulated arm.

The closed loop: the supervisor with a hand-made plan, inverse-dynamics control on the brain's Pinocchio model,
MuJoCo's arm (the ideal world: the arm is the one the brain models). The plan is the planner's for a nominal ball,
as in tests/test_supervisor.py; no ball flies (the stroke's kinematics are the point).
"""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from wam_tt import ballistics, episode
from wam_tt.config import load
from wam_tt.package_data import CONFIGS_DIR, PACKAGE_DIR
from wam_tt.robot.control import InverseDynamicsController
from wam_tt.robot.ik import RacketIK
from wam_tt.robot.model import RobotModel
from wam_tt.strategy import demonstration
from wam_tt.strategy.hitting import HittingParams, HittingPlanner
from wam_tt.strategy.library import Strike
from wam_tt.strategy.seds_strike import SedsLibrary, SedsStrike, hitting_ds
from wam_tt.strategy.supervisor import Supervisor, SupervisorParams
from wam_tt.world.launcher import BallState
from wam_tt.world.sim import World

DT = 0.002
HIT_TIME = 1.3
BALL, BALL_VEL = [0.1, -1.45, 1.05], [0.05, -2.5, 1.0]


@pytest.fixture(scope="module")
def parts():
    cfg = load(CONFIGS_DIR / "ideal.toml", ["strategy.generator=seds"])
    demo = demonstration.load(PACKAGE_DIR / cfg.strategy.demonstration)
    robot = RobotModel.from_config(cfg.robot, cfg.racket)
    strike = Strike.imitate("forehand", demo, SupervisorParams.n_weights)
    ik = RacketIK(robot, preferred=strike.q_hit, preferred_velocity=strike.qd_hit)
    planner = HittingPlanner(HittingParams.from_config(cfg.strategy), ballistics.from_config(cfg), ik,
                             cfg.table.net_height, racket_half_thickness=cfg.racket.thickness / 2)
    rest = np.array(cfg.robot.rest_posture)
    plan = planner.plan(0.0, HIT_TIME, np.array(BALL), np.array(BALL_VEL), np.zeros(3), rest)
    assert plan is not None
    return cfg, strike, robot, planner, rest, plan


def _closed_loop(cfg, strike, robot, planner, rest, plan, stall=None, desired=None, seen=0.2):
    """Run the stroke on the simulated arm; returns times, measured q, qd and the supervisor. `stall`: (start,
    duration) during which the motors give zero torque (the world's actuation stall, applied here by hand);
    `desired`, a list, gets the desired (q, qd, qdd) of every control step; `seen`: when the plan arrives [s]."""
    sup = Supervisor([strike], (planner.ik.lo, planner.ik.hi), rest, DT, SupervisorParams.from_config(cfg.strategy))
    control = InverseDynamicsController(robot, np.array(cfg.robot.kp), np.array(cfg.robot.kd), dt=DT)
    world = World(cfg)
    world.reset(BallState(pos=np.array([3.0, 3.0, 0.02]), vel=np.zeros(3), spin=np.zeros(3)), rest)
    substeps = round(DT / world.timestep)
    times, qs, qds = [], [], []
    t = 0.0
    while t < HIT_TIME + 0.1:
        q, qd = world.encoders()
        q_des, qd_des, qdd_des = sup.desired(t, q, qd, plan if t >= seen else None)
        if desired is not None:
            desired.append((q_des, qd_des, qdd_des))
        tau = control.torque(q, qd, q_des, qd_des, qdd_des)
        if stall is not None and stall[0] <= t < stall[0] + stall[1]:
            tau = np.zeros_like(tau)
        world.step(tau, substeps)
        times.append(t)
        qs.append(q)
        qds.append(qd)
        t = round(t + DT, 9)
    return np.array(times), np.array(qs), np.array(qds), sup


def _at_hit(times, qs, qds, plan):
    """The measured state when the arm comes closest to the hitting posture, and when."""
    k = int(np.argmin(np.linalg.norm(qs - plan.q, axis=1)))
    return times[k], qs[k], qds[k]


def test_the_seds_strike_passes_the_hitting_posture_at_the_planned_velocity_and_time(parts):
    cfg, strike, robot, planner, rest, plan = parts
    times, qs, qds, sup = _closed_loop(cfg, strike, robot, planner, rest, plan)
    names = [s.name for s in sup.log.stages]
    assert names[:4] == ["await", "swing_back", "strike", "follow_through"]
    pos, vel, t_hit = _errors(robot, plan, times, qs, qds)
    # the racket meets the ball if it is within about a ball radius (2 cm) of its planned place, and a ball at
    # 3-5 m/s moves 1 cm in 2-3 ms; the racket velocity to within 10 %, the ideal world's closed-loop bound of
    # the DMP strike (tests/test_closed_loop.py)
    assert pos < 0.01 and abs(t_hit - plan.time) <= 3 * DT + 1e-9 and vel < 0.1


def _errors(robot, plan, times, qs, qds):
    """Racket position error [m] and relative racket velocity error where the arm comes closest to the hitting
    posture, and when [s]."""
    t_hit, q_hit, qd_hit = _at_hit(times, qs, qds, plan)
    pos, _ = robot.racket_pose(q_hit)
    face, _ = robot.racket_pose(plan.q)
    v, _ = robot.racket_velocity(q_hit, qd_hit)
    return float(np.linalg.norm(pos - face)), float(np.linalg.norm(v - plan.racket_vel) /
                                                    np.linalg.norm(plan.racket_vel)), t_hit


def test_after_a_stall_the_seds_strike_still_arrives_where_and_when_planned_and_the_dmp_does_not(parts):
    """50 ms without torque 0.15 s before the hit, in the stroke's acceleration: the field goes on from where the
    arm is and the timing law makes up the time lost; the DMP's reference runs on along its clock and the arm,
    behind it, arrives late and off its velocity (measured with this harness: seds 17 mm, 8 % and 4 ms late, dmp
    25 mm, 40 % and 12 ms late; undisturbed both are within 2 mm and 1 %). The racket meets the ball within
    about a ball radius (2 cm) of its planned place: the hitting system does, the DMP does not (on 100
    launcher balls under this stall: 97 returned against 62, docs/seds.md)."""
    cfg, strike, robot, planner, rest, plan = parts
    stall = (plan.time - 0.15, 0.05)
    pos, vel, t_hit = _errors(robot, plan, *_closed_loop(cfg, strike, robot, planner, rest, plan, stall=stall)[:3])
    assert pos < 0.02 and vel < 0.15 and abs(t_hit - plan.time) <= 3 * DT + 1e-9
    dmp = cfg.replace(strategy=dataclasses.replace(cfg.strategy, generator="dmp"))
    pos_dmp, vel_dmp, _ = _errors(robot, plan, *_closed_loop(dmp, strike, robot, planner, rest, plan, stall=stall)[:3])
    assert vel_dmp > 0.3 and pos_dmp > 0.02


def _peak_acceleration(sup, times, desired):
    """The largest joint acceleration the desired trajectory asks for from the swing back's start to the
    follow-through's (its velocities differenced, so a jump counts too) [rad/s²]."""
    start = {s.name: s.start for s in reversed(sup.log.stages)}
    window = (times >= start["swing_back"]) & (times <= start["follow_through"])
    qdd = np.diff(np.array([d[1] for d in desired]), axis=0) / DT
    return float(np.abs(qdd[window[1:]]).max())


def test_the_seds_stroke_asks_about_as_much_acceleration_as_the_dmp(parts):
    """On the nominal ball, swing back and strike: the hitting system's stroke starts from its approach's
    demonstrated start and runs along a gentle funnel, so its peak desired acceleration is the DMP's within 10 %
    (measured 27.3 against 26.7 rad/s²)."""
    cfg, strike, robot, planner, rest, plan = parts
    peaks = {}
    for generator in ("dmp", "seds"):
        c = cfg.replace(strategy=dataclasses.replace(cfg.strategy, generator=generator))
        desired = []
        times, _, _, sup = _closed_loop(c, strike, robot, planner, rest, plan, desired=desired)
        peaks[generator] = _peak_acceleration(sup, times, desired)
    print(peaks)
    assert peaks["seds"] <= 1.1 * peaks["dmp"]


def test_the_seds_reference_turns_with_the_field_within_the_acceleration_limit():
    """Launcher ball 23 (default world, seed 23): 60 ms before the hit the reference's path crosses where the
    responsibility of the forehand field's Gaussians passes from one to the next, and the field's direction turns
    by 0.7 rad within 3 mm of joint space. Followed at once, the reference asked for 822 rad/s² in one control
    step; followed at the limit (strategy.max_swing_accel, the MPI WAM's 200 rad/s²) it asks no more, and the
    ball is still returned."""
    cfg = load(None, ["strategy.generator=seds"])
    result, _ = episode.run_trial(cfg, "launcher", 23)
    peak = result.extra["peak_desired_joint_acceleration"]
    assert result.returned and 150.0 < peak <= cfg.strategy.max_swing_accel + 1e-6


def test_a_ball_seen_late_is_struck_from_the_approach_start_about_as_hard_as_by_the_dmp(parts):
    """A plan first seen 0.85 s before the hit: too late for the shortest swing back and the DMP's strike time
    (0.3 + 0.6 s), so the DMP strikes from rest. The hitting system swings back for what is left after the time
    its approach needs (here 0.48 s) and strikes from the approach's start, on time, and asks about as much
    acceleration as the DMP, within 10 % (its timing law's cubic ends at 2 v_hit / T: measured 27.3 against
    the DMP's 27.1 rad/s²; struck from rest, its field ran round the rest posture and asked 3.5 times the
    DMP's acceleration on launcher balls, which are seen 0.7-0.75 s before the hit)."""
    cfg, strike, robot, planner, rest, plan = parts
    seen = plan.time - 0.85
    peaks = {}
    for generator in ("dmp", "seds"):
        c = cfg.replace(strategy=dataclasses.replace(cfg.strategy, generator=generator))
        desired = []
        times, qs, qds, sup = _closed_loop(c, strike, robot, planner, rest, plan, desired=desired, seen=seen)
        names = [s.name for s in sup.log.stages]
        if generator == "seds":
            assert names[:4] == ["await", "swing_back", "strike", "follow_through"]
            pos, vel, t_hit = _errors(robot, plan, times, qs, qds)
            assert pos < 0.01 and abs(t_hit - plan.time) <= 3 * DT + 1e-9 and vel < 0.1
        start = {s.name: s.start for s in reversed(sup.log.stages)}
        window = (times >= seen) & (times <= start["follow_through"])
        qdd = np.diff(np.array([d[1] for d in desired]), axis=0) / DT
        peaks[generator] = float(np.abs(qdd[window[1:]]).max())
    print(peaks)
    assert peaks["seds"] <= 1.1 * peaks["dmp"]


def test_the_reference_alone_meets_the_goal_at_the_planned_time_with_the_planned_velocity(parts):
    """Without an arm (no measured state), from the stroke's start state: the reference passes the goal within
    a step's travel, in the control step of the planned time, at the planned joint velocity."""
    cfg, strike, _, _, _, plan = parts
    library = SedsLibrary([strike])
    mix = [(0, 1.0)]
    q0, qd0 = library.start_state(mix, plan.q, plan.qd)
    stroke = SedsStrike(library.field(mix), DT, cfg.strategy.max_swing_speed, cfg.strategy.max_swing_accel)
    t0 = plan.time - cfg.strategy.strike_time
    stroke.start(t0, q0, qd0, plan.q, plan.qd, plan.time)
    t = t0
    while not stroke.passed:
        y, yd, _ = stroke.step(t, None)
        t += DT
        assert t < plan.time + 0.1
    speed = np.linalg.norm(plan.qd)
    assert np.linalg.norm(y - plan.q) < 1.5 * speed * DT
    assert abs(t - plan.time) <= 2 * DT
    assert np.linalg.norm(yd - plan.qd) / speed < 0.03


def test_a_mixture_of_fields_passes_the_goal_along_the_hitting_direction(parts):
    *_, strike, _, _, _, plan = parts
    other = Strike.imitate("left", demonstration.load(PACKAGE_DIR / "models/demos/left.npz"),
                           SupervisorParams.n_weights)
    library = SedsLibrary([strike, other])
    field = library.field([(0, 0.5), (1, 0.5)])
    field.configure(plan.q, plan.qd)
    u = plan.qd / np.linalg.norm(plan.qd)
    # just behind the goal, on the hitting direction: both fields point along it, so their mix does
    assert field(plan.q - 0.01 * u) @ u > 0.999


def test_each_demonstration_is_fitted_once_per_process(parts):
    _, strike, *_ = parts
    first, second = SedsLibrary([strike]), SedsLibrary([strike])
    assert first.systems[0] is second.systems[0]
    q = strike.demo.q[strike.demo.segment("strike")]
    qd = strike.demo.qd[strike.demo.segment("strike")]
    assert hitting_ds(np.ascontiguousarray(q), np.ascontiguousarray(qd)).target == pytest.approx(q[-1])


@pytest.mark.parametrize(("overrides", "key"), [
    (["strategy.generator=cma"], "strategy.generator"),
    (["strategy.generator=1"], "strategy.generator"),
    # a learned DMP shape has nothing to replace in the hitting system's strike
    (["strategy.generator=seds", "strategy.primitive=learned.npz"], "strategy.primitive")])
def test_a_bad_generator_is_one_line_and_exit_2(overrides, key):
    sets = [arg for o in overrides for arg in ("--set", o)]
    run = subprocess.run([sys.executable, "-m", "wam_tt", "trial", *sets, "--json"],
                         capture_output=True, text=True, check=False)
    assert run.returncode == 2 and key in run.stderr and len(run.stderr.strip().splitlines()) == 1

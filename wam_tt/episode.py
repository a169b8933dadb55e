"""One trial: the world and the robot's brain stepped at their own rates, judged from ground truth.

Physics at 1/h (1 kHz), control at `robot.control_rate` (500 Hz), cameras at `perception.rate` (200 Hz) with
their latency. The world side captures camera frames from the true ball and delivers them late; the brain gets
only those frames and its joint encoders (strategy.brain). The judge and the metrics read ground truth.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from wam_tt import ballistics, belief, compiled, installation
from wam_tt.config import Config, ConfigError, arm_joints
from wam_tt.package_data import DATA_DIR, PACKAGE_DIR
from wam_tt.strategy import demonstration
from wam_tt.strategy.brain import Brain
from wam_tt.strategy.gating import Gating, GatingError, load_gating
from wam_tt.strategy.hitting import speed_and_angle_error
from wam_tt.strategy.strike_primitive import PrimitiveError, StrikePrimitive, load_primitive
from wam_tt.strategy.supervisor import SupervisorParams
from wam_tt.world import scene as scene_mod
from wam_tt.world import truth as world_truth
from wam_tt.world.cameras import DelayLine, make_rig
from wam_tt.world.judge import Judge, Verdict
from wam_tt.world.launcher import (
    BallState,
    BallStateError,
    Launcher,
    Replay,
    load_ball_states,
    trial_rng,
    unplayable,
)
from wam_tt.world.occlusion import Occluders
from wam_tt.world.sim import SimulationError, World

SCENARIOS = ("launcher", "hanging", "replay", "paddle", "cup", "golf")  # paddle, cup, golf: wam_tt/tasks/
DEFAULT_BALL_STATES = DATA_DIR / "real_serves.json"

#: a process runs its numerical kernels compiled (wam_tt.compiled) from its this-many-th trial on: loading them
#: costs ~0.6 s once and saves ~20 % of each trial's time (~30 ms of a launcher trial), so a batch gains and a
#: single trial or a short script does not pay; switching after as many trials as the load would have paid for
#: bounds the loss either way (None: never)
COMPILE_FROM_TRIAL: int | None = 20
_trials_started = 0


class TrialCrash(RuntimeError):
    """An exception raised inside a running trial, carrying the simulated time the trial had reached: the batch
    records the trial as `sim_error` with both (evaluation.run_one) and goes on."""

    def __init__(self, error: BaseException, sim_s: float):
        super().__init__(f"{type(error).__name__}: {error}")
        self.error, self.sim_s = error, sim_s


@dataclass
class Episode:
    """What happened, at the control rate: the world's truth beside what the brain did and thought."""

    time: np.ndarray          # (T,) [s]
    q: np.ndarray             # (T, n) measured joint positions
    qd: np.ndarray            # (T, n) measured joint velocities (the true ones where the encoders give none)
    q_des: np.ndarray         # (T, n) desired
    qd_des: np.ndarray
    torque: np.ndarray        # (T, n) commanded (after saturation)
    ball_pos: np.ndarray      # (T, 3) true ball centre
    stages: list[tuple[float, str]]
    verdict: Verdict
    # the brain's perception, per delivered frame (F frames, in delivery order), stamped with its capture time
    frame_time: np.ndarray = field(default_factory=lambda: np.zeros(0))   # (F,) capture times [s]
    detections: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # (N, 4) frame index, camera, u, v
    triangulated: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (F, 3), NaN when none
    filter_pos: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))    # (F, 3) after the frame, NaN if lost
    filter_cov: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))  # (F, 3, 3) position covariance
    innovation_time: np.ndarray = field(default_factory=lambda: np.zeros(0))   # (L,) capture time of each update
    innovation: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))    # (L, 3) z - Hx [m]
    # each change of the brain's plan: (control time, plan or None, filter (time, state) it came from,
    # planned racket (centre, rotation))
    plans: list[tuple] = field(default_factory=list)


@dataclass
class TrialResult:
    seed: int
    scenario: str
    outcome: str
    hit: bool
    returned: bool
    landing_xy: list[float] | None
    target_xy: list[float]
    hit_time_s: float | None
    racket_velocity_error: float | None
    prediction_error_m: float | None
    sim_s: float
    wall_s: float
    extra: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        out = {k: v for k, v in self.__dict__.items() if k != "extra"}
        out.update(self.extra)
        return out


def scenario_config(cfg: Config, scenario: str) -> Config:
    """The configuration a scenario runs with (the hanging ball needs its string)."""
    if scenario not in SCENARIOS:
        raise ConfigError(f"scenario '{scenario}' is not one of {', '.join(SCENARIOS)}")
    if scenario == "hanging" and not cfg.hanging.enabled:
        cfg = cfg.replace(hanging=dataclasses.replace(cfg.hanging, enabled=True))
    return cfg


# a Config is frozen and hashable: trials of one configuration share one compiled scene and demonstration
scene_for = functools.lru_cache(maxsize=4)(scene_mod.build)


def scenario_scene(cfg: Config, scenario: str) -> scene_mod.Scene:
    """The compiled scene a scenario's trials run in (Ball-in-a-Cup and Ball-Paddling have their own)."""
    if scenario == "cup":
        from wam_tt.tasks import cup

        return cup.scene_for(cfg)
    if scenario == "paddle":
        from wam_tt.tasks import paddle

        return paddle.scene_of(cfg)
    if scenario == "golf":
        from wam_tt.tasks import golf

        return golf.scene_for(cfg)
    return scene_for(cfg)


# room for a strike library (eight demonstrations by default) and the demonstration beside it: with fewer, the
# trials of a batch read every file again in turn (~10 ms a trial)
@functools.lru_cache(maxsize=32)
def load_demonstration(path: str, robot_model: str, key: str = "strategy.demonstration"
                       ) -> demonstration.Demonstration:
    p = Path(path)
    if not p.is_absolute():
        p = PACKAGE_DIR / p   # relative `strategy.demonstration` paths are relative to the package
    try:
        return demonstration.load(p, arm_joints(robot_model))
    except ValueError as exc:
        raise ConfigError(f"{key}: {exc}") from None


def strike_library(cfg: Config, learned: bool = False) -> list[demonstration.Demonstration]:
    """The demonstrations of the strike library (`strategy.library`), or the one `strategy.demonstration` when
    there is no library or a learned strike primitive (learned on that demonstration: `learned`, or the file
    `strategy.primitive`) plays alone."""
    s = cfg.strategy
    alone = load_demonstration(s.demonstration, cfg.robot.model)   # read (and checked) even when not played
    if not s.library or learned or s.primitive:
        return [alone]
    return [load_demonstration(p, cfg.robot.model, "strategy.library") for p in s.library]


def _file_stamp(path: str) -> int | None:
    """The file's modification time: a learned file is read again when `wam-tt learn` has rewritten it (after
    every iteration); None for a missing one (its loader says so)."""
    try:
        return os.stat(path).st_mtime_ns
    except OSError:
        return None


@functools.lru_cache(maxsize=8)
def _load_learned(kind: str, path: str, stamp: int | None):
    loader, error = {"gating": (load_gating, GatingError), "primitive": (load_primitive, PrimitiveError)}[kind]
    try:
        return loader(path)
    except error as exc:
        raise ConfigError(f"strategy.{kind}: {exc}") from None


def configured_gating(path: str) -> Gating | None:
    """The gating file of `strategy.gating` (None when unset), read again when it has changed."""
    return _load_learned("gating", path, _file_stamp(path)) if path else None


def configured_primitive(path: str) -> StrikePrimitive:
    """The primitive file of `strategy.primitive` (absolute, or relative to the working directory), read again
    when it has changed."""
    return _load_learned("primitive", path, _file_stamp(path))


def strike_shape(cfg: Config) -> tuple[int, int]:
    """(DoFs, weights per DoF) of the strike primitive the brain of `cfg` learns from its demonstration."""
    return len(cfg.robot.rest_posture), SupervisorParams.n_weights


def check_primitive(cfg: Config) -> None:
    """Raise ConfigError (one line) if `strategy.primitive` names a file that is missing, unreadable, or whose
    weights do not fit the strike primitive (DoFs x weights): before a run starts, not in its first trial."""
    if not cfg.strategy.primitive:
        return
    primitive = configured_primitive(cfg.strategy.primitive)
    try:
        primitive.check_shape(*strike_shape(cfg), where=f"strategy.primitive '{cfg.strategy.primitive}'")
    except PrimitiveError as exc:
        raise ConfigError(str(exc)) from None


def camera_rng(seed: int) -> np.random.Generator:
    """The random stream of trial `seed`'s camera noise and faults."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0xCA,)))


def hanging_ball(cfg: Config, seed: int) -> tuple[np.ndarray, float]:
    """String anchor and length of trial `seed`: the ball spread uniformly over a disc across the table."""
    u = trial_rng(seed).random(2)
    r, phi = cfg.hanging.disc_radius * math.sqrt(u[0]), 2 * math.pi * u[1]
    dx, dz = r * math.cos(phi), r * math.sin(phi)
    anchor = np.array(cfg.hanging.anchor) + np.array([dx, 0.0, 0.0])
    return anchor, cfg.hanging.string_length - dz


def initial_ball(cfg: Config, scenario: str, seed: int, ball_states: list[BallState] | None,
                 world: Config | None = None) -> BallState:
    """The ball of trial `seed`; `world`: the trial's true world, in which the rally launcher aims (default `cfg`)."""
    if scenario == "launcher":
        return Launcher(cfg.launcher, world or cfg).sample(seed)
    if scenario == "replay":
        return Replay(ball_states or load_ball_states(DEFAULT_BALL_STATES, cfg)).sample(seed)
    anchor, length = hanging_ball(cfg, seed)
    return BallState(pos=anchor - np.array([0.0, 0.0, length]), vel=np.zeros(3), spin=np.zeros(3))


def is_long_ball(cfg: Config, ball: BallState) -> bool:
    """Whether the incoming ball, left alone, never bounces on the robot's half: a fault of whoever sent it.

    From the true initial state with the analytic flight and bounce model (it follows MuJoCo's ball to
    millimetres over a flight, docs/physics.md); the net is not in it (a ball into the net is `net_before_hit`).
    """
    bounces = ballistics.propagate_state(ball.pos, ball.vel, ball.spin, 2.0, ballistics.from_config(cfg))[3]
    return not any(b.position[1] < 0.0 for b in bounces)


def run_trial(cfg: Config, scenario: str, seed: int, ball_states: list[BallState] | None = None,
              keep_episode: bool = False, primitive: StrikePrimitive | None = None, gating: Gating | None = None
              ) -> tuple[TrialResult, Episode | None]:
    """One seeded trial. The strike primitive is `primitive` if given, else the file `strategy.primitive` if
    set, else the one imitated from the demonstration; the gating of a strike library likewise `gating`, the
    file `strategy.gating`, or the initial gating."""
    if scenario == "cup":
        from wam_tt.tasks import cup

        return cup.run_trial(cfg, seed, keep_episode)
    if scenario == "golf":
        from wam_tt.tasks import golf

        return golf.run_trial(cfg, seed, keep_episode)
    wall0 = time.perf_counter()
    global _trials_started  # per process: how many trials it has started (COMPILE_FROM_TRIAL)
    _trials_started += 1
    if _trials_started == COMPILE_FROM_TRIAL:
        compiled.enable()
    cfg = scenario_config(cfg, scenario)
    scene = scene_for(cfg)
    trial_truth = world_truth.draw(cfg, seed)
    world = World(cfg, scene, truth=trial_truth)
    if primitive is None and cfg.strategy.primitive:
        primitive = configured_primitive(cfg.strategy.primitive)
    if primitive is not None:
        # the brain's config only: the world (and its compiled scene, cached per config) stays the same
        cfg = primitive.apply(cfg)
    demos = strike_library(cfg, learned=primitive is not None)
    try:
        brain = Brain(belief.of(cfg), demos, belief.task_of(cfg, scenario),
                      strike_weights=primitive.weights if primitive is not None else None,
                      state=installation.robot_state(cfg),
                      gating=gating if gating is not None else configured_gating(cfg.strategy.gating))
    except PrimitiveError as exc:
        raise ConfigError(f"strike primitive: {exc}") from None
    except ValueError as exc:   # a library the selection cannot choose from, a gating that does not fit it
        raise ConfigError(str(exc)) from None
    if scenario == "hanging":
        scene_mod.place_string(world.model, *hanging_ball(cfg, seed))
    ball = initial_ball(cfg, scenario, seed, ball_states, trial_truth.world_config(cfg))
    world.reset(ball, brain.rest)
    judge = Judge(scene)
    rig = make_rig(cfg, camera_rng(seed), trial_truth.cameras)
    occluders = Occluders(world.model, world.data, scene.ball_body)
    frames_in_flight = DelayLine()

    h = world.timestep
    substeps = round(1.0 / (cfg.robot.control_rate * h))
    camera_every = 1.0 / cfg.perception.rate
    next_capture = 0.0
    n_ticks = round(cfg.trial.duration * cfg.robot.control_rate)
    # ground truth of every physics step, written in place (no per-step allocation): the prediction error reads
    # the ball at the hit, the Episode at every control tick
    truth_t, truth_pos = np.empty(n_ticks * substeps), np.empty((n_ticks * substeps, 3))
    steps_done = 0
    ball_now = world.ball_position_view
    model, data = world.model, world.data
    metrics = _HitMetrics()
    log_q, log_qd = [], []
    outcome_override = None
    # the simulated time reached, kept here: MuJoCo resets its clock (data.time) when the physics blows up
    t = 0.0
    try:
        for _ in range(n_ticks):
            t = data.time
            q, qd = world.encoders()
            tau = brain.tick(t, q, qd, frames_in_flight.pop_ready(t), keep_log=keep_episode)
            # the encoders' readings are kept always (two list appends): the joint peaks come from them at the end;
            # encoders that give no velocity leave the metrics the world's true one (never the brain's input)
            log_q.append(q)
            log_qd.append(qd if qd is not None else world.joint_velocity_truth())
            world.step(tau, 0)   # the motors hold this command for the whole control period
            perturbation = world.perturbation
            for _ in range(substeps):
                if perturbation is not None:   # the world's unannounced disturbance (world.perturbation)
                    perturbation.before_step(data, world.motor_command)
                # mj_step itself, not World.step: one Python call less per physics step
                mujoco.mj_step(model, data)
                now = data.time
                truth_t[steps_done] = now
                truth_pos[steps_done] = ball_now
                steps_done += 1
                began = judge.observe(model, data, now)
                if began:
                    metrics.on_events(judge.events[-began:], world, brain)
                if now >= next_capture - 1e-9:
                    # the rays must see the arm where it is now, not before the step
                    mujoco.mj_kinematics(model, data)
                    vel = world.ball_velocity_truth() if rig.wants_velocity else None
                    frames_in_flight.push(rig.capture(truth_pos[steps_done - 1].copy(), now, occluders, vel))
                    next_capture += camera_every
            world.check_stable()
            if judge.decided:
                break
    except SimulationError:
        outcome_override = "sim_error"
    except (ConfigError, BallStateError):
        raise   # bad input, the same for every trial
    except Exception as exc:
        raise TrialCrash(exc, t) from exc
    metrics.joints(np.array(log_q), np.array(log_qd), brain)
    verdict = judge.verdict()
    if outcome_override:
        verdict.outcome, verdict.returned = outcome_override, False
    truth = (truth_t[:steps_done], truth_pos[:steps_done])
    plan = metrics.plan_at_hit or brain.supervisor.plan
    result = TrialResult(
        seed=seed, scenario=scenario, outcome=verdict.outcome, hit=verdict.hit, returned=verdict.returned,
        landing_xy=list(verdict.landing_xy) if verdict.landing_xy else None,
        target_xy=[float(v) for v in (plan.target if plan is not None and scenario != "hanging"
                                      else cfg.strategy.target)],
        hit_time_s=verdict.hit_time, racket_velocity_error=metrics.racket_velocity_error,
        prediction_error_m=_prediction_error(plan, verdict, truth),
        sim_s=t if outcome_override else world.time, wall_s=time.perf_counter() - wall0,
        extra={**metrics.summary(brain, verdict),
               # None where no ball comes in (the hanging ball)
               "long_ball": is_long_ball(trial_truth.world_config(cfg), ball) if scenario != "hanging" else None,
               # why no robot could play this ball (moving away, from behind), or None
               "unplayable": unplayable(ball, cfg) if scenario != "hanging" else None,
               # what the realistic world drew for this trial (None in the ideal world; docs/realism.md)
               "truth": trial_truth.per_trial(),
               # when the world's disturbance of the arm fired (world time [s]; None: none, or it never fired)
               "perturbation_s": world.perturbation.start if world.perturbation is not None else None})
    episode = None
    if keep_episode:
        log = brain.log
        ticks = np.searchsorted(truth[0], np.array(log.time) - 1e-9)
        episode = Episode(time=np.array(log.time), q=np.array(log_q), qd=np.array(log_qd), q_des=np.array(log.q_des),
                          qd_des=np.array(log.qd_des), torque=np.array(log.torque),
                          ball_pos=truth[1][np.minimum(ticks, len(truth[1]) - 1)],
                          stages=[(s.start, s.name) for s in brain.supervisor.log.stages], verdict=verdict,
                          **_perception_log(log))
    return result, episode


def _perception_log(log) -> dict:
    """The brain's per-frame perception log as the Episode's arrays."""
    nan3 = np.full(3, np.nan)
    detections = [(i, m.camera, m.u, m.v) for i, f in enumerate(log.frames) for m in f.detections]
    return {
        "frame_time": np.array([f.capture_time for f in log.frames], dtype=float),
        "detections": np.array(detections, dtype=float).reshape(-1, 4),
        "triangulated": np.array([nan3 if p is None else p for p in log.points], dtype=float).reshape(-1, 3),
        "filter_pos": np.array([nan3 if s is None else s[0] for s in log.filter_state], dtype=float).reshape(-1, 3),
        "filter_cov": np.array([np.full((3, 3), np.nan) if s is None else s[1] for s in log.filter_state],
                            dtype=float).reshape(-1, 3, 3),
        "innovation_time": np.array(log.innovation_time, dtype=float),
        "innovation": np.array(log.innovation, dtype=float).reshape(-1, 3),
        "plans": list(log.plans)}


class _HitMetrics:
    """Figures of the strike from ground truth: racket velocity at contact, joint peaks, limits."""

    def __init__(self) -> None:
        self.racket_velocity_error: float | None = None
        self.racket_speed_error: float | None = None
        self.racket_angle_error: float | None = None
        self.racket_velocity: list[float] | None = None
        self.plan_at_hit = None
        self.peak_qd = 0.0
        self.limit_violation = 0.0
        self.net_before_hit = False
        self._incoming = True  # until the ball bounces on the robot's half or meets the racket
        self._vel = np.zeros(6)

    def joints(self, q: np.ndarray, qd: np.ndarray, brain: Brain) -> None:
        """Peak joint speed and the deepest excursion past a joint range, over the (T, n) encoder readings."""
        if len(q):
            r = brain.robot
            self.peak_qd = float(np.abs(qd).max())
            self.limit_violation = float(np.maximum(r.q_min - q, q - r.q_max).max())

    def on_events(self, events, world: World, brain: Brain) -> None:
        for event in events:
            if event.kind == "net" and self._incoming:
                # the incoming ball touched the net before the robot could hit it (in a serve: a let); a missed
                # ball knocked back by the arm into the net is not one
                self.net_before_hit = True
            if event.kind == "table" and event.pos[1] < 0.0:
                self._incoming = False
            if event.kind != "racket" or self.plan_at_hit is not None:
                continue
            self._incoming = False
            plan = brain.supervisor.plan
            self.plan_at_hit = plan
            m, d = world.model, world.data
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, m.site("racket_centre").id, self._vel, 0)
            actual = self._vel[3:].copy()
            self.racket_velocity = actual.tolist()
            if plan is not None:
                desired = plan.racket_vel
                self.racket_velocity_error = float(np.linalg.norm(actual - desired) / np.linalg.norm(desired))
                speed, angle = speed_and_angle_error(actual, desired)
                self.racket_speed_error, self.racket_angle_error = speed, math.degrees(angle)

    def summary(self, brain: Brain, verdict: Verdict) -> dict:
        return {
            "torque_saturation": brain.controller.saturation_fraction,
            "racket_speed_error": self.racket_speed_error,
            "racket_angle_error_deg": self.racket_angle_error,
            "racket_velocity_at_hit": self.racket_velocity,
            "desired_racket_velocity": (self.plan_at_hit.racket_vel.tolist() if self.plan_at_hit is not None
                                        else None),
            "peak_joint_speed": self.peak_qd,
            "peak_desired_joint_acceleration": brain.peak_qdd_des,
            "joint_limit_violation_rad": max(self.limit_violation, 0.0),
            "net_before_hit": self.net_before_hit,
            "plans": len(brain.supervisor.log.plans),
            "stages": [s.name for s in brain.supervisor.log.stages],
            **_stroke_choice(self.plan_at_hit or brain.supervisor.plan, brain),
        }


def _stroke_choice(plan, brain: Brain) -> dict:
    """Where the robot planned to hit, and the shares of the library's strikes it struck with (None: no plan,
    or no strike started)."""
    struck = any(s.name == "strike" for s in brain.supervisor.log.stages)
    shares = None
    if struck:
        shares = [0.0] * len(brain.strikes)
        for i, share in brain.supervisor.mix:
            shares[i] = share
    return {"hit_point": plan.ball_pos.tolist() if plan is not None else None,
            "hit_cost": plan.cost if plan is not None else None,
            "strike_shares": shares,
            "strike_rechoices": brain.strike_rechoices}


def _prediction_error(plan, verdict: Verdict, truth) -> float | None:
    """Predicted vs. true ball centre at the moment of the hit (racket contact, or the planned time if none)."""
    if plan is None or len(truth[0]) == 0:
        return None
    t_hit = verdict.hit_time if verdict.hit_time is not None else plan.time
    # the plan predicts the ball at plan.time; over the last few ms before it the ball flies straight
    predicted = plan.ball_pos - plan.ball_vel_in * (plan.time - t_hit)
    i = int(np.clip(np.searchsorted(truth[0], t_hit), 0, len(truth[0]) - 1))
    return float(np.linalg.norm(truth[1][i] - predicted))

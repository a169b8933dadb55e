"""An RL interface to the table-tennis trial: a `dm_env` environment built with dm-control's composer.

One agent step is one control period of the real WAM (1 / `robot.control_rate`, 2 ms: two 1 kHz physics steps).
The agent takes the place of the robot's brain, so it sees what the brain sees (docs/design.md, the rule of honesty):
its joint encoders and the ball as a `Tracker` estimates it from camera frames delivered with their latency. The
world side (camera rig, occlusion, judge) runs in the task's substep hooks exactly as `episode.run_trial` runs it;
the simulator's ball state goes only to the rig and the judge, never into an observation.

The scene is the one `world.scene.build` makes. Composer compiles its physics from an MJCF model, so the entity
holds `mjcf.from_xml_string(scene.to_xml())`; MJCF text keeps 6 significant digits, so after compiling, every
numeric parameter of the model is copied over from the full-precision model compiled from the `MjSpec` (the
structure is checked to be the same first). The physics is then identical to the classic trial's, bit for bit.

Reward (at the last step only): +1 returned, +0.2 hit but not returned, 0 otherwise (missed, or the physics went
unstable). See docs/rl.md.
"""

from __future__ import annotations

import functools
from collections import OrderedDict
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
from dm_control import composer, mjcf
from dm_control.composer.observation import observable
from dm_env import specs

from wam_tt import belief, installation
from wam_tt.config import Config
from wam_tt.episode import camera_rng, hanging_ball, initial_ball, scenario_config, scene_for
from wam_tt.perception import Tracker
from wam_tt.robot.velocity import JointVelocityEstimator
from wam_tt.world import scene as scene_mod
from wam_tt.world import truth as world_truth
from wam_tt.world.cameras import DelayLine, make_rig
from wam_tt.world.judge import Judge, Verdict
from wam_tt.world.occlusion import Occluders
from wam_tt.world.sim import SimulationError, World

if TYPE_CHECKING:
    from wam_tt.world.launcher import BallState

#: reward at the end of an episode, by the judge's outcome (anything else, e.g. missed or sim_error: 0)
OUTCOME_REWARD = {"returned": 1.0, "hit_not_returned": 0.2, "net": 0.2, "out": 0.2}
#: the observation keys, all from encoders and camera frames (tests/test_rl.py guards that this stays so)
OBSERVATION_KEYS = ("joint_pos", "joint_vel", "ball_pos", "ball_vel", "ball_valid", "time")
_SEED_RANGE = 2**31 - 1

# MjModel fields that describe names, not physics: dm-control names unnamed elements, so these differ in size
_NAME_FIELDS = ("names", "names_map", "paths", "text_data", "signature")


def _copy_model_parameters(src: mujoco.MjModel, dst: mujoco.MjModel) -> None:
    """Make `dst` (compiled from the scene's MJCF text) numerically equal to `src` (compiled from its MjSpec)."""
    sizes = [n for n in dir(src) if n.startswith("n") and isinstance(getattr(src, n), int)
             and n not in ("nnames", "nnames_map", "npaths", "nbuffer")]
    different = [n for n in sizes if getattr(src, n) != getattr(dst, n)]
    if different:
        raise ValueError(f"the MJCF round trip changed the scene's structure: {', '.join(different)}")
    for name in dir(src):
        if name.startswith(("_", "name_")) or name in _NAME_FIELDS:
            continue
        value = getattr(src, name)
        if isinstance(value, np.ndarray):
            getattr(dst, name)[...] = value
    for struct in ("opt", "stat"):
        s, d = getattr(src, struct), getattr(dst, struct)
        for field in dir(s):
            if field.startswith("_"):
                continue
            value = getattr(s, field)
            if isinstance(value, np.ndarray):
                getattr(d, field)[...] = value
            elif isinstance(value, (int, float)):
                setattr(d, field, value)


class TableTennisTask(composer.Task):
    """One trial as an RL episode: the agent commands joint torques, the judge's outcome is the reward."""

    def __init__(self, cfg: Config | None = None, scenario: str = "launcher",
                 ball_states: list[BallState] | None = None):
        cfg = scenario_config(cfg or Config(), scenario)
        self.cfg, self.scenario, self._ball_states = cfg, scenario, ball_states
        self.scene = scene_for(cfg)
        self._root = composer.ModelWrapperEntity(mjcf.from_xml_string(self.scene.to_xml()))
        self.set_timesteps(control_timestep=1.0 / cfg.robot.control_rate, physics_timestep=cfg.physics.timestep)
        self._n_steps = round(cfg.trial.duration * cfg.robot.control_rate)
        self._camera_period = 1.0 / cfg.perception.rate
        self._rest = np.array(cfg.robot.rest_posture, dtype=np.float64)
        #: the robot's state between trials (its installation's identified joint friction), as episode.run_trial
        #: gives it to the Brain: an agent that controls the arm as the brain does feeds it forward
        self.robot_state = installation.robot_state(cfg)

        model = self.scene.model
        acts = self.scene.arm_actuators
        self._ctrl_lo = model.actuator_ctrlrange[acts, 0].copy()
        self._ctrl_hi = model.actuator_ctrlrange[acts, 1].copy()
        self._actuator_names = [model.actuator(int(a)).name for a in acts]

        self._forced_seed: int | None = None
        self.episode_seed: int | None = None
        self._sim_error = False
        self._world: World | None = None
        self._observables = self._make_observables()

    # ------------------------------------------------------------------------------------------ composer
    @property
    def root_entity(self) -> composer.Entity:
        return self._root

    @property
    def task_observables(self) -> OrderedDict:
        return self._observables

    def _make_observables(self) -> OrderedDict:
        # the hooks compute the brain's view once per control step; the observables only hand it out
        # composer reads each once before the first episode to learn its shape and dtype: start from zeros
        n = len(self._rest)
        sizes = {"joint_pos": n, "joint_vel": n, "ball_pos": 3, "ball_vel": 3, "ball_valid": 1, "time": 1}
        self._obs = {key: np.zeros(sizes[key]) for key in OBSERVATION_KEYS}
        out = OrderedDict()
        for key in OBSERVATION_KEYS:
            obs = observable.Generic(functools.partial(self._read, key))
            obs.enabled = True
            out[key] = obs
        return out

    def _read(self, key: str, physics: Any) -> np.ndarray:
        return self._obs[key]

    def action_spec(self, physics: Any) -> specs.BoundedArray:
        return specs.BoundedArray(shape=self._ctrl_lo.shape, dtype=np.float64, minimum=self._ctrl_lo,
                                  maximum=self._ctrl_hi, name="\t".join(self._actuator_names))

    def get_discount_spec(self) -> specs.BoundedArray:
        return specs.BoundedArray((), np.float64, 0.0, 1.0, name="discount")

    def after_compile(self, physics: Any, random_state: np.random.RandomState) -> None:
        model, data = physics.model.ptr, physics.data.ptr
        _copy_model_parameters(self.scene.model, model)
        # World, Judge and Occluders act on the composer's own model and data: the scene's indices hold for it
        # (same structure), and World keeps the one place where a ball state is put into MuJoCo (set_ball). The
        # World keeps the scene's own model as the nominal one each trial's truth is written from (set_truth)
        world = World(self.cfg, self.scene, model=model, data=data)
        self._world = world
        self._occluders = Occluders(model, data, self.scene.ball_body)

    # ------------------------------------------------------------------------------------------ episodes
    def use_seed(self, seed: int) -> None:
        """Make the next episode trial `seed` (the seed of `wam-tt trial --seed`) instead of a drawn one."""
        self._forced_seed = int(seed)

    def initialize_episode(self, physics: Any, random_state: np.random.RandomState) -> None:
        if self._forced_seed is not None:
            seed, self._forced_seed = self._forced_seed, None
        else:
            seed = int(random_state.randint(_SEED_RANGE))
        self.episode_seed = seed
        world = self._world
        # world side: the truth and the random streams of trial `seed`, as episode.run_trial draws them (and in
        # its order: the truth, then the string)
        truth = world_truth.draw(self.cfg, seed)
        world.set_truth(truth)
        if self.scenario == "hanging":
            scene_mod.place_string(world.model, *hanging_ball(self.cfg, seed))
        world.reset(initial_ball(self.cfg, self.scenario, seed, self._ball_states, truth.world_config(self.cfg)),
                    self._rest)
        self._rig = make_rig(self.cfg, camera_rng(seed), truth.cameras)
        self._ball_before = world.ball_position()
        self._in_flight = DelayLine()
        self._next_capture = 0.0
        self.judge = Judge(self.scene)
        # brain side: a fresh tracker that knows the ball only from delivered frames
        self.tracker = Tracker(belief.of(self.cfg))
        # and its own joint velocities where the encoders give angles only
        self._joint_velocity = JointVelocityEstimator(len(self._rest), 1.0 / self.cfg.robot.control_rate)
        self._step = 0
        self._done = self._sim_error = False
        self._observe()

    def before_step(self, physics: Any, action: np.ndarray, random_state: np.random.RandomState) -> None:
        # the motors saturate at their limits; the command is held for the whole control period
        tau = np.clip(np.asarray(action, dtype=np.float64), self._ctrl_lo, self._ctrl_hi)
        # through the world's motors: the actuation delay and torque constants of its truth apply
        self._world.step(tau, 0)

    def after_substep(self, physics: Any, random_state: np.random.RandomState) -> None:
        world = self._world
        now = world.time
        self.judge.observe(world.model, world.data, now)
        ball = world.ball_position()
        if now >= self._next_capture - 1e-9:
            # the rays must see the arm where it is now, not before the step
            mujoco.mj_kinematics(world.model, world.data)
            # the ball's true velocity for unsynchronised or blurred cameras: over the last step (MuJoCo's own
            # step-mean velocity), as the environment never reads the ball's full true state
            vel = (ball - self._ball_before) / world.timestep if self._rig.wants_velocity else None
            self._in_flight.push(self._rig.capture(ball, now, self._occluders, vel))
            self._next_capture += self._camera_period
        self._ball_before = ball

    def after_step(self, physics: Any, random_state: np.random.RandomState) -> None:
        self._step += 1
        try:
            self._world.check_stable()
        except SimulationError:
            # composer has ended the episode already (PhysicsError); the verdict says why, as run_trial's does
            self._sim_error = True
        self._observe()
        self._done = self._sim_error or self.judge.decided or self._step >= self._n_steps

    def _observe(self) -> None:
        """The brain's view now: encoders, and the filter fed with the frames delivered by now."""
        world = self._world
        t = world.time
        for frame in self._in_flight.pop_ready(t):
            self.tracker.process(frame)
        q, qd = world.encoders()
        if qd is None:
            qd = self._joint_velocity.update(q)
        f = self.tracker.filter
        pos = f.position_at(t)
        valid = pos is not None
        self._obs = {
            "joint_pos": q, "joint_vel": qd,
            "ball_pos": pos if valid else np.zeros(3),
            # the filter's velocity at its last frame (a few ms old): the estimate is not propagated for it
            "ball_vel": f.velocity if valid else np.zeros(3),
            "ball_valid": np.array([1.0 if valid else 0.0]),
            "time": np.array([t]),
        }

    def get_reward(self, physics: Any) -> float:
        return OUTCOME_REWARD.get(self.verdict().outcome, 0.0) if self._done else 0.0

    def get_discount(self, physics: Any) -> float:
        # the end of a trial (outcome decided or time up) is a true end: nothing follows it
        return 0.0 if self._done else 1.0

    def should_terminate_episode(self, physics: Any) -> bool:
        return self._done

    # ------------------------------------------------------------------------------------------ results
    def verdict(self) -> Verdict:
        """The judge's verdict so far (world side: for metrics and logging, not for the agent's policy)."""
        verdict = self.judge.verdict()
        if self._sim_error:
            verdict.outcome, verdict.returned = "sim_error", False
        return verdict


def make_env(cfg: Config | None = None, *, seed: int | None = None, scenario: str = "launcher",
             ball_states: list[BallState] | None = None) -> composer.Environment:
    """The RL environment: episodes drawn from `seed` (the same seed, the same sequence of episodes).

    Every episode is a trial with a seed drawn from the environment's `random_state`; `env.task.use_seed(n)`
    makes the next one trial n. A physics blow-up ends the episode with reward 0 instead of raising.
    """
    task = TableTennisTask(cfg, scenario, ball_states)
    return composer.Environment(task, random_state=seed, strip_singleton_obs_buffer_dim=True,
                                raise_exception_on_physics_error=False, recompile_mjcf_every_episode=False,
                                # mj_step as the World steps (legacy_step would run mj_step2 then mj_step1)
                                legacy_step=False)


# ---------------------------------------------------------------------------------------------- gymnasium
@functools.cache
def _gymnasium_class() -> type:
    """The wrapper class, built on first use so that gymnasium stays an optional dependency."""
    try:
        import gymnasium
    except ImportError as exc:
        raise ImportError("the gymnasium wrapper needs gymnasium (pip install gymnasium); "
                          "the dm_env environment (make_env) works without it") from exc
    from gymnasium import spaces

    def box(spec: specs.Array) -> spaces.Box:
        lo = getattr(spec, "minimum", -np.inf)
        hi = getattr(spec, "maximum", np.inf)
        return spaces.Box(np.broadcast_to(lo, spec.shape).astype(spec.dtype),
                          np.broadcast_to(hi, spec.shape).astype(spec.dtype), spec.shape, spec.dtype)

    class TableTennisGymEnv(gymnasium.Env):
        """gymnasium view of `make_env`: Dict observations, Box torques; `terminated` when the judge decides,
        `truncated` when `trial.duration` is up (the reward is given either way)."""

        metadata: dict = {"render_modes": []}   # noqa: RUF012 (gymnasium's own convention)

        def __init__(self, cfg: Config | None = None, scenario: str = "launcher",
                     ball_states: list[BallState] | None = None):
            self._env = make_env(cfg, seed=0, scenario=scenario, ball_states=ball_states)
            self.action_space = box(self._env.action_spec())
            self.observation_space = spaces.Dict({k: box(s) for k, s in self._env.observation_spec().items()})

        @property
        def dm_env(self) -> composer.Environment:
            return self._env

        def reset(self, *, seed: int | None = None, options: dict | None = None):
            super().reset(seed=seed)
            if seed is not None:
                # gymnasium's seed is the trial seed itself: reset(seed=n) is trial n
                self._env.task.use_seed(seed)
            elif options and "trial_seed" in options:
                self._env.task.use_seed(options["trial_seed"])
            ts = self._env.reset()
            return dict(ts.observation), {"trial_seed": self._env.task.episode_seed}

        def step(self, action):
            ts = self._env.step(np.asarray(action, dtype=np.float64))
            info: dict = {}
            terminated = truncated = False
            if ts.last():
                task = self._env.task
                outcome = task.verdict().outcome
                # time running out truncates; a decided outcome or a physics blow-up ends the trial itself
                terminated = task.judge.decided or outcome == "sim_error"
                truncated = not terminated
                info = {"outcome": outcome, "trial_seed": task.episode_seed}
            return dict(ts.observation), float(ts.reward), terminated, truncated, info

        def close(self) -> None:
            self._env.close()

    return TableTennisGymEnv


def make_gymnasium_env(cfg: Config | None = None, scenario: str = "launcher",
                       ball_states: list[BallState] | None = None):
    """A `gymnasium.Env` over the same environment (needs gymnasium, which wam-tt does not depend on)."""
    return _gymnasium_class()(cfg, scenario, ball_states)


def control_steps(cfg: Config) -> int:
    """Agent steps of a full-length episode."""
    return round(cfg.trial.duration * cfg.robot.control_rate)


__all__ = ["OBSERVATION_KEYS", "OUTCOME_REWARD", "TableTennisTask", "control_steps", "make_env",
           "make_gymnasium_env"]

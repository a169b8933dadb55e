"""Measurements of what the simulated world does, for `scripts/validate_physics.py` and the physics tests.

Each function sets up one small experiment in the real scene (the full model) and reads the result
from ground truth. Experiments that isolate a contact switch off gravity and air so that the velocities just
before and after the contact are the impact velocities themselves.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from wam_tt import ballistics
from wam_tt.config import Config
from wam_tt.robot.control import InverseDynamicsController
from wam_tt.robot.model import RobotModel
from wam_tt.world.launcher import BallState, Launcher
from wam_tt.world.sim import World

#: a point beside the table where the ball flies freely (nothing to hit but the floor)
FREE_FLIGHT_START = np.array([3.0, 1.5, 2.0])


def contact_only(cfg: Config) -> Config:
    """The same scene with gravity and air switched off: a ball moves in a straight line until it touches."""
    return cfg.replace(physics=dataclasses.replace(cfg.physics, gravity=0.0),
                       ball=dataclasses.replace(cfg.ball, drag_k=0.0, magnus=0.0))


def _run_until_released(world: World, geom: int, max_steps: int = 2000, controller=None, hold=None,
                        approach: list | None = None) -> int:
    """Step until the ball has touched `geom` and left it again; returns the steps taken (-1 if no touch).

    `approach`, if given, receives the ball's velocity just before the first touch.
    """
    m, d = world.model, world.data
    ball = world.scene.geom_ids["ball"]
    touched = False
    for i in range(max_steps):
        if not touched and approach is not None:
            approach[:] = [world.ball_truth().vel]
        if controller is not None:
            q, qd = world.encoders()
            zeros = np.zeros_like(q)
            d.ctrl[world.scene.arm_actuators] = controller.torque(q, qd, hold, zeros, zeros)
        mujoco.mj_step(m, d)
        g = d.contact.geom[:d.ncon]
        now = bool((((g[:, 0] == ball) & (g[:, 1] == geom)) | ((g[:, 1] == ball) & (g[:, 0] == geom))).any())
        if now and _pushing(m, d, ball, geom):
            touched = True
        elif touched and not now:
            return i + 1
    return -1


def _pushing(m: mujoco.MjModel, d: mujoco.MjData, ball: int, geom: int) -> bool:
    force = np.zeros(6)
    for i in range(d.ncon):
        g = d.contact.geom[i]
        if {int(g[0]), int(g[1])} == {ball, geom}:
            mujoco.mj_contactForce(m, d, i, force)
            if force[0] > 0:
                return True
    return False


def table_impact(cfg: Config, vel: np.ndarray, spin: np.ndarray, world: World | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Ball velocity and spin just after one table bounce, gravity and air off. `vel` points down."""
    world = world or World(contact_only(cfg))
    vel = np.asarray(vel, dtype=float)
    # start 1 cm above contact, far from the net and the edges
    gap = 0.01
    start = np.array([0.2, -0.7, cfg.table.height + cfg.ball.radius + gap])
    world.reset(BallState(pos=start, vel=vel, spin=np.asarray(spin, dtype=float)), _park(cfg))
    if _run_until_released(world, world.scene.geom_ids["table"]) < 0:
        raise RuntimeError("the ball never touched the table")
    truth = world.ball_truth()
    return truth.vel, truth.spin


def table_cor(cfg: Config, impact_speed: float, world: World | None = None) -> float:
    """Normal coefficient of restitution of a straight-down impact at `impact_speed`."""
    vel_after, _ = table_impact(cfg, np.array([0.0, 0.0, -impact_speed]), np.zeros(3), world)
    return float(vel_after[2] / impact_speed)


def drop_rebound_height(cfg: Config, drop_height: float) -> float:
    """Rebound height of a ball dropped from rest `drop_height` above the table (full physics: gravity, air)."""
    world = World(cfg)
    start = np.array([0.2, -0.7, cfg.table.height + cfg.ball.radius + drop_height])
    world.reset(BallState(pos=start, vel=np.zeros(3), spin=np.zeros(3)), _park(cfg))
    if _run_until_released(world, world.scene.geom_ids["table"], max_steps=5000) < 0:
        raise RuntimeError("the ball never touched the table")
    m, d = world.model, world.data
    top = world.ball_truth().pos[2]
    while d.qvel[world.scene.ball_dof + 2] > 0:
        mujoco.mj_step(m, d)
        top = max(top, d.xpos[world.scene.ball_body][2])
    return float(top - cfg.table.height - cfg.ball.radius)


def _park(cfg: Config) -> np.ndarray:
    """An arm posture out of the way of the test balls (the rest posture: the experiments stay clear of it)."""
    return np.array(cfg.robot.rest_posture)


def free_flight(cfg: Config, vel: np.ndarray, spin: np.ndarray, duration: float,
                start: np.ndarray = FREE_FLIGHT_START) -> tuple[np.ndarray, np.ndarray]:
    """(times, positions) of a ball flying freely in MuJoCo, sampled every physics step."""
    world = World(cfg)
    world.reset(BallState(pos=start.copy(), vel=np.asarray(vel, float), spin=np.asarray(spin, float)), _park(cfg))
    n = round(duration / world.timestep)
    times, positions = np.empty(n + 1), np.empty((n + 1, 3))
    times[0], positions[0] = 0.0, start
    m, d = world.model, world.data
    for i in range(1, n + 1):
        mujoco.mj_step(m, d)
        times[i], positions[i] = d.time, world.ball_truth().pos
    return times, positions


@dataclasses.dataclass
class RacketShot:
    cor: float                  # relative normal velocity after / before, sign flipped
    returned: bool              # the ball came back out on the side it came from (no tunnelling)
    ball_vel_after: np.ndarray
    racket_vel_before: np.ndarray
    racket_vel_after: np.ndarray


def racket_shot(cfg: Config, speed: float, settle_s: float = 0.3) -> RacketShot:
    """Fire the ball along the racket normal at its centre while the arm holds its rest posture under control.

    Full physics (gravity, air): the ball starts 3 cm from the face, and the COR is taken from its velocity
    just before the touch. The arm is held by the brain's own inverse-dynamics controller, so the racket is as
    stiff as the real arm makes it.
    """
    world = World(cfg)
    robot = RobotModel.from_config(cfg.robot, cfg.racket)
    controller = InverseDynamicsController(robot, np.array(cfg.robot.kp), np.array(cfg.robot.kd))
    hold = np.array(cfg.robot.rest_posture)
    far = BallState(pos=np.array([3.0, 3.0, 0.5]), vel=np.zeros(3), spin=np.zeros(3))
    world.reset(far, hold)
    m, d = world.model, world.data
    zeros = np.zeros_like(hold)
    for _ in range(int(settle_s / world.timestep)):   # let the held arm settle before the shot
        q, qd = world.encoders()
        d.ctrl[world.scene.arm_actuators] = controller.torque(q, qd, hold, zeros, zeros)
        world.set_ball(far)
        mujoco.mj_step(m, d)
    centre, rot = world.site_pose("racket_centre")
    normal = rot[:, 2]
    gap = cfg.racket.thickness / 2 + cfg.ball.radius + 0.03
    start = centre + normal * gap
    world.set_ball(BallState(pos=start, vel=-speed * normal, spin=np.zeros(3)))
    mujoco.mj_forward(m, d)
    racket_body = m.body("racket").id
    racket_vel = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, racket_body, racket_vel, 0)
    v_racket_before = racket_vel[3:].copy()
    approach: list = []
    steps = _run_until_released(world, world.scene.geom_ids["racket"], max_steps=200, controller=controller,
                                hold=hold, approach=approach)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, racket_body, racket_vel, 0)
    v_ball = world.ball_truth().vel
    rel_before = ((approach[0] if approach else -speed * normal) - v_racket_before) @ normal
    rel_after = (v_ball - racket_vel[3:]) @ normal
    side = (world.ball_truth().pos - world.site_pose("racket_centre")[0]) @ normal
    return RacketShot(cor=float(-rel_after / rel_before), returned=bool(steps > 0 and side > 0),
                      ball_vel_after=v_ball, racket_vel_before=v_racket_before, racket_vel_after=racket_vel[3:].copy())


# ---------------------------------------------------------------------------------------------------------------
# The real table: DeepMind's identified MuJoCo model of ball and table (docs/real_table.md)

#: Their ball-table model, numbers as published with their ball states, the table surface put at the world's
#: table height so that world-frame states go in unchanged. No net, no buoyancy: it is their model, not ours.
IDENTIFIED_XML = """
<mujoco model="identified_real_table">
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" density="1.225" viscosity="1.8e-5"/>
  <worldbody>
    <geom name="table" type="box" size="{half_w} {half_l} 0.0125" pos="0 0 {top_z}"/>
    <body name="ball" pos="0 0 1">
      <freejoint/>
      <inertial pos="0 0 0" mass="0.0027" diaginertia="7.2e-7 7.2e-7 7.2e-7"/>
      <geom name="ball" type="sphere" size="0.02" contype="0" conaffinity="0"
            fluidshape="ellipsoid" fluidcoef="0.235 0.25 0.0 1.0 1.0"/>
    </body>
  </worldbody>
  <contact>
    <pair geom1="ball" geom2="table" solref="-1000000 -17" solimp="0.98 0.99 0.001 0.5 2"
          friction="0.1 0.1 0.005 0.0001 0.0001" solreffriction="-0.0 -200.0"/>
  </contact>
</mujoco>
"""

#: the plane near the robot's end where the comparison reads position, height and time (world frame)
ROBOT_END_Y = -1.2


def identified_model(cfg: Config) -> mujoco.MjModel:
    """DeepMind's identified ball-table model, in the world frame of `cfg`'s table."""
    t = cfg.table
    return mujoco.MjModel.from_xml_string(IDENTIFIED_XML.format(
        half_w=t.width / 2, half_l=t.length / 2, top_z=t.height - 0.0125))


@dataclasses.dataclass
class Track:
    """A ball rolled out step by step: times (T,), positions and velocities (T, 3); `touched` lists the geoms
    other than the table the ball met (the net, in our scene), which the identified model does not have."""

    times: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    touched: set[str]


def _keep_rolling(pos: np.ndarray, t: float, cfg: Config, max_time: float) -> bool:
    return t < max_time and pos[1] > ROBOT_END_Y - 0.05 and pos[2] > cfg.table.height - 0.2


def roll_identified(cfg: Config, model: mujoco.MjModel, data: mujoco.MjData, ball: BallState,
                    max_time: float = 2.0) -> Track:
    """The ball in the identified model from `ball`, as its authors set a state: qvel is the velocity itself.

    Stops when the ball is 5 cm past y = ROBOT_END_Y, has fallen 20 cm below the table top, or at `max_time`.
    Velocities are read as instantaneous ones (step mean + a h/2), as `World.ball_truth` reads ours.
    """
    mujoco.mj_resetData(model, data)
    data.qpos[:3], data.qpos[3:7] = ball.pos, (1.0, 0.0, 0.0, 0.0)
    data.qvel[:3], data.qvel[3:6] = ball.vel, ball.spin
    mujoco.mj_forward(model, data)
    h = model.opt.timestep
    times, pos, vel = [0.0], [ball.pos.copy()], [ball.vel.copy()]
    while _keep_rolling(pos[-1], times[-1], cfg, max_time):
        mujoco.mj_step(model, data)
        times.append(data.time)
        pos.append(data.qpos[:3].copy())
        vel.append(data.qvel[:3] + 0.5 * h * data.qacc[:3])
    return Track(np.array(times), np.array(pos), np.array(vel), set())


def roll_world(world: World, ball: BallState, max_time: float = 2.0) -> Track:
    """The ball in the world's own scene from `ball` (the arm parked in its rest posture), same stops."""
    cfg = world.cfg
    world.reset(ball, _park(cfg))
    m, d = world.model, world.data
    ball_geom, table = world.scene.geom_ids["ball"], world.scene.geom_ids["table"]
    touched: set[str] = set()
    times, pos, vel = [0.0], [ball.pos.copy()], [ball.vel.copy()]
    while _keep_rolling(pos[-1], times[-1], cfg, max_time):
        mujoco.mj_step(m, d)
        for g in d.contact.geom[:d.ncon]:
            if ball_geom in g and table not in g:
                touched.add(m.geom(int(g[0] if g[1] == ball_geom else g[1])).name)
        truth = world.ball_truth()
        times.append(d.time)
        pos.append(truth.pos)
        vel.append(truth.vel)
    return Track(np.array(times), np.array(pos), np.array(vel), touched)


@dataclasses.dataclass
class TrackBounce:
    time: float               # when the incoming flight reaches the contact height (interpolated)
    point: np.ndarray         # ball centre there (x, y)
    vel_in: np.ndarray        # velocity at the last sample before the contact
    vel_out: np.ndarray       # velocity one sample after the first sample above the contact height


@dataclasses.dataclass
class TrackEvents:
    bounces: list[TrackBounce]
    end_time: float | None         # crossing of y = ROBOT_END_Y toward the robot (interpolated), or None
    end_pos: np.ndarray | None     # ball centre there


def track_events(track: Track, cfg: Config) -> TrackEvents:
    """Table bounces and the crossing of y = ROBOT_END_Y, read the same way from either model's track.

    A bounce starts at the first sample whose centre is below the contact height (table top + radius) while
    moving down over the table; its time and point are where the straight line between that sample and the one
    before reaches the contact height; it ends at the next sample above that height. The velocity after it is
    read one sample later, from a step that started in free flight (a velocity read from a step that still had
    the contact in it carries that step's contact acceleration).
    """
    zc = cfg.table.height + cfg.ball.radius
    half_w, half_l = cfg.table.width / 2, cfg.table.length / 2
    t, p, v = track.times, track.pos, track.vel
    bounces: list[TrackBounce] = []
    i = 1
    while i < len(t):
        if p[i, 2] < zc <= p[i - 1, 2] and v[i - 1, 2] < 0:
            f = (p[i - 1, 2] - zc) / (p[i - 1, 2] - p[i, 2])
            point = p[i - 1] + f * (p[i] - p[i - 1])
            j = i
            while j < len(t) and p[j, 2] < zc:
                j += 1
            if abs(point[0]) <= half_w and abs(point[1]) <= half_l and j + 1 < len(t):
                bounces.append(TrackBounce(float(t[i - 1] + f * (t[i] - t[i - 1])), point[:2].copy(),
                                           v[i - 1].copy(), v[j + 1].copy()))
            i = j
        i += 1
    end_time = end_pos = None
    below = np.nonzero(p[:, 1] < ROBOT_END_Y)[0]
    if below.size and below[0] > 0:
        k = int(below[0])
        f = (p[k - 1, 1] - ROBOT_END_Y) / (p[k - 1, 1] - p[k, 1])
        end_time = float(t[k - 1] + f * (t[k] - t[k - 1]))
        end_pos = p[k - 1] + f * (p[k] - p[k - 1])
    return TrackEvents(bounces, end_time, end_pos)


def rally_states(n: int, cfg: Config, seed: int = 0) -> list[BallState]:
    """`n` rally balls toward the robot (world frame): the rally launcher's balls (world.launcher.RallyGun) of
    trial seeds from `seed` on, in the world `cfg`, with its speed and spin statistics (the published ones of
    DeepMind's real rally set by default; no rally states are shipped, only the serves).

    Where they start and bounce is the comparison's own: from the opponent's racket 0.2-0.8 m behind the far end,
    0.15-0.45 m above the table, to a first bounce in the middle of the robot's half (|x| <= 0.6 m, 0.3-1.1 m from
    the net); and a seed whose ball would bounce a second time on the table (the analytic model's flight: a slow
    short ball) is passed over, so that each reaches the robot's end after one bounce. The second bounce is the
    serves' part of the comparison; balls that bounce just behind the net arrive steeply against their slip,
    where the two contact models part by design (docs/real_table.md)."""
    t = cfg.table
    far_end = t.length / 2
    launcher = dataclasses.replace(
        cfg.launcher, mode="rally",
        rally_start_min=(-0.5, far_end + 0.2, t.height + 0.15), rally_start_max=(0.5, far_end + 0.8, t.height + 0.45),
        rally_bounce_min=(-0.6, -1.1), rally_bounce_max=(0.6, -0.3))
    gun, model = Launcher(launcher, cfg), ballistics.from_config(cfg)
    states: list[BallState] = []
    s = seed
    while len(states) < n:
        ball = gun.sample(s)
        s += 1
        if len(ballistics.propagate_state(ball.pos, ball.vel, ball.spin, 2.0, model)[3]) == 1:
            states.append(ball)
    return states


#: the identified model's ball-table contact and the solver options it was identified with (MuJoCo defaults)
IDENTIFIED_CONTACT = {"solref": (-1e6, -17.0), "solimp": (0.98, 0.99, 0.001, 0.5, 2.0),
                      "friction": (0.1, 0.1, 0.005, 0.0001, 0.0001), "solreffriction": (-0.0, -200.0),
                      "impratio": 1.0, "noslip_iterations": 0}


def use_identified_table_contact(world: World) -> None:
    """Put the identified model's ball-table contact, as it is, into `world`'s compiled scene (in place).

    The alternative to re-fitting our one-step contact, measured by scripts/validate_physics.py --against-identified: the pair's
    solref, solimp, friction and solreffriction, and the global impratio and noslip iterations it was identified
    under (the racket's frictionless condim-1 pair has no friction rows, so those two do not reach it).
    """
    m = world.model
    ball, table = world.scene.geom_ids["ball"], world.scene.geom_ids["table"]
    i = next(k for k in range(m.npair) if {int(m.pair_geom1[k]), int(m.pair_geom2[k])} == {ball, table})
    c = IDENTIFIED_CONTACT
    m.pair_solref[i], m.pair_solimp[i] = c["solref"], c["solimp"]
    m.pair_friction[i], m.pair_solreffriction[i] = c["friction"], c["solreffriction"]
    m.opt.impratio, m.opt.noslip_iterations = c["impratio"], c["noslip_iterations"]


@dataclasses.dataclass
class Pairing:
    """One real ball rolled out in both models."""

    state: BallState
    theirs: TrackEvents
    ours: TrackEvents
    touched: set[str]          # what the ball met in our scene besides the table (the identified model has no net)


def against_identified(cfg: Config, states: list[BallState], contact=None) -> list[Pairing]:
    """Every state rolled out in the identified model and in the scene of `cfg`.

    `contact`, if given, is applied to the world before the rollouts (e.g. `use_identified_table_contact`).
    """
    model = identified_model(cfg)
    data = mujoco.MjData(model)
    world = World(cfg)
    if contact is not None:
        contact(world)
    out = []
    for state in states:
        theirs = track_events(roll_identified(cfg, model, data, state), cfg)
        track = roll_world(world, state)
        out.append(Pairing(state, theirs, track_events(track, cfg), track.touched))
    return out

"""Typed, validated configuration of a trial.

The configuration is a tree of frozen dataclasses. Its defaults are the source of truth; `configs/default.toml`
spells them out for users (a test keeps the two equal). A configuration is read from TOML, patched by
``--set key=value`` overrides, validated as a whole, and saved with results (`to_toml`) so that every result can
be reproduced from (config, seed).

Every problem (unknown key, wrong type, value out of range, unreadable file) raises `ConfigError` with one line
that names the key or file; the command line turns it into exit status 2.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

from wam_tt.package_data import packaged_config


class ConfigError(ValueError):
    """A configuration problem, described in one line that names the key or file."""


# What the scene builds around the configured sizes (world/scene.py builds with these): values that would give
# its geoms a zero or negative size are refused here, before MuJoCo sees them.
#: the table top is a slab this thick on four legs that fill the height below it [m]
TABLE_TOP_THICKNESS = 0.025
#: the ball gun's body hangs 0.08 m below its barrel on a stand that starts 0.02 m above the floor [m]
LAUNCHER_MIN_HEIGHT = 0.1
#: the scene's offscreen framebuffer [px]: no camera image rendered from it may be larger
OFFSCREEN_WIDTH, OFFSCREEN_HEIGHT = 1280, 720

# The fastest ball a state may have. The real data: serves up to 8.96 m/s and 110 rad/s (data/real_serves.json),
# rally balls up to 13.8 m/s (docs/physics.md); the hardest smashes reach about 30 m/s and the heaviest loops
# about 950 rad/s (9,000 rpm). The bounds leave a margin above those: 4.5x the fastest serve, 9x its spin.
MAX_BALL_SPEED = 40.0   # [m/s]
MAX_BALL_SPIN = 1000.0  # [rad/s]


def _spec(default: Any, *, lo: float | None = None, hi: float | None = None, lo_open: bool = False,
          hi_open: bool = False, doc: str = "", choices: tuple[str, ...] | None = None) -> Any:
    """A field with its allowed range (bounds apply to every element of a tuple)."""
    meta = {"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open, "doc": doc, "choices": choices}
    if isinstance(default, (list, dict)):
        raise TypeError("use tuples for sequence defaults")
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class PhysicsConfig:
    timestep: float = _spec(0.001, lo=1e-5, hi=0.005, doc="physics step h [s]; contact damping derives from it")
    integrator: str = _spec("implicitfast", choices=("implicitfast", "euler"),
                            doc="the one-step restitution recipe breaks with RK4 (docs/physics.md)")
    speculative: bool = _spec(False, doc="MuJoCo speculative contacts; off: measured, they wreck the racket's "
                              "restitution above 8 m/s (README, physics)")
    noslip_iterations: int = _spec(10, lo=0, hi=1000, doc="friction taken out of the main solve")
    # measured (30 and 60 deg bounces at 6 m/s with 150 rad/s): the table COR stays 0.880 up to impratio 1e-3 and
    # turns 1.17 at 1e-2, friction back in the main solve
    impratio: float = _spec(1e-5, lo=0.0, lo_open=True, hi=1e-3,
                            doc="global; tiny so that friction does not alter COR")
    # -40 C air at sea level is 1.5 kg/m^3: no air at a table is denser
    air_density: float = _spec(1.2, lo=0.0, lo_open=True, hi=2.0, doc="[kg/m^3], for drag and Magnus")
    # the WAM's continuous torques hold it still anywhere in its range up to 27.6 m/s^2 (measured on the model):
    # 2 g leaves the controller room to move it
    gravity: float = _spec(9.81, lo=0.0, hi=20.0, doc="[m/s^2]")
    contact_stiffness: float = _spec(200.0, lo=0.0, lo_open=True,
                                     doc="direct-form solref stiffness of the one-step ball contacts")


@dataclass(frozen=True)
class BallConfig:
    radius: float = _spec(0.02, lo=0.0, lo_open=True, hi=0.1, doc="[m], ITTF 40 mm ball")
    mass: float = _spec(0.0027, lo=0.0, lo_open=True, hi=0.1, doc="[kg]")
    # bounds: 7.5x and 6.6x the 40 mm ball's; they keep the velocity change per step of drag (h k |v|) and the
    # turn per step of Magnus (h C_M |w|) at or below 0.25 for the fastest ball at the longest step
    drag_k: float = _spec(0.134, lo=0.0, hi=1.0, doc="k of a_drag = -k |v| v [1/m]")
    magnus: float = _spec(0.0076, lo=0.0, hi=0.05, doc="C_M of a_Magnus = C_M (w x v)")
    buoyancy: bool = _spec(True, doc="air buoyancy (1.5 % of the weight); off as in the identified real-table model, "
                           "whose drag and Magnus were identified without it (configs/identified_table.toml)")


@dataclass(frozen=True)
class TableConfig:
    height: float = _spec(0.76, lo=0.0, lo_open=True, doc="surface above the floor [m]")
    length: float = _spec(2.74, lo=0.0, lo_open=True, doc="along y [m]")
    width: float = _spec(1.525, lo=0.0, lo_open=True, doc="along x [m]")
    cor: float = _spec(0.88, lo=0.0, hi=1.0, lo_open=True, hi_open=True, doc="normal restitution, ball on table")
    friction: float = _spec(0.2, lo=0.0, doc="Coulomb friction, ball on table")
    net_height: float = _spec(0.1525, lo=0.0, lo_open=True, doc="[m]")
    net_overhang: float = _spec(0.1525, lo=0.0, doc="net beyond each side line [m]")


@dataclass(frozen=True)
class RacketConfig:
    cor: float = _spec(0.78, lo=0.0, hi=1.0, lo_open=True, hi_open=True, doc="normal restitution, ball on racket")
    friction: float = _spec(0.0, lo=0.0,
                            doc="Coulomb friction, ball on racket; 0 is the frictionless mirror-law racket")
    radius: float = _spec(0.076, lo=0.03, hi=0.15, doc="blade radius [m]")
    thickness: float = _spec(0.024, lo=0.002, hi=0.05,
                             doc="collision thickness of the blade [m]; no tunnelling below (r + t/2)/h")
    blade_mass: float = _spec(0.12, lo=0.0, lo_open=True, hi=0.5, doc="[kg]")
    handle_mass: float = _spec(0.05, lo=0.0, hi=0.5, doc="[kg]")
    handle_length: float = _spec(0.10, lo=0.0, hi=0.3, doc="[m]")
    offset: float = _spec(0.30, lo=0.0, hi=0.6, doc="blade centre from the wrist centre along the last axis [m]")
    face_roll: float = _spec(-math.pi / 2, lo=-math.pi, hi=math.pi,
                             doc="blade rotation about the end-effector x axis [rad] (MPI: -90 deg)")


@dataclass(frozen=True)
class RobotConfig:
    model: str = _spec("wam", choices=("wam", "g1"),
                       doc="arm model: the Barrett WAM (models/wam/) or the Unitree G1 humanoid's right arm "
                           "(example-robot-data's URDF; configs/g1.toml)")
    mount_pos: tuple[float, float, float] = _spec(
        (0.0, -1.8, 1.67), doc="world position of DH frame 0 (J1/J2 intersection) [m]; 0.43 m behind the table's "
                               "end, 0.91 m above it: it reaches short balls over the table and long ones behind it")
    mount_rpy: tuple[float, float, float] = _spec(
        (math.pi, 0.0, 0.0), lo=-2 * math.pi, hi=2 * math.pi,
        doc="mount orientation, roll-pitch-yaw about fixed x, y, z [rad]; roll pi hangs the arm from the ceiling")
    rest_posture: tuple[float, ...] = _spec(
        (0.301, -0.973, -0.148, 1.806, -0.88, 0.301, 0.829),
        doc="joint posture held while waiting [rad]: every strike of the library starts from it (scripts/"
            "make_library.py --rest)")
    kp: tuple[float, ...] = _spec((200.0, 300.0, 100.0, 100.0, 10.0, 10.0, 2.5), lo=0.0,
                                  doc="PD stiffness [N m/rad] (MPI SL defaults)")
    kd: tuple[float, ...] = _spec((7.0, 15.0, 5.0, 2.5, 0.3, 0.3, 0.05), lo=0.0, doc="PD damping [N m s/rad]")
    control_rate: float = _spec(500.0, lo=1.0, hi=10000.0, doc="joint control rate [Hz]")
    range_margin: float = _spec(0.02, lo=0.0, hi=0.5,
                                doc="the brain keeps its references this far inside the joints' ranges (hitting "
                                    "postures, strike starts, swing backs) [rad], and bends a reference smoothly onto "
                                    "that soft range over as much again before it, or over the distance the arm "
                                    "stops in at strategy.max_swing_accel where it comes faster, so that a joint "
                                    "arriving fast is slowed before the edge: a joint tracked less tightly "
                                    "overshoots its reference by more")
    # measured (20 launcher trials with the realistic joint friction): landing error 0.124, 0.030, 0.077, 0.137 m
    # at 2, 5, 10, 20 1/s, 0.466 m without. Off by default since the friction is identified per installation
    # (friction_identification): in the realistic world, first 300 real serves returned 76.0 % identified, 69.3 %
    # identified and adapted at 5 1/s; 200 launcher balls landed 0.097 and 0.098 m (median) off the target
    friction_adaptation: float = _spec(0.0, lo=0.0, hi=100.0,
                                       doc="rate [1/s] at which the controller identifies the joints' Coulomb "
                                           "friction from its own PD torque and feeds it forward; 0: off")
    friction_identification: bool = _spec(True, doc="identify the joints' friction once per installation in a "
                                                    "slow identification run and feed it forward (robot/friction_id.py)")


@dataclass(frozen=True)
class LauncherConfig:
    """Ball gun at the far end. `box` (MPI): position, velocity and spin drawn uniformly from ranges. `rally`:
    balls like a real rally's, speed and spin log-normal, aimed at a first bounce drawn on the robot's half."""

    mode: str = _spec("box", choices=("box", "rally"),
                      doc="box: uniform ranges (position_*, velocity_*, spin_*); rally: the rally_* statistics")
    position_min: tuple[float, float, float] = _spec((-0.15, 1.57, 0.89), doc="[m]")
    position_max: tuple[float, float, float] = _spec((0.15, 1.62, 0.93), doc="[m]")
    velocity_min: tuple[float, float, float] = _spec((-0.3, -5.4, 3.2), doc="[m/s]")
    velocity_max: tuple[float, float, float] = _spec((0.3, -5.0, 3.5), doc="[m/s]")
    spin_min: tuple[float, float, float] = _spec((10.0, -10.0, -10.0), doc="[rad/s]")
    spin_max: tuple[float, float, float] = _spec((40.0, 10.0, 10.0), doc="[rad/s]")
    # rally defaults: the published statistics of DeepMind's real rally set (D'Ambrosio et al. 2025): speed median
    # 5.5 m/s (5-95 %: 3.9-7.8), spin median 54 rad/s (95 %: 104), 37 % topspin
    rally_speed_median: float = _spec(5.5, lo=0.5, hi=MAX_BALL_SPEED / 2,
                                      doc="median ball speed at the start, log-normal [m/s]")
    rally_speed_p95: float = _spec(7.8, lo=0.5, hi=MAX_BALL_SPEED / 2,
                                   doc="95th percentile of the speed [m/s]; the 5th is median^2 / p95")
    rally_spin_median: float = _spec(54.0, lo=0.0, lo_open=True, hi=MAX_BALL_SPIN / 2,
                                     doc="median spin, log-normal [rad/s]")
    rally_spin_p95: float = _spec(104.0, lo=0.0, lo_open=True, hi=MAX_BALL_SPIN / 2,
                                  doc="95th percentile of the spin [rad/s]")
    rally_topspin_share: float = _spec(0.37, lo=0.0, hi=1.0, doc="share of topspin balls; the rest backspin")
    rally_spin_tilt: float = _spec(40.0, lo=0.0, hi=90.0,
                                   doc="spin axis tilted uniformly up to this far from the pure top/backspin axis "
                                       "toward sidespin [deg]")
    # the start box reaches from 0.4 m behind the far end to halfway over the far half: measured, from 0.2-0.8 m
    # behind the far end a 4.5 m/s ball reaches the robot's half over the net from 5-8 % of the start and bounce
    # points, a 3.9 m/s one (the 5th percentile) from none (the short balls of a rally are hit over the table)
    rally_start_min: tuple[float, float, float] = _spec((-0.5, 0.8, 0.91),
                                                        doc="start box at the far end (the opponent's racket), "
                                                            "low corner [m]")
    rally_start_max: tuple[float, float, float] = _spec((0.5, 1.8, 1.21), doc="start box, high corner [m]")
    rally_bounce_min: tuple[float, float] = _spec((-0.65, -1.37),
                                                  doc="first bounce drawn uniformly in this box on the robot's "
                                                      "half, low corner (x, y) [m]")
    rally_bounce_max: tuple[float, float] = _spec((0.65, 0.0), doc="first-bounce box, high corner (x, y) [m]")


@dataclass(frozen=True)
class HangingConfig:
    anchor: tuple[float, float, float] = _spec((0.35, -1.45, 2.0), doc="ceiling point of the string [m]: the ball hangs 0.35 m in front of the arm's base, behind the table")
    string_length: float = _spec(0.95, lo=0.05, hi=2.0, doc="[m]")
    enabled: bool = _spec(False, doc="attach the string (the hanging scenario turns it on)")
    disc_radius: float = _spec(0.25, lo=0.0, hi=1.0,
                               doc="trial seeds spread the ball over a disc of this radius across the table [m]")
    racket_velocity: tuple[float, float, float] = _spec((0.0, 2.0, 0.6),
                                                        doc="desired racket velocity at the hit [m/s]")


#: the strike library (scripts/make_library.py): a forehand in front of the robot, to both sides and far to both
#: sides, a short ball over the table, a high ball taken late, the return of a serve
LIBRARY = tuple(f"models/demos/{name}.npz" for name in ("forehand", "left", "right", "far_left", "far_right", "short",
                                                       "high", "serve"))


@dataclass(frozen=True)
class PaddleConfig:
    """Ball-Paddling (the `paddle` scenario): the racket face up, the ball tied to its centre by an elastic string,
    kept bouncing by a rhythmic movement primitive run open-loop (docs/paddle.md)."""

    stiffness: float = _spec(2.0, lo=0.0, lo_open=True, hi=1000.0,
                             doc="the string's stiffness when stretched past its rest length [N/m]")
    rest_length: float = _spec(0.35, lo=0.0, lo_open=True, hi=1.0,
                               doc="the string's rest length, racket centre to ball centre [m]; slack below")
    racket_position: tuple[float, float, float] = _spec(
        (0.3, -2.2, 1.0), doc="the racket centre of the paddle posture, its face up [m]")
    racket_friction: float = _spec(0.3, lo=0.0, hi=2.0,
                                   doc="ball on the paddle's rubber, Coulomb (plausible, not measured): the "
                                       "paddle's racket.friction, which table tennis keeps 0 for the mirror law")
    start_offset: float = _spec(0.02, lo=0.0, hi=0.1,
                                doc="trial seeds rest the ball this far at most from the racket centre [m]")
    duration: float = _spec(60.0, lo=0.0, lo_open=True, hi=600.0, doc="simulated time of a paddle trial [s]")
    amplitude_scale: float = _spec(1.0, lo=0.0, lo_open=True, hi=3.0,
                                   doc="the rhythm's amplitude relative to the demonstration's")
    frequency_scale: float = _spec(1.0, lo=0.0, lo_open=True, hi=3.0,
                                   doc="the rhythm's frequency relative to the demonstration's")
    startup: bool = _spec(True, doc="start with the discrete start-up primitive; false: the rhythm alone")
    demonstration: str = _spec("models/demos/paddle.npz",
                               doc="paddling demonstration, relative to the package root or absolute")


@dataclass(frozen=True)
class GolfConfig:
    """Mini-golf (scenario `golf`, docs/golf.md): the arm with a putter, a flat green with a hole, a golf ball; the
    putt's draws (ball, hole, start posture), the robot's beliefs about the green, and the generator."""

    mount_pos: tuple[float, float, float] = _spec(
        (-1.0, -4.05, 1.2), doc="where the arm hangs for this task [m]: 2.7 m behind the table's end, 0.3 m "
                                "beside the nominal ball, the green on the floor below")
    rest_posture: tuple[float, ...] = _spec(
        (-0.113, -0.881, 0.31, 1.72, -0.102, -0.838, -0.018),
        doc="joint posture the start postures are found from [rad]: the putter head 0.2 m behind the nominal "
            "ball, 5 cm up, its face along +x, the shaft 18 deg off vertical")
    shaft_length: float = _spec(0.55, lo=0.1, hi=1.2, doc="putter: from the wrist's centre along the last axis "
                                                          "to the head's centre [m]")
    shaft_mass: float = _spec(0.12, lo=0.0, lo_open=True, hi=1.0, doc="putter: shaft mass [kg]")
    head_size: tuple[float, float, float] = _spec(
        (0.10, 0.025, 0.03), lo=0.005, hi=0.3, doc="putter head: width across the face, depth along the face "
                                                   "normal, height [m]")
    head_mass: float = _spec(0.35, lo=0.05, hi=2.0, doc="putter head mass [kg] (a blade putter's: 0.33-0.37)")
    putter_cor: float = _spec(0.8, lo=0.0, hi=1.0, lo_open=True, hi_open=True,
                              doc="normal restitution, ball on putter face (plausible for an insert face)")
    putter_friction: float = _spec(0.2, lo=0.0, hi=2.0, doc="Coulomb friction, ball on putter face")
    ball_radius: float = _spec(0.02135, lo=0.01, hi=0.05, doc="golf ball radius [m] (42.7 mm ball)")
    ball_mass: float = _spec(0.0459, lo=0.01, hi=0.2, doc="golf ball mass [kg] (the rules' limit 45.93 g)")
    hole_diameter: float = _spec(0.108, lo=0.05, hi=0.5, doc="hole diameter [m] (the rules': 108 mm)")
    hole_depth: float = _spec(0.1, lo=0.05, hi=0.3, doc="hole depth below the green [m] (the rules': >= 101.6 mm)")
    green_deceleration: float = _spec(0.56, lo=0.1, hi=2.0,
                                      doc="world: a rolling ball's deceleration on the green [m/s^2] (stimpmeter "
                                          "3.0 m: 1.83^2 / (2 x 3.0); real greens 2.5-3.5 m, 0.48-0.67)")
    green_friction: float = _spec(0.3, lo=0.05, hi=1.0, doc="world: sliding friction, ball on green (the skid "
                                                            "after the impact)")
    green_cor: float = _spec(0.3, lo=0.0, hi=1.0, lo_open=True, hi_open=True,
                             doc="world: normal restitution, ball on green and in the hole")
    green_deceleration_error: float = _spec(0.08, lo=0.0, hi=0.5,
                                            doc="realistic world: the green's deceleration off its nominal value "
                                                "by up to this, per trial (relative)")
    deceleration_belief: float = _spec(0.56, lo=0.1, hi=2.0,
                                       doc="robot: the rolling deceleration it believes the green has [m/s^2]")
    friction_belief: float = _spec(0.3, lo=0.05, hi=1.0, doc="robot: the sliding friction it believes (skid)")
    cor_belief: float = _spec(0.8, lo=0.0, hi=1.0, lo_open=True, hi_open=True,
                              doc="robot: the putter face's restitution it believes")
    aim_past: float = _spec(0.35, lo=0.0, hi=2.0, doc="robot: the putt's pace, the ball to stop this far beyond the "
                                                      "hole's centre [m]")
    ball_position: tuple[float, float] = _spec((-1.0, -4.35), doc="the ball's nominal place on the green [m]")
    ball_spread: float = _spec(0.1, lo=0.0, hi=0.5, doc="trials place the ball within this of its nominal place "
                                                        "in x and y [m]")
    distance_range: tuple[float, float] = _spec((0.5, 3.0), lo=0.1, hi=10.0,
                                                doc="trials draw the ball-hole distance from this range [m]")
    direction: float = _spec(0.0, lo=-math.pi, hi=math.pi, doc="the putts' nominal heading from +x [rad]")
    direction_spread: float = _spec(0.35, lo=0.0, hi=1.0,
                                    doc="trials turn the heading by up to this either way [rad]")
    start_behind: tuple[float, float] = _spec((0.22, 0.36), lo=0.05, hi=1.0,
                                              doc="start postures: the head's centre this far behind the "
                                                  "ball's [m]")
    start_lateral: float = _spec(0.04, lo=0.0, hi=0.3, doc="start postures: the head up to this far to either "
                                                           "side of the putting line [m]")
    start_height: tuple[float, float] = _spec((0.0, 0.04), lo=0.0, hi=0.5,
                                              doc="start postures: the head's centre this far above the ball's [m]")
    start_yaw: float = _spec(0.15, lo=0.0, hi=1.0, doc="start postures: the face turned up to this off the "
                                                       "putting line [rad]")
    generator: str = _spec("seds", choices=("seds", "dmp"),
                           doc="the putting motion: the hitting dynamical system (seds) or the hitting DMP (dmp)")
    duration: float = _spec(12.0, lo=1.0, hi=60.0, doc="longest simulated time of a golf trial [s]")


@dataclass(frozen=True)
class StrategyConfig:
    """The planner and the movement stages (wam_tt.strategy)."""

    plane_y: float = _spec(-2.0, lo=-10.0, hi=0.0, doc="virtual hitting plane y = const in front of the robot [m]")
    target: tuple[float, float] = _spec((0.0, 0.685), doc="landing point on the opponent's half (x, y) [m]")
    landing_time: float = _spec(0.8, lo=0.2, hi=3.0, doc="flight time from racket to landing [s] (MPI: 0.8)")
    net_clearance: float = _spec(0.04, lo=0.0, hi=1.0, doc="margin of the ball above the net [m]")
    max_racket_speed: float = _spec(6.0, lo=0.0, lo_open=True, doc="fastest racket the planner asks for [m/s]")
    max_joint_speed: float = _spec(6.0, lo=0.0, lo_open=True,
                                   doc="fastest joint hitting velocity [rad/s]; the whole stroke stays under the "
                                       "MPI 10 rad/s")
    fallback_plane_offset: float = _spec(0.2, lo=0.0, hi=2.0,
                                         doc="when the ball cannot be hit on the plane, try this much nearer "
                                             "the table, then this much farther from it [m] (0: no fallback)")
    # measured (200 launcher balls, 200 real serves on their table, the chosen hitting point): 0.15 s left the
    # strike aimed at a prediction made before or right after the bounce (hitting-point error median 4.2 cm,
    # launcher 97.0 % returned); 0.05 s: 1.3 cm, launcher 99.0 % (all 198 playable balls)
    min_time_to_hit: float = _spec(0.05, lo=0.0, doc="no new plan closer than this to the hit [s]: the strike's goal "
                                                     "follows re-plans until then (MPI setup: 0.15)")
    max_prediction_std: float = _spec(0.03, lo=0.0, lo_open=True,
                                      doc="an existing plan is only replaced from predictions this certain [m]")
    replan_period: float = _spec(0.02, lo=0.0, hi=1.0,
                                 doc="re-plan from the filter at most this often [s] (0: every frame)")
    strike_time: float = _spec(0.6, lo=0.05, hi=2.0,
                               doc="duration of the hitting primitive [s]; a serve is seen about 0.6 s before the hit")
    swing_back_time: float = _spec(0.5, lo=0.05, hi=2.0,
                                   doc="nominal swing back [s]: how long before the strike the brain may start "
                                       "(and the hanging ball's wait)")
    return_time: float = _spec(1.0, lo=0.05, hi=5.0, doc="return to the rest posture [s] (MPI: 1 s)")
    goal_filter_time: float = _spec(0.04, lo=0.002, hi=1.0,
                                    doc="time constant with which the strike's goal follows a new plan [s]")
    min_strike_time: float = _spec(0.25, lo=0.01, hi=2.0,
                                   doc="a plan with less time than this to the hit is not struck [s]")
    follow_through_time: float = _spec(0.25, lo=0.05, hi=2.0,
                                       doc="follow through: the arm comes to rest this long after the hit [s]")
    freeze_before_hit: float = _spec(0.02, lo=0.0, hi=0.5,
                                     doc="no re-targeting of the strike this close to the hit [s]")
    strike_clearance: float = _spec(0.03, lo=0.0, hi=0.5,
                                    doc="a DMP strike whose blade would pass lower than this over the table's top "
                                        "on its way to the ball is lifted there by a via offset that is gone by "
                                        "the hit [m] (strategy.table_clearance; 0: never lifted)")
    max_start_speed: float = _spec(4.0, lo=0.0, lo_open=True,
                                   doc="fastest joint speed the swing back may hand over to the strike [rad/s]")
    min_swing_back_time: float = _spec(0.3, lo=0.0, hi=2.0,
                                       doc="with less time than this before the strike, strike at once from "
                                           "rest [s]: a faster swing back carried the wrist past its range")
    min_reaim_time: float = _spec(0.15, lo=0.0, hi=2.0,
                                  doc="the swing back is re-aimed at a new plan only this long before its end [s]")
    static_points: int = _spec(10, lo=1, hi=1000,
                               doc="hanging ball: triangulated points averaged before it is planned for")
    demonstration: str = _spec("models/demos/forehand.npz",
                               doc="strike demonstration, relative to the package root or absolute")
    primitive: str = _spec("", doc="learned strike primitive file (wam-tt learn), absolute or relative to the "
                                   "working directory; it plays alone, on the demonstration it was learned from "
                                   "(the library is set aside); empty: the library")
    library: tuple[str, ...] = _spec(LIBRARY, doc="demonstrations of the strike library, each imitated into its own "
                                             "hitting primitive (paths as for demonstration); empty: the "
                                             "demonstration alone")
    selection: str = _spec("nearest", choices=("nearest", "mixture"),
                           doc="which strikes of the library play a ball: the one whose demonstrated ball is "
                               "nearest the coming one, or the gating's mixture of all")
    generator: str = _spec("dmp", choices=("dmp", "seds"),
                           doc="what drives the strike: the acceleration-safe hitting DMP of Kober et al. 2010, or "
                               "the hitting dynamical system of Khansari-Zadeh & Billard 2011 (SEDS) in joint "
                               "space, learned from the same demonstrations (docs/seds.md)")
    gating: str = _spec("", doc="learned gating file (wam-tt learn --gating), absolute or relative to the "
                                "working directory; empty: the initial gating, a soft nearest choice")
    hitting: str = _spec("chosen", choices=("plane", "chosen"),
                         doc="where to hit: where the ball crosses the virtual hitting plane, or the point along "
                             "its flight that the hitting cost prefers")
    hitting_region: tuple[float, float] = _spec((-2.3, -0.6),
                                                doc="chosen hitting: candidate points where the ball crosses y "
                                                    "from the first to the second value [m]")
    hitting_step: float = _spec(0.1, lo=0.01, hi=1.0, doc="chosen hitting: spacing of the candidates along y [m]")
    min_hit_height: float = _spec(0.1, lo=0.0, hi=1.0,
                                  doc="chosen hitting: lowest ball centre above the table surface for a hit over "
                                      "the table [m] (the racket's rim must clear it)")
    max_swing_speed: float = _spec(10.0, lo=0.0, lo_open=True,
                                   doc="chosen hitting: peak joint speed of the swing back to a strike's start "
                                       "[rad/s] (MPI WAM: 10); a point that needs more is infeasible")
    max_swing_accel: float = _spec(200.0, lo=0.0, lo_open=True,
                                   doc="chosen hitting: peak joint acceleration of that swing back [rad/s^2] "
                                       "(MPI WAM: 200)")
    cost_time: float = _spec(1.0, lo=0.0, doc="hitting cost: weight of a short preparation (time to the hit "
                                                "under strike and swing back)")
    cost_range: float = _spec(1.0, lo=0.0, doc="hitting cost: weight of the joints' closeness to their range")
    cost_speed: float = _spec(1.0, lo=0.0, doc="hitting cost: weight of the joint hitting speed (of its limit)")
    cost_accel: float = _spec(1.0, lo=0.0, doc="hitting cost: weight of the swing back's acceleration and speed "
                                                 "(of max_swing_accel, max_swing_speed)")
    cost_torque: float = _spec(1.0, lo=0.0, doc="hitting cost: weight of the hitting torque (of the limits)")
    cost_racket: float = _spec(0.5, lo=0.0, doc="hitting cost: weight of the racket speed (of its limit)")
    cost_bounce: float = _spec(1.0, lo=0.0, doc="hitting cost: weight of a hit too soon after the bounce to be "
                                                  "corrected for it")
    correction_time: float = _spec(0.2, lo=0.0, lo_open=True, hi=2.0,
                                   doc="hitting cost: time after the bounce that a hit needs for the prediction "
                                       "and the stroke to correct for the bounce [s]")
    cost_fallback: float = _spec(0.5, lo=0.0, doc="hitting cost: added for a fallback shot (longer flight, "
                                                    "centre target)")
    cost_table: float = _spec(1.0, lo=0.0, doc="hitting cost: weight of a strike whose racket would dip toward or "
                                                 "into the table's top on its way to the ball (1 at 4 cm into it)")


@dataclass(frozen=True)
class PerturbationConfig:
    """A disturbance the world puts on the arm once per trial, unannounced (world/perturbation.py): the brain
    knows nothing of it."""

    kind: str = _spec("none", choices=("none", "pulse", "stall"),
                      doc="none; pulse: an extra torque on the shoulder joint; stall: the motors' commands are "
                          "replaced for a while (see stall_torque)")
    joint: int = _spec(1, lo=1, hi=2, doc="pulse: the shoulder joint it acts on (1: J1, the base yaw, the forehand's "
                                          "main swing; 2: J2, the shoulder pitch)")
    magnitude: float = _spec(-15.0, lo=-100.0, hi=100.0,
                             doc="pulse: torque added to the joint [N m] (signed, along the joint axis; negative "
                                 "opposes the forehand, which swings J1 positive)")
    duration: float = _spec(0.05, lo=0.0, lo_open=True, hi=1.0, doc="how long the pulse or the stall lasts [s]")
    stall_torque: str = _spec("zero", choices=("zero", "hold"),
                              doc="stall: the motors give zero torque (the amplifiers drop out), or hold the last "
                                  "command they received (the control loop misses its deadlines)")
    trigger: str = _spec("bounce", choices=("bounce", "joint_speed"),
                         doc="when it fires: trigger_delay after the incoming ball's bounce on the robot's half "
                             "(the last part of every stroke, whatever the strike and the ball), or at the first "
                             "physics step at which trigger_joint's true speed exceeds trigger_speed")
    trigger_delay: float = _spec(0.0, lo=0.0, hi=1.0, doc="bounce trigger: time after the bounce [s]")
    trigger_joint: int = _spec(1, lo=1, hi=7, doc="joint_speed trigger: the joint (1-7)")
    trigger_speed: float = _spec(2.0, lo=0.0, lo_open=True, hi=20.0,
                                 doc="joint_speed trigger: the joint's true speed [rad/s]")


@dataclass(frozen=True)
class CupConfig:
    """Ball-in-a-Cup (scenario `cup`, docs/cup.md): the toy on the wrist, its string and ball, the motion's
    start, the reward, and how the realistic world varies the toy from trial to trial."""

    inner_radius: float = _spec(0.045, lo=0.01, hi=0.15, doc="cup: inner radius [m] (the toy's: 4-5 cm)")
    depth: float = _spec(0.075, lo=0.01, hi=0.3, doc="cup: inner depth [m] (the toy's: 7-8 cm)")
    wall_thickness: float = _spec(0.004, lo=0.001, hi=0.02,
                                  doc="cup: wall and bottom thickness [m]; no tunnelling below (ball radius + "
                                      "wall / 2) / timestep")
    mass: float = _spec(0.06, lo=0.0, lo_open=True, hi=1.0, doc="cup: mass [kg]")
    offset: float = _spec(0.06, lo=0.0, hi=0.5, doc="cup: its bottom from the wrist centre along the last axis [m]")
    tilt: float = _spec(math.pi / 2, lo=-math.pi, hi=math.pi,
                        doc="cup: its axis turned from the last axis about the wrist's x axis [rad]")
    cor: float = _spec(0.4, lo=0.0, hi=1.0, lo_open=True, hi_open=True, doc="normal restitution, ball on cup")
    friction: float = _spec(0.3, lo=0.0, hi=2.0, doc="Coulomb friction, ball on cup")
    string_length: float = _spec(0.40, lo=0.1, hi=1.0, doc="string: from its knot under the cup to the ball's "
                                                            "centre [m]")
    ball_radius: float = _spec(0.018, lo=0.005, hi=0.05, doc="ball radius [m] (a 36 mm wooden ball)")
    ball_mass: float = _spec(0.017, lo=0.001, hi=0.2, doc="ball mass [kg] (beech, 0.7 g/cm^3)")
    rest_posture: tuple[float, ...] = _spec(
        (0.914, -0.813, -1.044, 1.369, 0.94, -1.271, -0.545),
        doc="joint posture the motion starts and ends in [rad]: the cup upright 0.52 m in front of the base, "
            "the wrist well away from its singularity (J6 = 0)")
    mount_pos: tuple[float, float, float] = _spec(
        (0.0, -2.52, 1.67), doc="where the arm hangs for this task [m] (robot.mount_pos is the table-tennis "
                                "robot's, at the table): the swing needs room, so 1.15 m behind the table's end")
    duration: float = _spec(3.0, lo=0.5, hi=20.0, doc="simulated time of a cup trial [s]")
    reward_alpha: float = _spec(1000.0, lo=0.0, lo_open=True,
                                doc="reward exp(-alpha d^2) of the horizontal ball-cup distance d [m] when the "
                                    "ball passes the rim going down [1/m^2]: 0.5 at 2.6 cm, the ball's margin "
                                    "in the cup (docs/cup.md: 100 and 400 learned no catch, 2000 neither)")
    demonstration: str = _spec("models/demos/cup.npz",
                               doc="the teacher's joint trajectory, relative to the package root or absolute")
    policy: str = _spec("", doc="learned policy file (wam-tt learn --task cup), absolute or relative to the "
                                "working directory; empty: the one imitated from the demonstration")
    string_length_error: float = _spec(0.01, lo=0.0, hi=0.05,
                                       doc="realistic world: the true string off its length by up to [m], per trial")
    sway: float = _spec(0.005, lo=0.0, hi=0.1,
                        doc="realistic world: the ball starts swaying with an amplitude of up to this [m], any "
                            "horizontal direction, per trial (a ball set to hang still sways by millimetres)")


@dataclass(frozen=True)
class TrialConfig:
    duration: float = _spec(3.0, lo=0.0, lo_open=True, hi=60.0, doc="simulated time of a trial [s]")


# Default rig: two stereo pairs hung from the ceiling beside the table, as in the MPI lab (RTblob, four
# Prosilica GE640C at 200 Hz). The robot-side pair aims at the robot's half and the hitting area, the far pair at
# the opponent's half; wide lenses (f = 400 px, 77° across) let every camera see the whole flight, so nearly
# every frame has four views (scripts/bench_perception.py).
_DEFAULT_CAMERAS = (
    (-2.0, -1.0, 3.0, 0.0, -0.8, 0.8),
    (2.0, -1.0, 3.0, 0.0, -0.8, 0.8),
    (-2.0, 1.0, 3.0, 0.0, 0.4, 0.8),
    (2.0, 1.0, 3.0, 0.0, 0.4, 0.8),
)


@dataclass(frozen=True)
class PerceptionConfig:
    """The four-camera rig and the ball filter (wam_tt.perception, docs/perception.md)."""

    cameras: tuple[tuple[float, float, float, float, float, float], ...] = _spec(
        _DEFAULT_CAMERAS, doc="one (x, y, z, look-at x, y, z) per camera, world frame [m]; image up is world +z")
    rate: float = _spec(200.0, lo=1.0, hi=2000.0, doc="frame rate of the synchronised cameras [Hz]")
    latency: float = _spec(0.010, lo=0.0, hi=0.5, doc="capture to delivery of a frame's detections [s]")
    latency_jitter: float = _spec(0.002, lo=0.0, hi=0.5, doc="extra delay, uniform in [0, jitter] [s]")
    width: int = _spec(640, lo=16, hi=8192, doc="image width [px]")
    height: int = _spec(480, lo=16, hi=8192, doc="image height [px]")
    focal_length: float = _spec(400.0, lo=1.0, lo_open=True, doc="pinhole focal length [px], at width x height")
    pixel_noise: float = _spec(0.5, lo=0.0, doc="std of the detected ball centre, per image axis [px]")
    # wide lenses have k1 of 1e-2 to 1e-1; 0.05 moves a point at the image corner by 5 % of its radius (20 px)
    distortion: float = _spec(0.05, lo=-0.5, hi=0.5,
                              doc="radial lens distortion k1 as calibrated (normalised image coordinates); "
                                  "the brain undistorts with it")
    dropout_rate: float = _spec(0.01, lo=0.0, hi=1.0, doc="probability a camera misses the ball in a frame")
    outlier_rate: float = _spec(0.01, lo=0.0, hi=1.0,
                                doc="probability a camera reports a false blob (uniform in the image) instead")
    rendered: bool = _spec(False, doc="find the ball in MuJoCo-rendered images (slow; MUJOCO_GL=egl)")
    render_width: int = _spec(160, lo=16, hi=OFFSCREEN_WIDTH,
                              doc="rendered-mode image width [px] (focal length scales)")
    render_height: int = _spec(120, lo=16, hi=OFFSCREEN_HEIGHT, doc="rendered-mode image height [px]")
    reprojection_threshold: float = _spec(3.0, lo=0.0, lo_open=True,
                                          doc="robust triangulation: inlier reprojection error [px]")
    process_noise: float = _spec(0.2, lo=0.0, doc="filter: white acceleration noise density [m/s^2/sqrt(Hz)]")
    bounce_velocity_noise: float = _spec(0.15, lo=0.0, doc="filter: velocity std added at a table bounce [m/s]")
    bounce_spin_noise: float = _spec(15.0, lo=0.0, doc="filter: spin std added at a table bounce [rad/s]")
    spin_prior: float = _spec(30.0, lo=0.0, doc="filter: initial spin std per axis [rad/s]; 0 ignores spin")
    learn_bounce: bool = _spec(True, doc="filter: estimate the table's friction from each tracked table bounce "
                                         "and predict the later bounces of the trial with it")
    gate: float = _spec(16.3, lo=0.0, lo_open=True,
                        doc="filter: Mahalanobis^2 gate on the 3D innovation (chi2, 3 dof, 99.9 %)")
    init_points: int = _spec(5, lo=3, hi=100, doc="filter: points fitted to start a track")
    reinit_gap: float = _spec(0.2, lo=0.0, lo_open=True, doc="filter: a gap this long starts a new track [s]")
    max_rejects: int = _spec(6, lo=1, hi=1000,
                             doc="filter: consecutive gated points that start a new track (a new ball)")


#: the error sources of the realistic world (docs/realism.md), each with its own switch in `realism.sources`
REALISM_SOURCES = (
    "ball", "table", "racket",                                    # per trial: physics off the brain's model
    "camera_pose", "intrinsics", "distortion",                    # per installation: calibration errors
    "timing", "sync", "misses", "false_blob", "blur",             # the cameras' timing and detection faults
    "joint_friction", "inertia", "racket_inertia",                # per installation: the arm off its model
    "encoders", "delay", "torque_constant",                       # sensing and actuation
)
PROFILES = ("ideal", "realistic")

# Joint resolution of the WAM's encoders: 4096 counts per motor revolution through the cable transmissions
# (Barrett WAM manual: 42, 28.25, 28.25, 18, 9.7, 9.7, 14.93), 2 pi / (4096 ratio) [rad].
_WAM_ENCODER_RESOLUTION = tuple(2.0 * math.pi / (4096 * ratio)
                                for ratio in (42.0, 28.25, 28.25, 18.0, 9.7, 9.7, 14.93))


@dataclass(frozen=True)
class RealismConfig:
    """How the world's truth differs from the robot's belief (docs/realism.md).

    The other sections are the setup as the robot knows it: its ball, table and racket model, its camera
    calibration, its arm model. The `ideal` world is exactly that. The `realistic` world draws its truth around
    it from the ranges below, the physics per trial (from the trial seed) and the calibration and the arm per
    installation (from `installation`), each source in `sources` on its own random stream, so that switching
    one source off changes no other source's draws. A range [lo, hi] is drawn uniformly; an error e is drawn
    uniformly in [-e, e] unless it says otherwise.
    """

    profile: str = _spec("realistic", choices=PROFILES,
                         doc="ideal: the world is what the robot believes; realistic: the world draws its truth "
                             "from the ranges below")
    sources: tuple[str, ...] = _spec(REALISM_SOURCES,
                                     doc="the error sources the realistic world applies (one switch each)")
    installation: int = _spec(0, lo=0, doc="seed of the robot installation: calibration errors, lenses, the arm")
    # ball, table, racket: per trial
    drag_k: tuple[float, float] = _spec((0.12, 0.14), lo=0.0, hi=1.0, doc="ball: true drag k range [1/m]")
    magnus: tuple[float, float] = _spec((0.004, 0.008), lo=0.0, hi=0.05, doc="ball: true Magnus C_M range")
    ball_mass_error: float = _spec(5e-5, lo=0.0, hi=5e-4, doc="ball: true mass off by up to [kg] (ITTF)")
    ball_radius_error: float = _spec(1e-4, lo=0.0, hi=1e-3, doc="ball: true radius off by up to [m] (ITTF)")
    table_cor: tuple[float, float] = _spec((0.875, 0.913), lo=0.0, hi=1.0, lo_open=True, hi_open=True,
                                           doc="table: true normal restitution range (ITTF: 30 cm drop to 23-25 cm)")
    table_friction: tuple[float, float] = _spec((0.1, 0.3), lo=0.0, hi=2.0, doc="table: true friction range")
    racket_cor: tuple[float, float] = _spec((0.74, 0.82), lo=0.0, hi=1.0, lo_open=True, hi_open=True,
                                            doc="racket: true normal restitution range (rubber and blade vary)")
    # cameras: per installation
    camera_position_error: tuple[float, float] = _spec((0.001, 0.003), lo=0.0, hi=0.1,
                                                       doc="camera_pose: true position off the calibration by "
                                                           "this much, any direction [m]")
    camera_rotation_error: tuple[float, float] = _spec((0.02, 0.1), lo=0.0, hi=5.0,
                                                       doc="camera_pose: true orientation off by this angle, "
                                                           "any axis [deg]")
    focal_error: float = _spec(0.002, lo=0.0, hi=0.1, doc="intrinsics: true focal length off by up to (relative)")
    principal_point_error: float = _spec(1.0, lo=0.0, hi=50.0,
                                         doc="intrinsics: true principal point off by up to, per axis [px]")
    distortion_error: float = _spec(0.1, lo=0.0, hi=1.0,
                                    doc="distortion: true lens k1 off the calibrated perception.distortion by up "
                                        "to (relative)")
    timestamp_jitter: tuple[float, float] = _spec((1e-4, 5e-4), lo=0.0, hi=0.01,
                                                  doc="timing: std of each frame's time stamp error, range [s]")
    clock_offset: float = _spec(0.001, lo=0.0, hi=0.05,
                                doc="timing: the cameras' clock (the brain's latency model) off by up to [s]")
    sync_offset: tuple[float, float] = _spec((1e-4, 1e-3), lo=0.0, hi=0.05,
                                             doc="sync: each camera exposes this much early or late, range [s]")
    miss_rate: tuple[float, float] = _spec((0.01, 0.03), lo=0.0, hi=0.9,
                                           doc="misses: frames a camera misses in bursts, range of the mean rate")
    miss_burst: tuple[float, float] = _spec((2.0, 5.0), lo=1.0, hi=100.0,
                                            doc="misses: mean burst length range [frames] (Gilbert-Elliott chain)")
    false_blob_rate: float = _spec(0.3, lo=0.0, hi=1.0,
                                   doc="false_blob: fraction of trials with a persistent false blob in one camera")
    false_blob_win: float = _spec(0.5, lo=0.0, hi=1.0,
                                  doc="false_blob: chance the detector picks the blob over a visible ball")
    exposure: float = _spec(0.002, lo=0.0, hi=0.005,
                            doc="blur: exposure time [s]; the blob centre moves along the streak by up to half "
                                "its length")
    # the arm: per installation
    proximal_joints: int = _spec(4, lo=0, hi=64, doc="joint_friction: how many joints from the base take "
                                                      "coulomb_proximal, the rest coulomb_distal (WAM: J1-J4)")
    coulomb_proximal: tuple[float, float] = _spec((0.5, 2.0), lo=0.0, hi=20.0,
                                                  doc="joint_friction: Coulomb friction range on the proximal "
                                                      "joints [N m]")
    coulomb_distal: tuple[float, float] = _spec((0.05, 0.3), lo=0.0, hi=5.0,
                                                doc="joint_friction: Coulomb friction range on the distal joints "
                                                    "[N m]")
    viscous_error: float = _spec(0.3, lo=0.0, hi=0.9,
                                 doc="joint_friction: true viscous friction off the modelled one by up to (relative)")
    inertial_error: tuple[float, float] = _spec((0.05, 0.1), lo=0.0, hi=0.5,
                                                doc="inertia: each link's mass and inertia off by this much, "
                                                    "either sign (relative)")
    racket_mass_error: float = _spec(0.1, lo=0.0, hi=0.5, doc="racket_inertia: true mass off by up to (relative)")
    racket_centre_error: float = _spec(0.005, lo=0.0, hi=0.05,
                                       doc="racket_inertia: true centre of mass off by up to, per axis [m]")
    encoder_resolution: tuple[float, ...] = _spec(_WAM_ENCODER_RESOLUTION, lo=0.0, lo_open=True, hi=0.1,
                                                  doc="encoders: joint angle quantum per joint [rad]; the brain "
                                                      "gets no velocity")
    actuation_delay: int = _spec(1, lo=0, hi=10, doc="delay: control periods from command to torque")
    torque_constant_error: float = _spec(0.05, lo=0.0, hi=0.5,
                                         doc="torque_constant: each motor's torque off the command by up to "
                                             "(relative)")

    def applies(self, source: str) -> bool:
        """Whether the world applies error source `source`."""
        return self.profile == "realistic" and source in self.sources


@dataclass(frozen=True)
class Config:
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    ball: BallConfig = field(default_factory=BallConfig)
    table: TableConfig = field(default_factory=TableConfig)
    racket: RacketConfig = field(default_factory=RacketConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    launcher: LauncherConfig = field(default_factory=LauncherConfig)
    hanging: HangingConfig = field(default_factory=HangingConfig)
    paddle: PaddleConfig = field(default_factory=PaddleConfig)
    trial: TrialConfig = field(default_factory=TrialConfig)
    strategy: StrategyConfig = field(default_factory=StrategyConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    realism: RealismConfig = field(default_factory=RealismConfig)
    cup: CupConfig = field(default_factory=CupConfig)
    golf: GolfConfig = field(default_factory=GolfConfig)
    perturbation: PerturbationConfig = field(default_factory=PerturbationConfig)

    def replace(self, **sections: Any) -> Config:
        return dataclasses.replace(self, **sections)


# ----------------------------------------------------------------------------------------------- building

def _coerce(key: str, hint: Any, value: Any) -> Any:
    """Check `value` against the field's type and return it in canonical form (tuples, floats)."""
    origin = get_origin(hint)
    if origin is tuple:
        args = get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key}: expected a list of numbers, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            elem, n = args[0], None
        else:
            elem, n = args[0], len(args)
        if n is not None and len(value) != n:
            raise ConfigError(f"{key}: expected {n} numbers, got {len(value)}")
        return tuple(_coerce(f"{key}[{i}]", elem, v) for i, v in enumerate(value))
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{key}: expected a finite number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    raise TypeError(f"unsupported config type {hint} for {key}")


def _check_range(key: str, meta: dict, value: Any) -> None:
    values = value if isinstance(value, tuple) else (value,)
    for v in values:
        if isinstance(v, (bool, str)):
            continue
        lo, hi = meta.get("lo"), meta.get("hi")
        if lo is not None and (v < lo or (meta.get("lo_open") and v == lo)):
            raise ConfigError(f"{key}: {v!r} is out of range (must be {'>' if meta.get('lo_open') else '>='} {lo})")
        if hi is not None and (v > hi or (meta.get("hi_open") and v == hi)):
            raise ConfigError(f"{key}: {v!r} is out of range (must be {'<' if meta.get('hi_open') else '<='} {hi})")
    choices = meta.get("choices")
    if choices is not None and value not in choices:
        raise ConfigError(f"{key}: {value!r} is not one of {', '.join(choices)}")


def _build(cls: type, data: dict, prefix: str) -> Any:
    hints = get_type_hints(cls)
    names = {f.name: f for f in dataclasses.fields(cls)}
    for key in data:
        if key not in names:
            full = f"{prefix}{key}"
            raise ConfigError(f"unknown config key '{full}' (known in this section: {', '.join(names)})")
    kwargs = {}
    for name, f in names.items():
        full = f"{prefix}{name}"
        hint = hints[name]
        if dataclasses.is_dataclass(hint):
            sub = data.get(name, {})
            if not isinstance(sub, dict):
                raise ConfigError(f"{full}: expected a table of keys, got {sub!r}")
            kwargs[name] = _build(hint, sub, f"{full}.")
        elif name in data:
            value = _coerce(full, hint, data[name])
            _check_range(full, f.metadata, value)
            kwargs[name] = value
    return cls(**kwargs)


def _check_cross_fields(cfg: Config) -> None:
    ratio = 1.0 / (cfg.robot.control_rate * cfg.physics.timestep)
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6:
        raise ConfigError(f"robot.control_rate: {cfg.robot.control_rate:g} Hz is not a whole divisor of the "
                          f"physics rate {1.0 / cfg.physics.timestep:g} Hz")
    # measured (straight table impacts at 1-8 m/s): the one-step recipe's COR is exact while k h^2 is small and
    # gains energy as it grows (0.8875 instead of 0.88 at k h^2 = 0.01, 1.38 at 1)
    stiffness_h2 = cfg.physics.contact_stiffness * cfg.physics.timestep**2
    if stiffness_h2 > 0.01:
        raise ConfigError(f"physics.contact_stiffness: {cfg.physics.contact_stiffness:g} at a "
                          f"{cfg.physics.timestep:g} s step gives stiffness x timestep^2 = {stiffness_h2:.3g} > 0.01, "
                          "where the one-step restitution recipe stops holding")
    ball_volume = 4.0 / 3.0 * math.pi * cfg.ball.radius**3
    if cfg.ball.mass <= cfg.physics.air_density * ball_volume:
        raise ConfigError(f"ball.mass: {cfg.ball.mass:g} kg is lighter than the air the {cfg.ball.radius:g} m ball "
                          "displaces (it would float)")
    _check_scene_geometry(cfg)
    _check_launcher(cfg)
    _check_hanging(cfg)
    _check_paddle(cfg)
    _check_arm(cfg)
    _check_strategy(cfg)
    _check_cup(cfg)
    _check_golf(cfg)
    _check_realism(cfg)


def _check_strategy(cfg: Config) -> None:
    s = cfg.strategy
    near, far = s.hitting_region
    if not near < far:
        raise ConfigError(f"strategy.hitting_region: {list(s.hitting_region)} must run from the robot's side "
                          "toward the net (first value smaller)")
    if s.generator == "seds" and s.primitive:
        raise ConfigError("strategy.primitive: a learned strike primitive replaces the DMP's shape, and "
                          "strategy.generator = \"seds\" strikes without a DMP")


def _check_realism(cfg: Config) -> None:
    r = cfg.realism
    for name in r.sources:
        if name not in REALISM_SOURCES:
            raise ConfigError(f"realism.sources: unknown error source '{name}' (known: {', '.join(REALISM_SOURCES)})")
    if len(set(r.sources)) != len(r.sources):
        raise ConfigError(f"realism.sources: a source is named twice in {list(r.sources)}")
    for f in dataclasses.fields(r):
        value = getattr(r, f.name)
        if get_type_hints(RealismConfig)[f.name] == tuple[float, float] and value[0] > value[1]:
            raise ConfigError(f"realism.{f.name}: the range {list(value)} runs backwards (lower bound first)")
    # a barrel lens (k1 < 0) folds the image over where d(r (1 + k1 r^2))/dr = 1 + 3 k1 r^2 turns negative: no
    # undistortion can invert it there, so the calibrated lens and the truest one drawn must stay monotonic up to
    # the image corner
    p = cfg.perception
    corner2 = ((p.width / 2) ** 2 + (p.height / 2) ** 2) / p.focal_length**2
    worst = p.distortion * (1.0 + r.distortion_error)
    if min(p.distortion, worst) < 0 and 1.0 + 3.0 * min(p.distortion, worst) * corner2 <= 0:
        raise ConfigError(f"perception.distortion: k1 = {p.distortion:g} (up to {worst:g} with "
                          f"realism.distortion_error) folds the image over before its corner; k1 must stay above "
                          f"{-1.0 / (3.0 * corner2):.3g}")
    # a Gilbert-Elliott chain that leaves its bad state after 1/L frames on average is bad at most L / (1 + L) of
    # the time
    most = r.miss_burst[0] / (1.0 + r.miss_burst[0])
    if r.miss_rate[1] > most:
        raise ConfigError(f"realism.miss_rate: a mean rate of {r.miss_rate[1]:g} cannot come in bursts as short as "
                          f"{r.miss_burst[0]:g} frames (realism.miss_burst); at most {most:.3g}")
    n = len(arm_joints(cfg.robot.model))
    if len(r.encoder_resolution) != n:
        raise ConfigError(f"realism.encoder_resolution: one value per joint of the {cfg.robot.model} arm "
                          f"({n}), got {len(r.encoder_resolution)}")


def _check_scene_geometry(cfg: Config) -> None:
    if cfg.table.height <= TABLE_TOP_THICKNESS:
        raise ConfigError(f"table.height: {cfg.table.height:g} m leaves no room for the legs under the "
                          f"{TABLE_TOP_THICKNESS:g} m table top (must be > {TABLE_TOP_THICKNESS:g})")


def solids(cfg: Config) -> list[tuple[str, tuple[float, float, float], tuple[float, float, float]]]:
    """The fixed solids no ball can start inside, as world/scene.py builds them: (name, centre, half sizes) of
    axis-aligned boxes, the table top and the net (as a sheet: its 2 mm are left out). The floor is z = 0."""
    t = cfg.table
    return [("table top", (0.0, 0.0, t.height - TABLE_TOP_THICKNESS / 2),
             (t.width / 2, t.length / 2, TABLE_TOP_THICKNESS / 2)),
            ("net", (0.0, 0.0, t.height + t.net_height / 2), (t.width / 2 + t.net_overhang, 0.0, t.net_height / 2))]


def _solid_in_box(cfg: Config, lo: tuple[float, ...], hi: tuple[float, ...]) -> str | None:
    """The first solid a ball centred anywhere in the box [lo, hi] could overlap (None if none)."""
    r = cfg.ball.radius
    for name, centre, half in solids(cfg):
        if all(a - r < c + h and b + r > c - h for a, b, c, h in zip(lo, hi, centre, half)):
            return name
    return None


def _check_launcher(cfg: Config) -> None:
    launcher = cfg.launcher
    for lo_key, hi_key in (("position_min", "position_max"), ("velocity_min", "velocity_max"),
                           ("spin_min", "spin_max"), ("rally_start_min", "rally_start_max"),
                           ("rally_bounce_min", "rally_bounce_max")):
        lo, hi = getattr(launcher, lo_key), getattr(launcher, hi_key)
        if any(a > b for a, b in zip(lo, hi)):
            raise ConfigError(f"launcher.{lo_key}: must not exceed launcher.{hi_key} in any component")
    _check_start_box(cfg, "position_min", "position_max")
    for lo_key, hi_key, bound, unit in (("velocity_min", "velocity_max", MAX_BALL_SPEED, "m/s"),
                                        ("spin_min", "spin_max", MAX_BALL_SPIN, "rad/s")):
        lo, hi = getattr(launcher, lo_key), getattr(launcher, hi_key)
        # the fastest corner of the box
        fastest = math.sqrt(sum(max(a * a, b * b) for a, b in zip(lo, hi)))
        if fastest > bound:
            raise ConfigError(f"launcher.{lo_key}, launcher.{hi_key}: balls up to {fastest:g} {unit}, more than any "
                              f"real ball (at most {bound:g} {unit})")
    _check_rally(cfg)


def _check_start_box(cfg: Config, lo_key: str, hi_key: str) -> None:
    """Balls start above the gun's lowest barrel and clear of the table and the net."""
    lo, hi = getattr(cfg.launcher, lo_key), getattr(cfg.launcher, hi_key)
    if lo[2] <= LAUNCHER_MIN_HEIGHT:
        raise ConfigError(f"launcher.{lo_key}: z = {lo[2]:g} m is too low: the ball gun stands on the floor and "
                          f"shoots from at least {LAUNCHER_MIN_HEIGHT:g} m up")
    solid = _solid_in_box(cfg, lo, hi)
    if solid:
        raise ConfigError(f"launcher.{lo_key}, launcher.{hi_key}: balls would start inside the {solid}")


def _check_rally(cfg: Config) -> None:
    """The rally mode's statistics and boxes (their order is checked with the other ranges): percentiles above
    medians; in rally mode a start box on the opponent's side of the net clear of the solids, a first-bounce box
    on the robot's half."""
    launcher, t = cfg.launcher, cfg.table
    for what in ("speed", "spin"):
        median, p95 = getattr(launcher, f"rally_{what}_median"), getattr(launcher, f"rally_{what}_p95")
        if p95 <= median:
            raise ConfigError(f"launcher.rally_{what}_p95: {p95:g} must exceed launcher.rally_{what}_median "
                              f"({median:g})")
    if launcher.mode != "rally":
        return   # the boxes are only placed in the scene when they are used
    if launcher.rally_start_min[1] <= 0.0:
        raise ConfigError(f"launcher.rally_start_min: y = {launcher.rally_start_min[1]:g} m is not on the opponent's "
                          "side of the net (must be > 0)")
    _check_start_box(cfg, "rally_start_min", "rally_start_max")
    (x_lo, y_lo), (x_hi, y_hi) = launcher.rally_bounce_min, launcher.rally_bounce_max
    if x_lo < -t.width / 2 or x_hi > t.width / 2 or y_lo < -t.length / 2 or y_hi > 0.0:
        raise ConfigError(f"launcher.rally_bounce_min, launcher.rally_bounce_max: the first-bounce box must lie on "
                          f"the robot's half of the table (|x| <= {t.width / 2:g} m, {-t.length / 2:g} <= y <= 0 m)")


def _check_hanging(cfg: Config) -> None:
    """The trial seeds move the ball up and down by up to `disc_radius`: the string must stay a string and the
    lowest ball above the floor."""
    h = cfg.hanging
    if h.string_length - h.disc_radius < 0.05:
        raise ConfigError(f"hanging.disc_radius: {h.disc_radius:g} m would shorten the {h.string_length:g} m string "
                          "to less than 0.05 m")
    if h.anchor[2] - (h.string_length + h.disc_radius) <= cfg.ball.radius + 0.02:
        raise ConfigError("hanging.string_length: the hanging ball would be below the floor")
    # the ball hangs anywhere on the disc (x, z) around its nominal place; its bounding square must stay clear
    x, y, z = h.anchor[0], h.anchor[1], h.anchor[2] - h.string_length
    solid = _solid_in_box(cfg, (x - h.disc_radius, y, z - h.disc_radius), (x + h.disc_radius, y, z + h.disc_radius))
    if solid:
        raise ConfigError(f"hanging.anchor: the hanging ball would be inside the {solid}")


def _check_paddle(cfg: Config) -> None:
    """The ball rests on the racket with the string slack, inside the blade, and bounces where nothing stands."""
    p, racket, radius = cfg.paddle, cfg.racket, cfg.ball.radius
    resting = racket.thickness / 2 + radius
    if p.rest_length <= resting:
        raise ConfigError(f"paddle.rest_length: {p.rest_length:g} m is no longer than the {resting:g} m from the "
                          "racket centre to the resting ball's: the string would be taut at rest")
    if p.start_offset > racket.radius - radius:
        raise ConfigError(f"paddle.start_offset: {p.start_offset:g} m would rest the ball off the "
                          f"{racket.radius:g} m blade")
    x, y, z = p.racket_position
    reach = p.rest_length + 0.1
    solid = _solid_in_box(cfg, (x - racket.radius, y - racket.radius, z - 0.05),
                          (x + racket.radius, y + racket.radius, z + reach))
    if solid:
        raise ConfigError(f"paddle.racket_position: the ball would bounce inside the {solid}")
    # a ball that falls off the blade hangs on the string, stretched by its weight
    hanging = p.rest_length + cfg.ball.mass * cfg.physics.gravity / p.stiffness
    if z - hanging <= radius:
        raise ConfigError(f"paddle.racket_position: a ball hanging {hanging:.3g} m below the racket would be in "
                          "the floor")


@functools.lru_cache(maxsize=4)
def arm_joints(robot_model: str) -> tuple[tuple[str, float, float], ...]:
    """(name, lower, upper) of the arm's joints in chain order, from its MJCF (±inf where a joint has no range).

    Read through MuJoCo's compiler (which resolves angle units and default classes) by `assets`, the module that
    builds the arm for both the world and the brain; imported here, not at the top, because it loads MuJoCo.
    """
    from wam_tt import assets

    try:
        model = assets.arm_spec(robot_model).compile()
    except (OSError, ValueError) as exc:
        raise ConfigError(f"robot.model: the '{robot_model}' arm cannot be loaded: {exc}") from None
    joints = [model.joint(name) for name in assets.joint_names(model, robot_model)]
    return tuple((j.name, float(j.range[0]), float(j.range[1])) if model.jnt_limited[j.id]
                 else (j.name, -math.inf, math.inf) for j in joints)


def _check_arm(cfg: Config) -> None:
    """One value per joint of the arm, and every joint-space posture inside the joint ranges."""
    robot = cfg.robot
    joints = arm_joints(robot.model)
    for key in ("rest_posture", "kp", "kd"):
        if len(getattr(robot, key)) != len(joints):
            raise ConfigError(f"robot.{key}: expected {len(joints)} values (one per joint of the '{robot.model}' "
                              f"arm), got {len(getattr(robot, key))}")
    _check_posture("robot.rest_posture", robot.rest_posture, joints)


def _check_posture(key: str, posture: tuple[float, ...], joints: tuple[tuple[str, float, float], ...]) -> None:
    """One angle per joint, each inside its joint's range."""
    if len(posture) != len(joints):
        raise ConfigError(f"{key}: expected {len(joints)} values (one per joint of the arm), got {len(posture)}")
    for i, (q, (name, lower, upper)) in enumerate(zip(posture, joints)):
        if not lower <= q <= upper:
            raise ConfigError(f"{key}[{i}]: {q:g} rad is outside the range of joint {name} [{lower:g}, {upper:g}]")


def _check_cup(cfg: Config) -> None:
    """The ball fits the cup, stays a ball after the realistic world's string change, and the start posture is
    one the arm can take."""
    c = cfg.cup
    if c.ball_radius >= c.inner_radius:
        raise ConfigError(f"cup.ball_radius: a {c.ball_radius:g} m ball does not fit a cup of inner radius "
                          f"{c.inner_radius:g} m")
    if c.string_length - c.string_length_error <= c.depth + c.ball_radius:
        raise ConfigError(f"cup.string_length: {c.string_length:g} m (less up to {c.string_length_error:g}) is too "
                          f"short for the ball to hang below a {c.depth:g} m deep cup")
    if c.ball_mass <= cfg.physics.air_density * 4.0 / 3.0 * math.pi * c.ball_radius**3:
        raise ConfigError(f"cup.ball_mass: {c.ball_mass:g} kg is lighter than the air the ball displaces")
    _check_posture("cup.rest_posture", c.rest_posture, arm_joints(cfg.robot.model))


def _check_golf(cfg: Config) -> None:
    """The ball fits the hole, the ranges run upwards, and the start posture is one the arm can take."""
    g = cfg.golf
    if 2 * g.ball_radius >= g.hole_diameter:
        raise ConfigError(f"golf.ball_radius: a {2 * g.ball_radius:g} m ball does not fit a {g.hole_diameter:g} m "
                          "hole")
    for key in ("distance_range", "start_behind", "start_height"):
        lo, hi = getattr(g, key)
        if lo > hi:
            raise ConfigError(f"golf.{key}: {lo:g} is above {hi:g} (the range runs from the first to the second)")
    if g.start_behind[0] <= g.head_size[1] / 2 + g.ball_radius:
        raise ConfigError(f"golf.start_behind: a head {g.start_behind[0]:g} m behind the ball's centre would touch it")
    if g.ball_mass <= cfg.physics.air_density * 4.0 / 3.0 * math.pi * g.ball_radius**3:
        raise ConfigError(f"golf.ball_mass: {g.ball_mass:g} kg is lighter than the air the ball displaces")
    _check_posture("golf.rest_posture", g.rest_posture, arm_joints(cfg.robot.model))


def _check_perception(cfg: Config) -> None:
    """At least two cameras, each a proper look-at pose that sees part of the table top.

    Pinhole projection is redone here in plain floats: config sits below camera_model and cannot import it.
    """
    p, t = cfg.perception, cfg.table
    if len(p.cameras) < 2:
        raise ConfigError(f"perception.cameras: at least 2 cameras are needed to triangulate, got {len(p.cameras)}")
    hw, hl, z = t.width / 2, t.length / 2, t.height
    table_points = [(sx * hw * f, sy * hl * f, z) for f in (0.0, 0.5, 1.0) for sx in (-1, 1) for sy in (-1, 1)]
    for i, cam in enumerate(p.cameras):
        key = f"perception.cameras[{i}]"
        pos, target = cam[:3], cam[3:]
        fwd = [b - a for a, b in zip(pos, target)]
        n = math.sqrt(sum(c * c for c in fwd))
        if n < 1e-6:
            raise ConfigError(f"{key}: the look-at point equals the camera position")
        fwd = [c / n for c in fwd]
        right = [fwd[1], -fwd[0], 0.0]  # fwd x up with up = +z
        nr = math.hypot(right[0], right[1])
        if nr < 1e-6:
            raise ConfigError(f"{key}: a camera looking straight up or down has no image up (world +z)")
        right = [c / nr for c in right]
        down = [fwd[1] * right[2] - fwd[2] * right[1], fwd[2] * right[0] - fwd[0] * right[2],
                fwd[0] * right[1] - fwd[1] * right[0]]
        sees = False
        for q in table_points:
            d = [a - b for a, b in zip(q, pos)]
            depth = sum(a * b for a, b in zip(d, fwd))
            if depth <= 0:
                continue
            u = p.focal_length * sum(a * b for a, b in zip(d, right)) / depth
            v = p.focal_length * sum(a * b for a, b in zip(d, down)) / depth
            if abs(u) <= p.width / 2 and abs(v) <= p.height / 2:
                sees = True
                break
        if not sees:
            raise ConfigError(f"{key}: the camera at {list(pos)} looking at {list(target)} does not see the table")


def from_dict(data: dict) -> Config:
    cfg = _build(Config, data, "")
    _check_cross_fields(cfg)
    _check_perception(cfg)
    return cfg


def to_dict(cfg: Any) -> dict:
    out = {}
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        out[f.name] = to_dict(value) if dataclasses.is_dataclass(value) else (
            list(value) if isinstance(value, tuple) else value)
    return out


def _parse_value(text: str) -> Any:
    """A --set value as TOML (numbers, booleans, lists, quoted strings); bare words are strings."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def override(key: str, value: Any) -> str:
    """The ``key=value`` override that sets `key` to `value` exactly (a string stays a string)."""
    return f"{key}={_toml_value(value)}"


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """Apply ``key=value`` strings (dotted keys) to a nested dict, returning a new dict."""
    import copy

    data = copy.deepcopy(data)
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected key=value")
        key, text = item.split("=", 1)
        key = key.strip()
        parts = key.split(".")
        if not all(parts):
            raise ConfigError(f"--set {item!r}: malformed key")
        node = data
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"unknown config key '{key}'")
        node[parts[-1]] = _parse_value(text.strip())
    return data


def _read_file(path: str | Path) -> dict:
    path = Path(path)
    if not path.exists():   # not a file here: a configuration shipped with the package, by name (`serves`)
        path = packaged_config(str(path)) or path
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"config file '{path}' does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"config file '{path}' cannot be read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file '{path}' is not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"config file '{path}' nests its values too deeply to be a configuration") from None


def load(path: str | Path | Sequence[str | Path] | None = None, overrides: list[str] | None = None) -> Config:
    """The configuration from TOML files (or the defaults) with ``key=value`` overrides applied.

    `path` is a file, or the name of a configuration shipped in the package (`serves`, `fast_topspin.toml`)
    when no such file exists; or a sequence of them, each later file overriding the keys it sets (a robot
    setup and a world: `[serves, real_table]`)."""
    paths = [] if path is None else [path] if isinstance(path, (str, Path)) else list(path)
    data: dict = {}
    for one in paths:
        for section, values in _read_file(one).items():
            if isinstance(values, dict) and isinstance(data.get(section), dict):
                data[section] = {**data[section], **values}
            else:
                data[section] = values
    return from_dict(apply_overrides(data, overrides or []))


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return str(value)


def to_toml(cfg: Config, with_docs: bool = False) -> str:
    """The resolved configuration as TOML; `load` of this text gives back an equal Config.

    With `with_docs` every key is preceded by its documentation as a comment (configs/default.toml).
    """
    docs = {key: doc for key, _, doc in describe()}
    lines = []
    for section, values in to_dict(cfg).items():
        lines.append(f"[{section}]")
        for key, v in values.items():
            if with_docs and docs.get(f"{section}.{key}"):
                lines.append(f"# {docs[f'{section}.{key}']}")
            lines.append(f"{key} = {_toml_value(v)}")
        lines.append("")
    return "\n".join(lines)


def describe() -> list[tuple[str, str, str]]:
    """(key, default, doc) of every key, for the README and `--help`."""
    rows = []
    for sec in dataclasses.fields(Config):
        cls = get_type_hints(Config)[sec.name]
        for f in dataclasses.fields(cls):
            default = f.default
            rows.append((f"{sec.name}.{f.name}", _toml_value(default), f.metadata.get("doc", "")))
    return rows

"""Where balls come from: a parametric ball gun, and replay of measured real ball states.

Both give a `BallState` in the world frame from a seed alone, so a trial is a pure function of (config, seed).

A ball state read from a file is refused when no real ball could have it (inside the floor, the table or the
net, faster or spinning faster than any real ball: `impossible`), and flagged when a real ball could have it but
no robot at this end could play it (`unplayable`), so that it is not counted as the robot's miss.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wam_tt import ballistics
from wam_tt.config import MAX_BALL_SPEED, MAX_BALL_SPIN, Config, LauncherConfig, solids

#: the keys of one record of the real-ball format (data/README.md)
BALL_STATE_KEYS = ("pos_x", "pos_y", "pos_z", "vel_x", "vel_y", "vel_z", "w_vel_x", "w_vel_y", "w_vel_z")


class BallStateError(ValueError):
    """A ball-state file that cannot be used, described in one line naming the file (and record)."""


@dataclass(frozen=True)
class BallState:
    """Ball position [m], velocity [m/s] and spin (angular velocity) [rad/s], world frame."""

    pos: np.ndarray
    vel: np.ndarray
    spin: np.ndarray

    def as_dict(self) -> dict:
        return {"pos": self.pos.tolist(), "vel": self.vel.tolist(), "spin": self.spin.tolist()}


def trial_rng(seed: int) -> np.random.Generator:
    """The launcher's random stream of one trial; separate from any other stream drawn from the same seed."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0x1A,)))


class Launcher:
    """The ball gun behind the far end, in the configured mode (`launcher.mode`).

    `box`: position, velocity and spin drawn uniformly from the configured boxes. The default ranges
    (config.LauncherConfig) mimic the MPI ball gun: balls that clear the net, bounce once on the robot's half and
    reach the hitting area in front of the robot.

    `rally`: balls like those a robot meets in a rally (`RallyGun`); it needs the world `world` the balls fly in.
    """

    def __init__(self, cfg: LauncherConfig, world: Config | None = None):
        self.cfg = cfg
        self._lo = np.array([cfg.position_min, cfg.velocity_min, cfg.spin_min])
        self._hi = np.array([cfg.position_max, cfg.velocity_max, cfg.spin_max])
        if cfg.mode == "rally":
            if world is None:
                raise ValueError("the rally launcher aims its balls in a world: pass the trial's config")
            self._rally: RallyGun | None = RallyGun(cfg, world)
        else:
            self._rally = None

    def sample(self, seed: int) -> BallState:
        rng = trial_rng(seed)
        if self._rally is not None:
            return self._rally.draw(rng)[0]
        u = rng.random((3, 3))
        pos, vel, spin = self._lo + u * (self._hi - self._lo)
        return BallState(pos=pos, vel=vel, spin=spin)


#: the standard normal's 95th percentile: a log-normal's sigma is log(p95 / median) / Z95
_Z95 = 1.6448536269514722
#: start and first-bounce points drawn for one speed and spin before they are given up as unplayable together
_GEOMETRY_TRIES = 50
#: the elevations of the coarse aim [rad]: flat drives to lobs
_ELEVATIONS = np.radians(np.arange(-30.0, 70.1, 5.0))
#: the longest flight to the first bounce the aim looks at [s]
_MAX_FLIGHT = 1.5
#: the aim's Newton iterations stop when the first bounce is this close to the drawn point [m]
_AIM_TOL = 1e-4
_AIM_MAX_ITER = 10
#: finite-difference step of the aim's Jacobian [rad]
_AIM_STEP = 1e-6


@dataclass(frozen=True)
class _Shot:
    """A rally ball's speed [m/s] and spin [rad/s] in its own frame: topspin about z x (heading), positive
    forward (backspin negative), and sidespin about z."""

    speed: float
    topspin: float
    sidespin: float

    def at(self, heading: float, elevation: float) -> tuple[np.ndarray, np.ndarray]:
        """Velocity and spin launched toward azimuth `heading` (0: -y, positive toward +x) at `elevation` [rad]."""
        c, sh, ch = math.cos(elevation), math.sin(heading), math.cos(heading)
        vel = self.speed * np.array([c * sh, -c * ch, math.sin(elevation)])
        # z x (sin h, -cos h, 0) = (cos h, sin h, 0): +x for a ball moving to -y
        return vel, np.array([self.topspin * ch, self.topspin * sh, self.sidespin])


class RallyGun:
    """Rally balls toward the robot, from the statistics of a real rally set (D'Ambrosio et al. 2025).

    Speed and spin are log-normal (median and 95th percentile configured), topspin with the configured share and
    backspin otherwise, the spin axis tilted uniformly toward sidespin up to `rally_spin_tilt`. The ball starts in
    `rally_start_*` at the far end and is aimed, with the world's own ball model (drag, Magnus, its table), so that
    it clears the net and bounces first at a point drawn uniformly in `rally_bounce_*`. A speed and spin keep their
    draw: when the start and bounce point cannot be joined at that speed (a slow ball cannot reach the far end of
    the robot's half; a fast one cannot drop just behind the net), both are drawn again, so the speed and spin
    statistics are the configured ones and the bounce points spread over what each speed can reach (thinner near
    the net and the end line than a uniform spread). Only a speed no pair fits in `_GEOMETRY_TRIES` draws is drawn
    again: measured from the default start box, three in four of the balls at 3 m/s (0.2 % of the default speeds lie
    below), none at 3.9 m/s."""

    def __init__(self, cfg: LauncherConfig, world: Config):
        self.cfg = cfg
        self.model = ballistics.from_config(world)
        t = world.table
        #: the lowest the ball's centre may pass over the net's top edge
        self.net_top = t.height + t.net_height + world.ball.radius
        self._speed_sigma = math.log(cfg.rally_speed_p95 / cfg.rally_speed_median) / _Z95
        self._spin_sigma = math.log(cfg.rally_spin_p95 / cfg.rally_spin_median) / _Z95

    def draw(self, rng: np.random.Generator) -> tuple[BallState, np.ndarray]:
        """One ball from `rng`, and the point (x, y) it was aimed to bounce on first."""
        c = self.cfg
        while True:
            speed = c.rally_speed_median * math.exp(self._speed_sigma * rng.standard_normal())
            spin = c.rally_spin_median * math.exp(self._spin_sigma * rng.standard_normal())
            sign = 1.0 if rng.random() < c.rally_topspin_share else -1.0
            tilt = math.radians(c.rally_spin_tilt) * rng.uniform(-1.0, 1.0)
            if speed > MAX_BALL_SPEED or spin > MAX_BALL_SPIN:
                continue   # the log-normal's far tail: no real ball
            shot = _Shot(speed, sign * spin * math.cos(tilt), sign * spin * math.sin(tilt))
            for _ in range(_GEOMETRY_TRIES):
                start = rng.uniform(c.rally_start_min, c.rally_start_max)
                target = rng.uniform(c.rally_bounce_min, c.rally_bounce_max)
                launch = self.aim(start, shot, target)
                if launch is not None:
                    return BallState(pos=start, vel=launch[0], spin=launch[1]), target

    def first_bounce(self, start, vel, omega) -> np.ndarray | None:
        """(x, y) of the first table bounce within the longest flight looked at, or None."""
        bounces = ballistics.propagate_state(start, vel, omega, _MAX_FLIGHT, self.model)[3]
        return bounces[0].position[:2] if bounces else None

    def aim(self, start: np.ndarray, shot: _Shot, target: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(velocity, spin) of `shot` from `start` whose first bounce is at `target` (x, y) after clearing the
        net, or None if there is none. A coarse scan of elevations toward the target brackets the flights that
        bounce at its distance; from each bracket, flattest (the drive) first, then the lob, Newton on heading and
        elevation puts the bounce on the target until one clears the net."""
        heading = math.atan2(target[0] - start[0], start[1] - target[1])
        # y of each elevation's first bounce: +inf short of the net (it bounced on the far half), -inf long (none);
        # scanned upward, each bracket refined as soon as it is found (most balls are drives: a few elevations)
        previous = None
        for elevation in _ELEVATIONS:
            bounce = self.first_bounce(start, *shot.at(heading, elevation))
            land_y = -math.inf if bounce is None else (math.inf if bounce[1] > 0.0 else float(bounce[1]))
            if previous is not None and (previous[1] > target[1]) != (land_y > target[1]):
                (e0, y0), y1 = previous, land_y
                finite = math.isfinite(y0) and math.isfinite(y1)
                if finite or math.isfinite(y0) or math.isfinite(y1):
                    f = (y0 - target[1]) / (y0 - y1) if finite else 0.5
                    launch = self._refine(start, shot, target, heading, e0 + f * (elevation - e0))
                    if launch is not None:
                        return launch
            previous = (elevation, land_y)
        return None

    def _refine(self, start: np.ndarray, shot: _Shot, target: np.ndarray, heading: float,
                elevation: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Newton on (heading, elevation) from a first guess, to a first bounce on `target` past the net."""
        x = np.array([heading, elevation])
        for _ in range(_AIM_MAX_ITER):
            launch = shot.at(*x)
            bounce = self.first_bounce(start, *launch)
            if bounce is None:
                return None
            miss = bounce - target
            if np.hypot(*miss) < _AIM_TOL:
                break
            jac = np.empty((2, 2))
            for j in range(2):
                dx = x.copy()
                dx[j] += _AIM_STEP
                moved = self.first_bounce(start, *shot.at(*dx))
                if moved is None:
                    return None
                jac[:, j] = (moved - bounce) / _AIM_STEP
            try:
                x = x - np.linalg.solve(jac, miss)
            except np.linalg.LinAlgError:
                return None
        else:
            return None
        return launch if bounce[1] < 0.0 and self._clears_net(start, *launch) else None

    def _clears_net(self, start: np.ndarray, vel: np.ndarray, omega: np.ndarray) -> bool:
        """Whether the ball passes a radius above the net's top edge while within a radius of the net's plane
        (where it could touch the edge): its centre that high where it enters and leaves that slab."""
        r = self.model.radius
        for plane_y in (r, -r):
            crossing = ballistics.plane_crossing(start, vel, omega, self.model, plane_y, max_time=_MAX_FLIGHT,
                                                 bounce=False)
            if crossing is None or crossing.position[2] < self.net_top:
                return False
        return True


def _record_to_state(record: dict, table_height: float, where: str) -> BallState:
    if not isinstance(record, dict):
        raise BallStateError(f"{where}: expected an object with keys {', '.join(BALL_STATE_KEYS)}")
    missing = [k for k in BALL_STATE_KEYS if k not in record]
    if missing:
        raise BallStateError(f"{where}: missing key(s) {', '.join(missing)}")
    values = []
    for key in BALL_STATE_KEYS:
        v = record[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise BallStateError(f"{where}: '{key}' must be a finite number, got {v!r}")
        values.append(float(v))
    p, v, w = np.array(values[:3]), np.array(values[3:6]), np.array(values[6:])
    # the data's origin is on the table surface; ours is on the floor under the table centre
    p[2] += table_height
    return BallState(pos=p, vel=v, spin=w)


#: a ball this close to touching (1 um) touches: a ball resting on the table is possible, whatever the rounding
_TOUCH = 1e-6


def _gap_to_box(p: np.ndarray, centre: np.ndarray, half: np.ndarray) -> float:
    """Distance from point `p` to an axis-aligned box (0 inside it)."""
    return float(np.linalg.norm(np.maximum(np.abs(p - centre) - half, 0.0)))


def impossible(state: BallState, cfg: Config) -> str | None:
    """Why no real ball could be in `state` in this world (None if one could).

    The ball may not overlap the floor, the table top or the net (`config.solids`, as the scene builds them), nor
    move or spin faster than any real ball (config.MAX_BALL_SPEED, MAX_BALL_SPIN: their margins are there).
    """
    r, t = cfg.ball.radius, cfg.table
    speed, spin = float(np.linalg.norm(state.vel)), float(np.linalg.norm(state.spin))
    if speed > MAX_BALL_SPEED:
        return f"speed {speed:.4g} m/s is faster than any real ball (at most {MAX_BALL_SPEED:g} m/s)"
    if spin > MAX_BALL_SPIN:
        return f"spin {spin:.4g} rad/s is faster than any real ball's (at most {MAX_BALL_SPIN:g} rad/s)"
    if state.pos[2] < r - _TOUCH:
        return (f"the ball is in the floor (pos_z = {state.pos[2] - t.height:.4g} m; in the data's frame the floor "
                f"is at {-t.height:g} m)")
    for name, centre, half in solids(cfg):
        if _gap_to_box(state.pos, np.array(centre), np.array(half)) < r - _TOUCH:
            return f"the ball overlaps the {name} (centre at {np.round(state.pos, 4).tolist()} m, world frame)"
    return None


def unplayable(state: BallState, cfg: Config) -> str | None:
    """Why a possible ball cannot be played from the robot's end (None if it can): it starts at or behind the
    plane the robot hits on (`strategy.plane_y`), or it does not travel toward the robot's end (-y). Such trials
    are not the robot's misses: the trial record flags them (`unplayable`) beside `long_ball` and `net_before_hit`,
    and the summary leaves them out of the playable balls."""
    if state.pos[1] <= cfg.strategy.plane_y:
        return f"starts behind the robot's hitting plane (y = {state.pos[1]:.4g} m <= {cfg.strategy.plane_y:g} m)"
    if state.vel[1] >= 0.0:
        return f"does not come toward the robot (vel_y = {state.vel[1]:.4g} m/s >= 0)"
    return None


def load_ball_states(path: str | Path, cfg: Config) -> list[BallState]:
    """Read the real-ball format of data/README.md (a JSON list of records) into world-frame states of the
    world `cfg`; a record no real ball could have is refused, naming its index."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise BallStateError(f"ball-state file '{path}' does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise BallStateError(f"ball-state file '{path}' cannot be read: {exc}") from None
    except json.JSONDecodeError as exc:
        raise BallStateError(f"ball-state file '{path}' is not valid JSON: {exc}") from None
    except RecursionError:
        raise BallStateError(f"ball-state file '{path}' nests its JSON too deeply to be ball states") from None
    if not isinstance(data, list) or not data:
        raise BallStateError(f"ball-state file '{path}': expected a non-empty JSON list of ball states")
    states = []
    for i, record in enumerate(data):
        where = f"ball-state file '{path}', record {i}"
        state = _record_to_state(record, cfg.table.height, where)
        reason = impossible(state, cfg)
        if reason:
            raise BallStateError(f"{where}: {reason}")
        states.append(state)
    return states


class Replay:
    """Replays measured ball states: trial seed s takes record s modulo the number of records."""

    def __init__(self, states: list[BallState]):
        if not states:
            raise BallStateError("no ball states to replay")
        self.states = states

    def sample(self, seed: int) -> BallState:
        return self.states[seed % len(self.states)]

"""The outcome of a trial, from ground truth (MuJoCo's contacts and ball state). Only the world sees this.

Rules (the ball travels toward the robot at -y, the robot returns it to +y):
- `missed`: no racket contact.
- `returned`: after the hit the ball crosses the net plane (y = 0) and its first table contact is on the
  opponent's half (y > 0; the hit is at y < 0, so such a contact implies the crossing). A ball that touches the
  net on the way and still lands there counts as returned.
- `net`: after the hit the ball touches the net and does not land on the opponent's half.
- `out`: after the hit the ball touches the floor, or the robot's own half, without touching the net.
- `hit_not_returned`: racket contact, and nothing decided when the trial ended (the ball was hit but did not
  come down on the opponent's half in time; the hanging ball, which nobody returns, always ends so).
The landing point is the first table contact after the hit (or the floor contact of an `out` ball).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from wam_tt.world.scene import FLOOR, NET, RACKET, TABLE, Scene

OUTCOMES = ("returned", "hit_not_returned", "missed", "net", "out", "sim_error")


@dataclass
class Event:
    time: float
    kind: str  # racket, table, net, floor
    pos: tuple[float, float, float]
    ball_vel: tuple[float, float, float]


@dataclass
class Verdict:
    outcome: str
    hit: bool
    returned: bool
    hit_time: float | None
    landing_xy: tuple[float, float] | None
    events: list[Event] = field(default_factory=list)


class Referee:
    """The rules: contact events in, outcome out. Knows nothing of MuJoCo."""

    def __init__(self) -> None:
        self.events: list[Event] = []
        self._hit_time: float | None = None
        self._decided: str | None = None
        self._landing: tuple[float, float] | None = None
        self._net_after_hit = False
        self._floor_before_hit = False

    @property
    def decided(self) -> bool:
        """True once the outcome cannot change any more (the trial may stop early)."""
        return self._decided is not None or self._floor_before_hit

    def on_event(self, event: Event) -> None:
        self.events.append(event)
        if event.kind == "racket":
            if self._hit_time is None and not self._floor_before_hit:
                self._hit_time = event.time
            return
        if self._hit_time is None:
            self._floor_before_hit |= event.kind == "floor"
            return
        if self._decided is not None:
            return
        x, y = event.pos[0], event.pos[1]
        if event.kind == "net":
            self._net_after_hit = True
        elif event.kind == "table":
            self._landing = (x, y)
            if y > 0.0:
                self._decided = "returned"
            else:
                self._decided = "net" if self._net_after_hit else "out"
        elif event.kind == "floor":
            self._landing = (x, y)
            self._decided = "net" if self._net_after_hit else "out"

    def verdict(self) -> Verdict:
        if self._hit_time is None:
            outcome = "missed"
        else:
            outcome = self._decided or "hit_not_returned"
        return Verdict(outcome=outcome, hit=self._hit_time is not None, returned=outcome == "returned",
                       hit_time=self._hit_time, landing_xy=self._landing, events=list(self.events))


class Judge(Referee):
    """Watches every physics step for the ball's contacts with racket, table, net and floor."""

    def __init__(self, scene: Scene):
        super().__init__()
        self.scene = scene
        ids = scene.geom_ids
        self._ball = ids["ball"]
        self._kind = {ids[RACKET]: "racket", ids[TABLE]: "table", ids[NET]: "net", ids[FLOOR]: "floor"}
        self._force = np.zeros(6)
        self._touching: set[str] = set()

    def observe(self, model: mujoco.MjModel, data: mujoco.MjData, time: float) -> int:
        """Look at this step's contacts; returns how many events began (the last that many of `events`)."""
        ncon = data.ncon
        if not ncon and not self._touching:
            return 0   # the common case: the ball in flight, nothing to do
        touching = set()
        if ncon:
            geoms = data.contact.geom[:ncon]
            rows = np.nonzero((geoms[:, 0] == self._ball) | (geoms[:, 1] == self._ball))[0]
            for i in rows:
                other = int(geoms[i, 1] if geoms[i, 0] == self._ball else geoms[i, 0])
                kind = self._kind.get(other)
                if kind is None:
                    continue
                # speculative contacts exist before touch: count only those that push
                mujoco.mj_contactForce(model, data, int(i), self._force)
                if self._force[0] > 0.0:
                    touching.add(kind)
        ball_pos = data.xpos[self.scene.ball_body]   # consistent with the contacts found in this step
        began = touching - self._touching   # a new touch begins
        for kind in began:
            vel = data.qvel[self.scene.ball_dof:self.scene.ball_dof + 3]
            self.on_event(Event(time, kind, tuple(ball_pos.tolist()), tuple(vel.tolist())))
        self._touching = touching
        return len(began)

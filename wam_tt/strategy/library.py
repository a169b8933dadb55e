"""A library of strikes: hitting primitives imitated from several demonstrations (Mülling et al. 2013).

Each `Strike` is the acceleration-safe hitting primitive of Kober et al. 2010 learned from one demonstration's
strike segment, with what re-targeting it needs: the demonstrated swing-back posture, joint hitting posture and
hitting velocity (the supervisor offsets the stroke by the plan's difference to them), and the demonstrated ball
at the hit (`state`, the augmented state of the gating: where the ball was hit, its velocity there and how long
after its bounce). Every strike of a library is re-targeted to the same hitting state; which of them is played,
or how they are mixed, is the gating's choice (`strategy.gating`).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from wam_tt.primitives.dmp import DMP
from wam_tt.strategy.demonstration import Demonstration

#: the scales that make the augmented state's parts comparable: position [m], velocity [m/s], time [s]
STATE_SCALE = np.array([0.25, 0.25, 0.15, 1.5, 1.5, 1.5, 0.1])


def augmented_state(ball_pos, ball_vel, after_bounce: float) -> np.ndarray:
    """The gating's input: the predicted ball at the hit and the time from its bounce to the hit, scaled."""
    return np.concatenate([np.asarray(ball_pos, float), np.asarray(ball_vel, float), [after_bounce]]) / STATE_SCALE


#: each demonstration's imitated strike primitive, by (id of the demonstration, number of weights), with the
#: demonstration kept so that its id stays its own: a batch's trials imitate the same few demonstrations (8 of
#: them ~4 ms a trial; a copy of each, 0.02 ms). Demonstrations are read-only here (episode.load_demonstration
#: caches them too): one changed in place would keep its old imitation.
_IMITATED: dict[tuple[int, int], tuple[Demonstration, DMP]] = {}
_IMITATED_MAX = 64


def _imitated(demo: Demonstration, n_weights: int) -> DMP:
    """The demonstration's strike segment imitated by the acceleration-safe hitting primitive (once per process
    and demonstration object; not to be stepped: `Strike.imitate` copies it)."""
    key = (id(demo), n_weights)
    found = _IMITATED.get(key)
    if found is not None:
        return found[1]
    strike = demo.segment("strike")
    dmp = DMP(demo.q.shape[1], formulation="kober2010_safe", n_weights=n_weights, amplitude="unit")
    dmp.imitate(demo.t[strike] - demo.t[strike.start], demo.q[strike], demo.qd[strike], demo.qdd[strike])
    if len(_IMITATED) >= _IMITATED_MAX:
        _IMITATED.clear()
    _IMITATED[key] = (demo, dmp)
    return dmp


@dataclass
class Strike:
    name: str
    demo: Demonstration
    primitive: DMP           # imitated from the strike segment (or a learned shape in its place)
    q_back: np.ndarray       # the demonstrated posture at the start of the strike
    q_hit: np.ndarray        # the demonstrated joint hitting posture
    qd_hit: np.ndarray       # the demonstrated joint hitting velocity

    @classmethod
    def imitate(cls, name: str, demo: Demonstration, n_weights: int, weights: np.ndarray | None = None) -> Strike:
        strike = demo.segment("strike")
        dmp = copy.deepcopy(_imitated(demo, n_weights))   # the primitive is running state: the strike's own
        if weights is not None:
            dmp.weights = weights
        return cls(name, demo, dmp, demo.q[strike.start], demo.q[strike.stop - 1], demo.qd[strike.stop - 1])

    @property
    def state(self) -> np.ndarray | None:
        """The demonstrated ball's augmented state (None for a demonstration that does not record its ball)."""
        d = self.demo
        if d.hit_ball_vel is None or d.hit_after_bounce is None:
            return None
        return augmented_state(d.hit_racket_pos, d.hit_ball_vel, d.hit_after_bounce)

    def start_offset(self, q_goal: np.ndarray, qd_goal: np.ndarray, duration: float) -> tuple[np.ndarray, np.ndarray]:
        """Where this strike must start, and how fast, to be its demonstrated stroke offset to (q_goal, qd_goal).

        For the hitting primitive, y(t) + Δg − Δġ (T − t) solves the same equation as y(t) with the goal and goal
        velocity moved by Δg and Δġ (the moving target moves with it): the acceleration profile is the
        demonstration's whatever the plan. So the strike starts at q_back + Δg − Δġ T moving at Δġ.
        """
        dgd = qd_goal - self.qd_hit
        return self.q_back + (q_goal - self.q_hit) - dgd * duration, dgd

"""The robot's brain: delivered camera frames and joint encoders in, joint torques out.

It composes perception (triangulation and the ball filter), the hitting planner, the supervisor with its hitting
primitive, and inverse-dynamics control. This is the honesty boundary of docs/design.md: nothing here receives the
simulator's ball state, only `Frame`s of pixel detections and the arm's own joint encoders; and it is built from
the robot's `Belief` (wam_tt.belief) and its `Task`, never from the world's side of the configuration.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from wam_tt import ballistics
from wam_tt.belief import Belief, RobotState, Task
from wam_tt.camera_model import Frame
from wam_tt.perception import Tracker
from wam_tt.perception.ball_filter import CrossingPrediction
from wam_tt.robot.control import InverseDynamicsController
from wam_tt.robot.ik import RacketIK
from wam_tt.robot.model import RobotModel
from wam_tt.robot.velocity import JointVelocityEstimator
from wam_tt.strategy.demonstration import Demonstration
from wam_tt.strategy.gating import Gating
from wam_tt.strategy.hitting import HittingParams, HittingPlan, HittingPlanner
from wam_tt.strategy.hitting_point import HitCost, StrikeSelector, time_after_bounce
from wam_tt.strategy.library import Strike
from wam_tt.strategy.strike_primitive import StrikePrimitive
from wam_tt.strategy.supervisor import Supervisor, SupervisorParams
from wam_tt.strategy.table_clearance import TableClearance

# one Pinocchio model per arm and racket, per process (building and checking one costs ~20 ms): every trial of
# a batch worker shares it. Its Data is scratch space that each query fills before it reads it, and the trials of a
# process run one after another, so sharing it changes no result.
robot_model = functools.lru_cache(maxsize=4)(RobotModel.from_config)
#: a chosen hitting point is given up, and chosen again, after this many re-plans in a row found the ball not
#: hittable there (before the strike or during it: a serve's first prediction, made before its bounce, is often
#: wrong by a plane or two)
RECHOOSE_AFTER = 3
#: a track with fewer Kalman updates than this (0.1 s of frames) is fresh: its first unsure plan waits
FRESH_TRACK_UPDATES = 20


@dataclass
class _Prediction:
    """A predicted crossing of a candidate plane that passed the rules of where a ball may be hit."""

    crossing: CrossingPrediction
    after_bounce: float        # [s] from the bounce on the robot's half to the crossing
    spread: float              # [m] the largest standard deviation of the predicted crossing point


@dataclass
class BrainLog:
    """What the brain thought, at the control rate (for the recorder and the metrics)."""

    time: list[float] = field(default_factory=list)
    q_des: list[np.ndarray] = field(default_factory=list)
    qd_des: list[np.ndarray] = field(default_factory=list)
    qdd_des: list[np.ndarray] = field(default_factory=list)
    torque: list[np.ndarray] = field(default_factory=list)
    # per delivered frame (capture-time order): the frame itself (its detections), the point triangulated from it
    # (None if none), and the filter's position and position covariance after it (None while not tracking)
    frames: list[Frame] = field(default_factory=list)
    points: list[np.ndarray | None] = field(default_factory=list)
    filter_state: list[tuple[np.ndarray, np.ndarray] | None] = field(default_factory=list)
    # the filter's innovations (z - Hx before each Kalman update), at the point's capture time
    innovation_time: list[float] = field(default_factory=list)
    innovation: list[np.ndarray] = field(default_factory=list)
    # each change of the current plan: (control time, plan or None, the filter state it was made from as
    # (time, 9-vector), the planned racket centre and rotation from the brain's own kinematics)
    plans: list[tuple[float, HittingPlan | None, tuple[float, np.ndarray] | None,
                      tuple[np.ndarray, np.ndarray] | None]] = field(default_factory=list)


class Brain:
    def __init__(self, belief: Belief, demos: Demonstration | Sequence[Demonstration], task: Task | None = None,
                 strike_weights: np.ndarray | None = None, state: RobotState | None = None,
                 gating: Gating | None = None):
        """`demos`: the strike library's demonstrations (or the one demonstration); `task`: the rally unless
        given; `state`: what the robot keeps between trials (its identified joint friction; none unless given);
        `strike_weights`: a learned shape for the first strike; `gating`: learned gating parameters (else the
        initial gating). All inputs like the belief and the task, none of them the world's."""
        self.belief, self.task = belief, task or Task()
        self.state = state or RobotState()
        self.robot = robot_model(belief.robot, belief.racket)
        self.rest = np.array(belief.robot.rest_posture)
        self.tracker = Tracker(belief)
        self.ball_model = ballistics.from_config(belief)
        s = belief.strategy
        self.hitting = HittingParams.from_config(s)
        demos = [demos] if isinstance(demos, Demonstration) else list(demos)
        n_weights = SupervisorParams.n_weights
        if strike_weights is not None:
            # a learned shape (wam-tt learn) in place of the imitated one: it must fit before it replaces it
            StrikePrimitive(strike_weights).check_shape(self.rest.size, n_weights)
        self.strikes = [Strike.imitate(f"strike {i}", d, n_weights, strike_weights if i == 0 else None)
                        for i, d in enumerate(demos)]
        self.selector = StrikeSelector(self.strikes, s.selection, gating)
        # one planner per strike: its IK prefers the strike's own demonstrated hitting posture and velocity
        self.planners = [HittingPlanner(self.hitting, self.ball_model,
                                        RacketIK(self.robot, preferred=k.q_hit, preferred_velocity=k.qd_hit,
                                                 limit_margin=belief.robot.range_margin),
                                        belief.table.net_height, racket_half_thickness=belief.racket.thickness / 2)
                         for k in self.strikes]
        self.planner = self.planners[0]
        dt = 1.0 / belief.robot.control_rate
        table = TableClearance(self.robot, belief.table, belief.racket)
        self.supervisor = Supervisor(self.strikes, (self.planner.ik.lo, self.planner.ik.hi), self.rest, dt,
                                     SupervisorParams.from_config(s), approach=belief.robot.range_margin,
                                     table=table)
        self.hit_cost = HitCost(s, self.robot, self.supervisor, table)
        self.controller = InverseDynamicsController(self.robot, np.array(belief.robot.kp),
                                                    np.array(belief.robot.kd),
                                                    friction_rate=belief.robot.friction_adaptation, dt=dt,
                                                    friction=self.state.coulomb or None,
                                                    viscous=self.state.viscous or None)
        # the joint velocities the brain makes itself, from encoders that give angles only (one tick a period)
        self.joint_velocity = JointVelocityEstimator(self.robot.nq, dt)
        self.plan: HittingPlan | None = None
        self.log = BrainLog()
        self._static_points: list[np.ndarray] = []
        self.peak_qdd_des = 0.0
        self._last_plan_time = -np.inf
        # when the hitting-point choice last decided to wait for a surer prediction (`_choose`)
        self._last_wait_time = -np.inf
        self._plan_spread = np.inf
        self._plane_y: float | None = None
        self._infeasible = 0
        #: how often the hitting point was given up and chosen again during the strike (a diagnostic)
        self.strike_rechoices = 0
        self._lead = s.strike_time + s.swing_back_time + 0.1
        # the posture and racket centre of the last racket check (`_ball_far_from_racket`)
        self._racket_seen: tuple[np.ndarray, tuple[float, float, float]] | None = None

    # ---------------------------------------------------------------------------------------------- one tick
    def tick(self, t: float, q: np.ndarray, qd: np.ndarray | None, frames: list[Frame], keep_log: bool = False
             ) -> np.ndarray:
        """The torques of this control period from the encoders' angles `q` and velocities `qd` (None: encoders
        that give angles only, and the brain estimates the velocities itself) and the frames delivered now."""
        if qd is None:
            qd = self.joint_velocity.update(q)
        updated = False
        for frame in frames:
            if keep_log:
                updated |= self._process_logged(frame)
            else:
                updated |= self.tracker.process(frame)
        stage = self.supervisor.stage
        if stage in ("strike", "follow_through") and not self._ball_far_from_racket(t, q):
            # the filter must know when the robot's own racket sends the ball back (from its kinematics)
            centre, rot, v_racket = self.robot.racket_pose_and_velocity(q, qd)
            self._racket_seen = (q, tuple(centre.tolist()))
            self.tracker.racket_contact(t, centre, rot[:, 2], v_racket, self.belief.racket.radius)
        if stage in ("await", "swing_back", "strike"):
            if self.task.kind == "hanging":
                new_plan = self._plan_static(t, q)
            else:
                # a plan, or a choice to wait for a surer prediction, holds for the re-plan period; a ball that
                # found no feasible point is tried again at the next frame (feasibility can come and go frame by
                # frame at the edge of the reach)
                last = max(self._last_plan_time, self._last_wait_time)
                due = updated and t - last >= self.belief.strategy.replan_period - 1e-9
                new_plan = self._plan_rally(t, q) if due else None
            if new_plan is not None:
                self.plan = new_plan
                self._last_plan_time = t
        elif self.supervisor.stage == "return":
            self.plan, self._plane_y, self._plan_spread, self._infeasible = None, None, np.inf, 0
        q_des, qd_des, qdd_des = self.supervisor.desired(t, q, qd, self.plan)
        tau = self.controller.torque(q, qd, q_des, qd_des, qdd_des)
        self.peak_qdd_des = max(self.peak_qdd_des, float(np.abs(qdd_des).max()))
        if keep_log:
            log = self.log
            log.time.append(t)
            log.q_des.append(q_des)
            log.qd_des.append(qd_des)
            log.qdd_des.append(qdd_des)
            log.torque.append(tau)
            if self.plan is not (log.plans[-1][1] if log.plans else None):
                self._log_plan(t)
        return tau

    def _ball_far_from_racket(self, t: float, q: np.ndarray) -> bool:
        """Whether the racket check can be skipped at t (`Tracker.racket_beyond`): the ball is surely far from
        the racket, which is within reach_radius x |q - q_seen|_1 of its centre at the last check (turning
        joint i by dq moves the racket centre along an arc of radius at most the chain's length past joint i,
        and the reach radius is the whole chain's): most of a strike and its follow-through, the ball still far
        or gone, without the racket's kinematics."""
        seen = self._racket_seen
        if seen is None:
            return self.tracker.racket_beyond(t, (0.0, 0.0, 0.0), math.inf)
        q_seen, centre = seen
        return self.tracker.racket_beyond(t, centre, self.robot.reach_radius * float(np.abs(q - q_seen).sum()))

    def _process_logged(self, frame: Frame) -> bool:
        """`Tracker.process`, keeping what it computed from the frame (for the recorder)."""
        filt, log = self.tracker.filter, self.log
        n_updates = filt.n_updates
        updated = self.tracker.process(frame)
        point = self.tracker.last_point
        log.frames.append(frame)
        log.points.append(None if point is None else point.position)
        log.filter_state.append((filt.kf.x[:3, 0].copy(), filt.kf.P[:3, :3].copy()) if filt.tracking else None)
        if filt.n_updates > n_updates:   # a Kalman update (not the start of a track): its innovation
            log.innovation_time.append(point.time)
            log.innovation.append(filt.kf.y[:, 0].copy())
        return updated

    def _log_plan(self, t: float) -> None:
        plan, filt = self.plan, self.tracker.filter
        if plan is None:
            self.log.plans.append((t, None, None, None))
            return
        state = (filt.time, filt.kf.x[:, 0].copy()) if filt.tracking else None
        centre, rot = self.robot.racket_pose(plan.q)
        self.log.plans.append((t, plan, state, (centre.copy(), rot.copy())))

    def _plan_rally(self, t: float, q: np.ndarray) -> HittingPlan | None:
        """Plan (or re-plan) for the coming ball, on one plane y = const per ball.

        `strategy.hitting = "plane"`: the virtual hitting plane; a ball that cannot be hit there (out of reach,
        or only with a near-singular posture) is tried on a plane nearer the table, where a ball that drops
        after its bounce is still higher, and then on one farther from it, where a long ball that bounces near
        the plane has risen again. `"chosen"`: every candidate point along the predicted flight in the hitting
        region is planned, and the feasible one of least hitting cost (`HitCost`) is taken.
        """
        if self._plane_y is not None:
            # one plane per ball while it can be hit there: switching planes changes the hitting time
            plan, infeasible = self._plan_on(self._plane_y, t, q)
            if plan is None and infeasible and self._may_rechoose():
                self._infeasible += 1
                if self._infeasible >= RECHOOSE_AFTER:
                    # the ball the choice was made for is not the ball coming (the bounce changed it)
                    self._plane_y, self._infeasible = None, 0
                    self.strike_rechoices += self.supervisor.stage == "strike"
            elif plan is not None:
                self._infeasible = 0
            return plan
        if self.belief.strategy.hitting == "chosen":
            return self._choose(t, q)
        offset = self.belief.strategy.fallback_plane_offset
        y = self.hitting.plane_y
        planes = (y, y + offset, y - offset) if offset > 0 else (y,)
        for plane_y in planes:
            plan, infeasible = self._plan_on(plane_y, t, q)
            if plan is not None:
                self._plane_y = plane_y
                return plan
            if not infeasible:
                return None
        return None

    def _may_hit_at(self, ball: np.ndarray, robot_side: list[float]) -> bool:
        """Whether a chosen hitting point is a legal and safe one: past the bounce on the robot's half (before it
        the hit is a volley; a plane behind the table is always past it, and a ball that does not bounce
        before it is long), and over the table high enough that the racket does not meet the table."""
        if not robot_side:
            return False
        table = self.belief.table
        over = abs(ball[0]) < table.width / 2 + self.belief.racket.radius and ball[1] > -table.length / 2 - \
            self.belief.racket.radius
        return not over or ball[2] - table.height >= self.belief.strategy.min_hit_height

    def _planner_for(self, weights: np.ndarray | None) -> HittingPlanner:
        """The planner of the strike with the largest share (the first for a library of one)."""
        return self.planner if weights is None else self.planners[int(np.argmax(weights))]

    def _may_rechoose(self) -> bool:
        # during the strike too: the strike's goal and duration follow the new point (Supervisor._strike_step),
        # which is better than striking where the ball will not be
        return self.belief.strategy.hitting == "chosen" and self.supervisor.stage in ("await", "swing_back", "strike")

    def _choose(self, t: float, q: np.ndarray) -> HittingPlan | None:
        """The candidate hitting point of least cost along the predicted flight (None if none is feasible)."""
        s = self.belief.strategy
        planes = self.hit_cost.candidates()
        # every candidate plane from one integration of the predicted flight
        crossings = self.tracker.predict_crossings(planes, until=t + self._lead)
        candidates = [(plane_y, self._judge(pred, t)[0]) for plane_y, pred in zip(planes, crossings)]
        fresh = self.supervisor.stage == "await" and self.tracker.filter.n_updates < FRESH_TRACK_UPDATES

        def waits(spread: float, hit_time: float) -> bool:
            # a fresh track's first predictions are unsure, and a strike once started follows its plan: while
            # a whole strike still fits before the hit, wait for a surer prediction (and choose again then)
            return fresh and spread > s.max_prediction_std and hit_time - t > s.strike_time + s.replan_period

        if self.plan is None and all(p is None or waits(p.spread, p.crossing.time) for _, p in candidates):
            # whichever candidate won, the answer would be to wait: planning each is not needed (with a plan
            # kept, planning them also updates the spread it is kept by, so then they are planned)
            if any(p is not None for _, p in candidates):
                self._last_wait_time = t
            return None
        best: HittingPlan | None = None
        best_y = None
        for plane_y, prediction in candidates:
            if prediction is None:
                continue
            # every candidate from the same start: a warm start left by another candidate's posture can lead the
            # IK to another solution, and the choice would depend on the order they were tried in. With a plan
            # kept, the start is its posture: from the arm's posture mid swing the IK can find the other face of
            # the blade or another branch, a stroke the arm is no longer swinging toward
            for planner in self.planners:
                planner.reset()
                if self.plan is not None:
                    planner.remember(self.plan)
            plan = self._plan_for(prediction, t, q)
            if plan is not None and self.supervisor.stage == "strike" and \
                    not self.hit_cost.strike_clears_table(plan, t):
                plan = None   # the strike, moved onto this point from where it is, would strike the table first
            if plan is not None and (best is None or plan.cost < best.cost):
                best, best_y = plan, plane_y
        if best is not None and waits(best.spread, best.time):
            self._last_wait_time = t
            return None
        if best is not None:
            self._plane_y = best_y
            # the planners' warm starts must come from the chosen point, not from the last candidate tried
            self._planner_for(best.weights).remember(best)
        return best

    def _prediction_on(self, plane_y: float, t: float) -> tuple[_Prediction | None, bool]:
        """The ball's predicted crossing of y = plane_y where it may be planned for at all (None: not there),
        and whether the ball is predicted to cross there where it may not be hit (a second bounce before it, a
        volley, too low over the table)."""
        # a crossing later than the lead is not planned for: the prediction need not look further
        return self._judge(self.tracker.predict_crossing(plane_y, until=t + self._lead), t)

    def _judge(self, pred: CrossingPrediction | None, t: float) -> tuple[_Prediction | None, bool]:
        """`_prediction_on` for the predicted crossing `pred` of a plane."""
        if pred is None or pred.velocity[1] >= 0 or pred.time - t > self._lead:
            return None, False
        chosen = self.belief.strategy.hitting == "chosen"
        # a ball that bounces twice on the robot's half before the plane is not hit there (a serve may bounce
        # on the server's half first)
        robot_side = [y for y in pred.bounce_y if y < 0]
        if len(robot_side) > 1:
            return None, chosen   # (the virtual plane's fallbacks are for reach, not for a ball that is not hit)
        # the bounce on the robot's half may be behind the estimate already
        seen = [(tb, y) for tb, y in self.tracker.filter.table_bounces if y < 0] if chosen else []
        if seen and robot_side:
            return None, True   # a second bounce on the robot's half before the point
        after_bounce = (pred.time - seen[-1][0] if seen else
                        time_after_bounce(pred.position, pred.velocity, robot_side[0] if robot_side else None))
        if seen:
            robot_side = [seen[-1][1]]
        if chosen and not self._may_hit_at(pred.position, robot_side):
            return None, True
        return _Prediction(pred, after_bounce, float(np.sqrt(np.max(np.diag(pred.position_cov))))), False

    def _plan_on(self, plane_y: float, t: float, q: np.ndarray) -> tuple[HittingPlan | None, bool]:
        """A plan on the plane y = plane_y, and whether the ball was found not hittable there (by the rules of
        `_prediction_on`, or by the planner)."""
        prediction, illegal = self._prediction_on(plane_y, t)
        if prediction is None:
            return None, illegal
        s = self.belief.strategy
        if s.hitting == "chosen" and prediction.crossing.time - t < s.min_time_to_hit:
            return None, False   # too close to the hit for a new plan: the old one is kept, nothing is wrong with it
        plan = self._plan_for(prediction, t, q)
        return plan, plan is None and prediction.spread <= self._spread_kept()

    def _spread_kept(self) -> float:
        """Right after a bounce the filter is unsure for a few frames: once there is a plan, it is kept until the
        prediction is trustworthy again (or at least as sure as the one the plan came from), rather than swinging
        the arm after every noisy estimate."""
        return np.inf if self.plan is None else max(self.belief.strategy.max_prediction_std, self._plan_spread)

    def _plan_for(self, prediction: _Prediction, t: float, q: np.ndarray) -> HittingPlan | None:
        """The plan for a predicted crossing (None if it is not sure enough to re-plan on, or infeasible)."""
        pred, spread = prediction.crossing, prediction.spread
        if spread > self._spread_kept():
            return None
        committed = self.supervisor.committed_mix(t)
        weights = self._weights_of(committed) if committed is not None else \
            self.selector.weights(pred.position, pred.velocity, prediction.after_bounce)
        plan = self._planner_for(weights).plan(t, pred.time, pred.position, pred.velocity, self.tracker.filter.spin, q)
        if plan is not None:
            plan.weights, plan.after_bounce, plan.spread = weights, prediction.after_bounce, spread
            if not self.supervisor.can_strike(plan):
                plan = None
        if plan is not None and self.belief.strategy.hitting == "chosen":
            cost = self.hit_cost(plan, t, q)
            if cost is None:
                plan = None
            else:
                plan.cost = cost
        if plan is not None:
            self._plan_spread = spread
        return plan

    def why_not(self, t: float, hit_time: float, ball_pos: np.ndarray, ball_vel: np.ndarray, spin: np.ndarray,
                bounce_y: float, q: np.ndarray) -> str:
        """Why this brain, waiting at posture q at time t, would not hit a ball passing `ball_pos` with `ball_vel`
        at `hit_time` after bouncing at y = `bounce_y` on its half: "" if it would plan it; "low over the table"
        (`_may_hit_at`); the planner's reason (`hitting.WHY_NOT`); "cannot strike" (the stroke would start out of
        range or too fast, `Supervisor.can_strike`); "swing limits" (the swing back breaks the hitting cost's
        limits). For diagnoses from the world's truth (scripts/rally_reach.py): never called while playing."""
        if not self._may_hit_at(ball_pos, [bounce_y]):
            return "low over the table"
        after_bounce = time_after_bounce(ball_pos, ball_vel, bounce_y)
        weights = self.selector.weights(ball_pos, ball_vel, after_bounce)
        planner = self._planner_for(weights)
        planner.reset()
        plan, why = planner.attempt(t, hit_time, ball_pos, ball_vel, spin, q)
        if plan is None:
            return why
        plan.weights, plan.after_bounce = weights, after_bounce
        if not self.supervisor.can_strike(plan):
            return "cannot strike"
        if self.belief.strategy.hitting == "chosen" and self.hit_cost(plan, t, q) is None:
            return "swing limits"
        return ""

    def _weights_of(self, mix: list[tuple[int, float]]) -> np.ndarray | None:
        """The gating weights of a mix of strikes (None for a library of one)."""
        if self.selector.single:
            return None
        weights = np.zeros(len(self.strikes))
        for i, share in mix:
            weights[i] = share
        return weights

    def _plan_static(self, t: float, q: np.ndarray) -> HittingPlan | None:
        """The hanging ball: once its position is known from the cameras, one plan at the desired velocity."""
        if self.plan is not None or len(self.supervisor.log.stages) > 1:
            return None   # one stroke per trial: the ball swinging on its string afterwards is not a task
        point = self.tracker.last_point
        if point is not None:
            self._static_points.append(point.position)
        if len(self._static_points) < self.belief.strategy.static_points:
            return None
        ball = np.median(np.array(self._static_points), axis=0)
        s = self.belief.strategy
        hit_time = t + s.swing_back_time + s.strike_time
        return self.planner.plan_static(hit_time, ball, np.array(self.task.racket_velocity), q)

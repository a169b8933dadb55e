"""Learning on the robot: PoWER refines the strike primitive in simulation (`wam-tt learn`, docs/learning.md).

As Kober & Peters (2011) did on the real WAM: the strike starts as the primitive imitated from the demonstration, and PoWER
(`primitives.power`) improves it by trial and error. One rollout is the strike primitive with explored
parameters θ + ε, played in `trials_per_rollout` seeded simulated trials of the chosen ball distribution; its
return is the mean of `trial_return` over them. Rollouts of one iteration (`batch` of them) play the same trials
(common random numbers: their returns differ by their parameters, not by their balls; with `fixed_trials` all
rollouts of the run play the same trials, as PEGASUS does), run in parallel through
`evaluation`'s backends (process pool or Ray), and are told to PoWER in rollout order, so a run is a pure
function of its settings and seed, whatever the number of workers.

θ is the strike DMP's shape weights (n_dofs x n_weights), and with `meta` also the nominal strike duration and
the planner's landing target (x, y). Exploration: Gaussian, per DoF `exploration` times the RMS of that DoF's
imitated weights (the DoFs' weights differ by a factor of ten), 0.05 s on the duration and 0.1 m on the target.

After every iteration the run is checkpointed (`checkpoint.npz`: the learner's whole state, random generator
included; `rollouts.jsonl`; `primitive.npz`, the current θ as a primitive file), so `--resume` continues an
interrupted run to the result it would have had. At the end the held-out check plays the imitation-only
primitive (the starting θ) and the learned one on the same `heldout` trials, whose seeds learning never used,
and writes `summary.json` and `learning_curve.png`.

Seeds: iteration m plays learning trials j = m k ... m k + k - 1 (with `fixed_trials` always j = 0 ... k - 1).
Launcher and hanging trials draw learning trial j from evaluation.trial_seed(S, 2j) and held-out trial i from
trial_seed(S, 2i + 1). A replayed trial's seed picks its record (seed modulo the record count), so for
`replay` the records are shuffled with S once: the first `heldout` are the held-out set and learning cycles
through the others; the two sets share no serve.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wam_tt import belief, episode, evaluation
from wam_tt import config as config_mod
from wam_tt.config import Config, ConfigError
from wam_tt.fileio import atomic_write
from wam_tt.primitives.nac import EpisodicNAC
from wam_tt.primitives.power import PoWER
from wam_tt.strategy.brain import Brain
from wam_tt.strategy.gating import Gating
from wam_tt.strategy.strike_primitive import PrimitiveError, StrikePrimitive, load_primitive
from wam_tt.world.launcher import BallState, BallStateError

CHECKPOINT_FILE, ROLLOUTS_FILE, PRIMITIVE_FILE = "checkpoint.npz", "rollouts.jsonl", "primitive.npz"
GATING_FILE = "gating.npz"
SETTINGS_FILE, CONFIG_FILE, SUMMARY_FILE = "learn.json", "config.toml", "summary.json"
HELDOUT_FILE, CURVE_FILE = "heldout.jsonl", "learning_curve.png"
HELDOUT_CHUNK = 20   # held-out trials run at once (at least): the progress bar moves per chunk

# exploration of the meta-parameters (standard deviations) and the range they are kept in
STRIKE_TIME_STD, TARGET_STD = 0.05, 0.1                          # [s], [m]
STRIKE_TIME_RANGE = (0.2, 1.2)                                   # [s]
TARGET_X_RANGE, TARGET_Y_RANGE = (-0.6, 0.6), (0.15, 1.2)        # [m]: inside the opponent's half

# the trial return (trial_return)
HIT_REWARD, RETURN_REWARD, LANDING_REWARD = 0.2, 0.5, 0.3
LANDING_SCALE = 0.3          # [m] the landing term is exp(-d² / (2 LANDING_SCALE²))
SPEED_ERROR_PENALTY = 0.2    # per unit relative racket-speed error at contact (capped at 1)
SATURATION_PENALTY = 2.0     # per unit fraction of control steps with a saturated torque


class LearnError(Exception):
    """Bad input to a learning run, in one line; the command line exits with status 2."""


def trial_return(record: dict) -> float:
    """The return of one trial from the judge's record, in [0, 1]: 0.2 for hitting the ball, 0.5 more for
    returning it onto the opponent's half, up to 0.3 more for landing near the target (Gaussian, 0.3 m), less
    0.2 x the relative racket-speed error at contact (capped at 1) and 2 x the torque-saturation fraction;
    floored at 0 (PoWER weighs rollouts by their returns, so they must not be negative)."""
    r = HIT_REWARD * bool(record["hit"]) + RETURN_REWARD * bool(record["returned"])
    if record["returned"] and record.get("landing_xy") is not None:
        d = math.dist(record["landing_xy"], record["target_xy"])
        r += LANDING_REWARD * math.exp(-d * d / (2.0 * LANDING_SCALE**2))
    if record.get("racket_speed_error") is not None:
        r -= SPEED_ERROR_PENALTY * min(float(record["racket_speed_error"]), 1.0)
    r -= SATURATION_PENALTY * float(record.get("torque_saturation") or 0.0)
    return max(r, 0.0)


# ----------------------------------------------------------------------------------------------- the run

@dataclass(frozen=True)
class LearnSpec:
    """What a learning run is: with the same spec, the same rollouts, checkpoints and result."""

    cfg: Config                   # resolved for the scenario
    scenario: str
    seed: int
    rollouts: int = 200
    batch: int = 10               # rollouts per iteration: explored from the same θ, run in parallel
    trials_per_rollout: int = 2
    heldout: int = 200
    exploration: float = 0.3      # σ of the shape weights / RMS of each DoF's imitated weights
    meta: bool = False            # also learn the strike duration and the landing target
    gating: bool = False          # learn the strike library's gating (episodic NAC) instead of the strike
    fixed_trials: bool = False    # every rollout plays the same trials (PEGASUS), not only those of an iteration
    n_best: int = 10
    variance_decay: float = 1.0
    initial: StrikePrimitive | None = None   # start from this primitive instead of the imitated one
    initial_source: str | None = None
    ball_states: tuple[BallState, ...] | None = None
    ball_states_source: str | None = None

    def settings(self) -> dict:
        """The run's settings as saved in learn.json (the config goes to config.toml)."""
        head = {k: getattr(self, k) for k in ("scenario", "seed", "rollouts", "batch", "trials_per_rollout",
                                              "heldout", "exploration", "meta", "gating", "fixed_trials",
                                              "n_best", "variance_decay")}
        if self.initial is not None:
            head["initial"] = self.initial_source or ""
            head["initial_sha256"] = evaluation.digest(self.initial.weights)
        # the demonstration file's content: the imitated start (and the brain) come from it
        head.update(evaluation.input_digests(self.cfg))
        if self.ball_states is not None:
            head["ball_states"] = self.ball_states_source or ""
            head["ball_states_sha256"] = self.run_spec(0).ball_states_sha256
        return head

    def run_spec(self, trials: int) -> evaluation.RunSpec:
        return evaluation.RunSpec(cfg=self.cfg, scenario=self.scenario, seed=self.seed, trials=max(trials, 1),
                                  ball_states=self.ball_states, ball_states_source=self.ball_states_source)

    # seeds (module docstring)
    def _replay_order(self) -> np.ndarray:
        return np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(0x1EA2,))).permutation(
            len(self.ball_states))

    def learning_seed(self, j: int) -> int:
        if self.scenario == "replay":
            order = self._replay_order()
            return int(order[self.heldout + j % (len(order) - self.heldout)])
        return evaluation.trial_seed(self.seed, 2 * j)

    def heldout_seed(self, i: int) -> int:
        if self.scenario == "replay":
            return int(self._replay_order()[i])
        return evaluation.trial_seed(self.seed, 2 * i + 1)


def make_learn_spec(scenario: str, seed: int, config_file: Path | list[Path] | None = None, overrides: list[str] | None = None,
                    ball_states_file: Path | None = None, primitive_file: Path | None = None,
                    **settings: Any) -> LearnSpec:
    """Validate a learning run's inputs (LearnError in one line) and resolve its configuration."""
    try:
        run = evaluation.make_spec(scenario, 1, seed, config_file, overrides, ball_states_file)
    except evaluation.EvalError as exc:
        raise LearnError(str(exc)) from None
    for name, low in (("rollouts", 1), ("batch", 1), ("trials_per_rollout", 1), ("heldout", 1), ("n_best", 1)):
        if name in settings and int(settings[name]) < low:
            raise LearnError(f"--{name.replace('_', '-')} must be at least {low}, got {settings[name]}")
    if "exploration" in settings and not float(settings["exploration"]) > 0:
        raise LearnError(f"--exploration must be positive, got {settings['exploration']}")
    if "variance_decay" in settings and not 0 < float(settings["variance_decay"]) <= 1:
        raise LearnError(f"--variance-decay must lie in (0, 1], got {settings['variance_decay']}")
    if run.cfg.strategy.primitive:
        raise LearnError("learning starts from --primitive FILE, not from strategy.primitive")
    if settings.get("gating"):
        run = _gating_run(run, primitive_file, settings)
    initial = None
    if primitive_file is not None:
        try:
            initial = load_primitive(primitive_file)
            initial.check_shape(*episode.strike_shape(run.cfg), where=f"--primitive '{primitive_file}'")
        except PrimitiveError as exc:
            raise LearnError(str(exc)) from None
    spec = LearnSpec(cfg=run.cfg, scenario=scenario, seed=seed, initial=initial,
                     initial_source=str(primitive_file) if primitive_file else None,
                     ball_states=run.ball_states, ball_states_source=run.ball_states_source, **settings)
    if scenario == "replay" and 2 * spec.heldout > len(spec.ball_states):
        raise LearnError(f"--heldout {spec.heldout} leaves too few of the {len(spec.ball_states)} ball states "
                         "to learn on (at most half may be held out)")
    return spec


def _gating_run(run: evaluation.RunSpec, primitive_file: Path | None, settings: dict) -> evaluation.RunSpec:
    """The run of a gating learner: a library to mix (the mixture is what is learned, so `selection` is set to
    it) and nothing of the strike learner's own settings."""
    s = run.cfg.strategy
    if len(s.library) < 2:
        raise LearnError(f"--gating mixes the strike library: strategy.library holds {len(s.library)} "
                         "demonstration(s), at least 2 are needed")
    if primitive_file is not None or settings.get("meta"):
        raise LearnError("--gating learns the mixture's gating: --primitive and --meta belong to the strike learner")
    if s.gating:
        raise LearnError("learning starts from the initial gating, not from strategy.gating")
    cfg = run.cfg.replace(strategy=dataclasses.replace(s, selection="mixture"))
    return dataclasses.replace(run, cfg=cfg)


def imitated_primitive(cfg: Config) -> StrikePrimitive:
    """The strike primitive imitated from the demonstration, with the config's meta-parameters."""
    demo = episode.load_demonstration(cfg.strategy.demonstration, cfg.robot.model)
    weights = Brain(belief.of(cfg), demo).supervisor.primitive.weights.reshape(episode.strike_shape(cfg))
    return StrikePrimitive(weights, strike_time=cfg.strategy.strike_time, target=tuple(cfg.strategy.target))


class Parameters:
    """θ as a flat vector (the weights, then [strike time, target x, target y] with meta), and back."""

    def __init__(self, start: StrikePrimitive, cfg: Config, meta: bool, exploration: float):
        self.shape = start.weights.shape
        self.meta = meta
        self.strike_time = start.strike_time if start.strike_time is not None else cfg.strategy.strike_time
        self.target = start.target if start.target is not None else tuple(cfg.strategy.target)
        rms = np.sqrt(np.mean(start.weights**2, axis=1))
        std = np.repeat(exploration * np.maximum(rms, 1e-6), self.shape[1])
        theta = start.weights.ravel()
        if meta:
            theta = np.concatenate([theta, [self.strike_time, *self.target]])
            std = np.concatenate([std, [STRIKE_TIME_STD, TARGET_STD, TARGET_STD]])
        self.theta0, self.variance = theta, std**2

    name = "primitive"
    file = PRIMITIVE_FILE

    def item(self, index: int, seed: int, theta: np.ndarray) -> tuple:
        """A trial of the backends with this θ: (index, seed, rrd, only_failures, primitive)."""
        return (index, seed, None, False, self.primitive(theta))

    def save(self, theta: np.ndarray, path: Path, **provenance) -> None:
        self.primitive(theta).save(path, **provenance)

    def primitive(self, theta: np.ndarray) -> StrikePrimitive:
        n = self.shape[0] * self.shape[1]
        weights = np.asarray(theta[:n]).reshape(self.shape)
        if not self.meta:
            return StrikePrimitive(weights, self.strike_time, self.target)
        strike_time, tx, ty = theta[n:n + 3]
        return StrikePrimitive(weights, float(np.clip(strike_time, *STRIKE_TIME_RANGE)),
                               (float(np.clip(tx, *TARGET_X_RANGE)), float(np.clip(ty, *TARGET_Y_RANGE))))


class GatingParameters:
    """θ of the gating learner: the gating's Θ (strikes x basis functions) as a flat vector, one block per
    strike (the credit of eq. 9 goes block by block). Exploration σ: `exploration` times the initial Θ's
    sharpness."""

    name = "gating"
    file = GATING_FILE

    def __init__(self, start: Gating, exploration: float):
        self.start = start
        self.theta0 = start.theta.ravel().copy()
        self.blocks = start.n_strikes
        self.sigma = exploration * max(float(np.max(np.abs(start.theta))), 1.0)

    def gating(self, theta: np.ndarray) -> Gating:
        return self.start.with_theta(theta)

    def item(self, index: int, seed: int, theta: np.ndarray | None) -> tuple:
        """A trial with the gating of θ; θ None: the nearest demonstration (the initial gating made hard)."""
        gating = Gating.initial(list(self.start.centres), hard=True) if theta is None else self.gating(theta)
        return (index, seed, None, False, None, gating)

    def save(self, theta: np.ndarray, path: Path, **provenance) -> None:
        self.gating(theta).save(path, **provenance)


def initial_gating(cfg: Config) -> Gating:
    """The gating the learner starts from: a soft choice of the nearest demonstration."""
    brain = Brain(belief.of(cfg), episode.strike_library(cfg))
    return brain.selector.gating


def credits(records: list[dict], n_strikes: int) -> np.ndarray:
    """Each strike's share of the rollout's return (eq. 9): the mean over its trials of the trial return times
    the share of the strike in the stroke (a trial without a stroke credits none)."""
    out = np.zeros(n_strikes)
    for rec in records:
        if rec.get("strike_shares"):
            out += trial_return(rec) * np.asarray(rec["strike_shares"], float)
    return out / max(len(records), 1)


@dataclass
class LearnOutcome:
    summary: dict | None       # None when interrupted before the held-out check
    interrupted: bool
    resumed_from: int          # rollouts done before this call
    rollouts: list[dict]


def learn(spec: LearnSpec, out: Path, backend, resume: bool = False,
          on_progress: Callable[[str, int, int, list[dict]], None] | None = None) -> LearnOutcome:
    """Run (or continue) the learning run `spec` in `out`; KeyboardInterrupt leaves the last checkpoint.

    `on_progress(phase, done, total, rollouts)` is called after each iteration ("learn") and each batch of
    held-out trials ("heldout").
    """
    try:
        with evaluation.owned_directory(out):
            return _learn(spec, out, backend, resume, on_progress)
    except evaluation.EvalError as exc:
        raise LearnError(str(exc)) from None


def _learn(spec: LearnSpec, out: Path, backend, resume: bool,
           on_progress: Callable[[str, int, int, list[dict]], None] | None) -> LearnOutcome:
    params, power = _learner(spec)
    rollouts, write_settings = _prepare_output(out, spec, resume, power)
    resumed_from = len(rollouts)
    try:
        backend.start()  # an unreachable Ray address fails here, before any file is written
    except evaluation.EvalError as exc:
        raise LearnError(str(exc)) from None
    try:
        if write_settings:
            _write_settings(out, spec)
        interrupted = False
        try:
            while len(rollouts) < spec.rollouts:
                rollouts += _iteration(spec, params, power, backend, len(rollouts))
                _checkpoint(out, spec, params, power, rollouts)
                if on_progress:
                    on_progress("learn", len(rollouts), spec.rollouts, rollouts)
            summary = _heldout_check(spec, out, params, power.theta, backend, rollouts, on_progress)
        except KeyboardInterrupt:
            interrupted, summary = True, None
        except (ConfigError, BallStateError) as exc:
            raise LearnError(str(exc)) from None
    finally:
        backend.close()
    return LearnOutcome(summary=summary, interrupted=interrupted, resumed_from=resumed_from, rollouts=rollouts)


def _learner(spec: LearnSpec):
    """The parameters and the learner of the run: PoWER on the strike, or episodic NAC on the gating."""
    rng = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(0x90E5,)))
    if spec.gating:
        params = GatingParameters(initial_gating(spec.cfg), spec.exploration)
        return params, EpisodicNAC(params.theta0, params.sigma, batch=spec.batch, blocks=params.blocks, rng=rng)
    start = spec.initial or imitated_primitive(spec.cfg)
    params = Parameters(start, spec.cfg, spec.meta, spec.exploration)
    return params, PoWER(params.theta0, params.variance, n_best=spec.n_best, variance_decay=spec.variance_decay,
                         rng=rng)


def _run_items(spec: LearnSpec, backend, items: list[tuple]) -> dict[int, dict]:
    records = {}
    for batch in backend.run(spec.run_spec(len(items)), items):
        for rec in batch:
            records[rec["index"]] = rec
    return records


def _iteration(spec: LearnSpec, params: Parameters, power: PoWER, backend, done: int) -> list[dict]:
    """One iteration: `batch` explored rollouts from the current θ, run in parallel, told in order."""
    n = min(spec.batch, spec.rollouts - done)
    thetas = [power.ask() for _ in range(n)]
    k, iteration = spec.trials_per_rollout, done // spec.batch
    # common random numbers: the rollouts of one iteration (with fixed_trials, of the whole run) play the same
    # k balls, so that their returns differ by their parameters and not by the balls they drew
    first = 0 if spec.fixed_trials else iteration * k
    seeds = [spec.learning_seed(first + t) for t in range(k)]
    items = [params.item((done + r) * k + t, seeds[t], theta) for r, theta in enumerate(thetas) for t in range(k)]
    records = _run_items(spec, backend, items)
    rows = []
    for r, theta in enumerate(thetas):
        trials = [records[(done + r) * k + t] for t in range(k)]
        value = float(np.mean([trial_return(rec) for rec in trials]))
        credit = credits(trials, params.blocks) if spec.gating else None
        power.tell(theta, credit if spec.gating else value)
        row = {"rollout": done + r, "iteration": iteration, "return": value,
               "returned": sum(bool(rec["returned"]) for rec in trials),
               "hit": sum(bool(rec["hit"]) for rec in trials),
               "trials": k, "seeds": [rec["seed"] for rec in trials], "outcomes": [rec["outcome"] for rec in trials]}
        if spec.meta:
            p = params.primitive(theta)
            row["strike_time"], row["target"] = p.strike_time, list(p.target)
        if spec.gating:
            row["credits"] = credit.tolist()
        rows.append(row)
    return rows


def _heldout_check(spec: LearnSpec, out: Path, params: Parameters, theta: np.ndarray, backend,
                   rollouts: list[dict], on_progress) -> dict:
    """The starting and the learned parameters on the same held-out trials, in one run (and for the gating,
    the nearest-demonstration choice too)."""
    compared = [("before", params.theta0), ("after", theta)]
    if spec.gating:
        compared.append(("nearest", None))
    items = [params.item(which * spec.heldout + i, spec.heldout_seed(i), th)
             for which, (_, th) in enumerate(compared) for i in range(spec.heldout)]
    records: dict[int, dict] = {}
    chunk = max(spec.batch * spec.trials_per_rollout, HELDOUT_CHUNK)
    for lo in range(0, len(items), chunk):
        records.update(_run_items(spec, backend, items[lo:lo + chunk]))
        if on_progress:
            on_progress("heldout", len(records), len(items), rollouts)
    results = {name: [records[which * spec.heldout + i] for i in range(spec.heldout)]
               for which, (name, _) in enumerate(compared)}
    lines = [json.dumps({params.name: name, **rec}) for name, recs in results.items() for rec in recs]
    atomic_write(out / HELDOUT_FILE, "\n".join(lines) + "\n")
    summary = _summary(spec, rollouts, results)
    atomic_write(out / SUMMARY_FILE, json.dumps(summary, indent=2) + "\n")
    learner = "episodic NAC on the gating" if spec.gating else "PoWER on the strike primitive"
    write_learning_curve(out / CURVE_FILE, rollouts, summary, title=f"{learner}: {spec.scenario}, seed {spec.seed}")
    return summary


def paired(first: list[dict], second: list[dict]) -> tuple[int, int]:
    """(returned only by the second, only by the first) of the same trials played two ways."""
    return (sum(b["returned"] and not a["returned"] for a, b in zip(first, second, strict=True)),
            sum(a["returned"] and not b["returned"] for a, b in zip(first, second, strict=True)))


def _summary(spec: LearnSpec, rollouts: list[dict], heldout: dict[str, list[dict]]) -> dict:
    def rates(records: list[dict]) -> dict:
        s = evaluation.summarize(records)
        # the balls no stroke can return (lets, long balls) bound what learning can gain: kept beside the rate
        return {"return_rate": s["return_rate"], "hit_rate": s["hit_rate"], "outcomes": s["outcomes"],
                "mean_return": float(np.mean([trial_return(r) for r in records])), "landing": s["landing"],
                "net_before_hit": s["net_before_hit"], "long_balls": s["long_balls"], "playable": s["playable"],
                "return_rate_of_playable": s["return_rate_of_playable"]}

    before, after = rates(heldout["before"]), rates(heldout["after"])

    gained, lost = paired(heldout["before"], heldout["after"])
    extra = {}
    if "nearest" in heldout:
        nearest = rates(heldout["nearest"])
        over, under = paired(heldout["nearest"], heldout["after"])
        extra = {"heldout_return_rate_nearest": nearest["return_rate"]["value"], "heldout_nearest": nearest,
                 "heldout_gain_over_nearest_points": 100.0 * (after["return_rate"]["value"]
                                                             - nearest["return_rate"]["value"]),
                 "heldout_returned_only_learned_not_nearest": over,
                 "heldout_returned_only_nearest_not_learned": under}
    return {
        "rollouts": len(rollouts),
        "trials_per_rollout": spec.trials_per_rollout,
        "learning_trials": len(rollouts) * spec.trials_per_rollout,
        "heldout_trials": spec.heldout,
        "heldout_return_rate_before": before["return_rate"]["value"],
        "heldout_return_rate_after": after["return_rate"]["value"],
        "heldout_gain_points": 100.0 * (after["return_rate"]["value"] - before["return_rate"]["value"]),
        "heldout_returned_only_after": gained,
        "heldout_returned_only_before": lost,
        "heldout_before": before,
        "heldout_after": after,
        "learning_curve": {"rollout": [r["rollout"] for r in rollouts], "return": [r["return"] for r in rollouts],
                           "returned_fraction": [r["returned"] / r["trials"] for r in rollouts]},
        **extra,
        "scenario": spec.scenario,
        "seed": spec.seed,
        "meta": spec.meta,
        "gating": spec.gating,
    }


# ----------------------------------------------------------------------------------------------- files

def _prepare_output(out: Path, spec: LearnSpec, resume: bool, power: PoWER) -> tuple[list[dict], bool]:
    """Check `out` against the run, writing nothing, and restore a checkpoint with `resume`; returns the rollouts
    so far and whether the run's settings must be (re)written."""
    checkpoint = out / CHECKPOINT_FILE
    if not resume:
        if checkpoint.exists() or (out / SUMMARY_FILE).exists():
            raise LearnError(f"'{out}' already holds a learning run; pass --resume to continue it or choose "
                             "another --out")
        return [], True
    if not checkpoint.exists():
        raise LearnError(f"--resume: no checkpoint in '{out}' ({CHECKPOINT_FILE} is missing)")
    try:
        saved = json.loads((out / SETTINGS_FILE).read_text())
        _, saved_cfg = evaluation.read_config_file(out / CONFIG_FILE)
    except (OSError, ValueError, ConfigError, evaluation.EvalError) as exc:
        raise LearnError(f"--resume: '{out}' has no readable {SETTINGS_FILE} and {CONFIG_FILE}: {exc}") from None
    differences = [f"{k} {saved.get(k)!r} -> {v!r}" for k, v in spec.settings().items()
                   if k != "rollouts" and saved.get(k) != v]
    if saved_cfg != spec.cfg:
        differences.append("the configuration")
    if differences:
        raise LearnError(f"--resume: '{out}' holds a learning run with other settings ({'; '.join(differences)})")
    try:
        with np.load(checkpoint, allow_pickle=False) as data:
            state = {k: data[k] for k in data.files}
        power.restore(state)
        rollouts = [json.loads(line) for line in (out / ROLLOUTS_FILE).read_text().splitlines() if line]
    except (OSError, ValueError, KeyError) as exc:
        raise LearnError(f"--resume: the checkpoint in '{out}' cannot be read: {exc}") from None
    done = int(state["done"])
    if len(rollouts) < done:
        raise LearnError(f"--resume: '{out}/{ROLLOUTS_FILE}' holds {len(rollouts)} rollouts, the checkpoint {done}")
    if done > spec.rollouts:
        raise LearnError(f"--resume: '{out}' has done {done} rollouts, more than --rollouts {spec.rollouts}")
    # more (or fewer, not below what was done) rollouts than first asked for: new settings, and a new check
    return rollouts[:done], spec.rollouts != saved.get("rollouts")


def _write_settings(out: Path, spec: LearnSpec) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / SUMMARY_FILE).unlink(missing_ok=True)
        atomic_write(out / SETTINGS_FILE, json.dumps(spec.settings(), indent=2) + "\n")
        atomic_write(out / CONFIG_FILE, config_mod.to_toml(spec.cfg))
    except OSError as exc:
        raise LearnError(f"cannot write to '{out}': {exc.strerror}") from None


def _checkpoint(out: Path, spec: LearnSpec, params: Parameters, power: PoWER, rollouts: list[dict]) -> None:
    """The rollouts, then the learner's state, then the current primitive: each file written atomically; a
    crash between them leaves a checkpoint that points at rollouts already on disk."""
    text = "".join(json.dumps(r) + "\n" for r in rollouts)
    atomic_write(out / ROLLOUTS_FILE, text)
    state = io.BytesIO()
    np.savez(state, done=len(rollouts), **power.state())
    atomic_write(out / CHECKPOINT_FILE, state.getvalue())
    params.save(power.theta, out / params.file, rollouts=len(rollouts), seed=spec.seed, scenario=spec.scenario)


def iteration_curve(rollouts: list[dict]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per iteration: the rollouts done at its end, its rollouts' mean return, and their trials' return rate."""
    iterations = sorted({r["iteration"] for r in rollouts})
    rows = [[r for r in rollouts if r["iteration"] == i] for i in iterations]
    ends = np.array([max(r["rollout"] for r in group) + 1 for group in rows], dtype=int)
    ret = np.array([np.mean([r["return"] for r in group]) for group in rows])
    rate = np.array([sum(r["returned"] for r in group) / sum(r["trials"] for r in group) for group in rows])
    return ends, ret, rate


def write_learning_curve(path: Path, rollouts: list[dict], summary: dict | None = None, title: str = "") -> None:
    """Return and return rate of the explored rollouts over rollouts (per iteration), with the held-out
    return rates of the imitation-only and the learned primitive."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ends, ret, rate = iteration_curve(rollouts)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(ends, ret, "o-", label="mean return of the iteration's rollouts")
    ax.plot(ends, rate, "s-", label="their return rate (ball returned)")
    if summary:
        x = ends[-1] if len(ends) else 0
        start = "initial gating" if summary.get("gating") else "imitation only"
        for key, marker, name in (("heldout_return_rate_before", "v", start),
                                  ("heldout_return_rate_after", "^", "learned"),
                                  ("heldout_return_rate_nearest", "D", "nearest demonstration")):
            if key in summary:
                ax.plot([x], [summary[key]], marker, markersize=11, linestyle="none",
                        label=f"held out, {name}: {summary[key]:.1%} of {summary['heldout_trials']}")
    ax.set_xlabel("rollouts")
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or "PoWER on the strike primitive")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    evaluation.save_figure(fig, path)
    plt.close(fig)

"""Batch success-rate evaluation: `wam-tt eval` (docs/design.md, "The command line"; docs/evaluation.md).

A run is N trials of one (resolved config, scenario, seed S). Trial i runs with `trial_seed(S, i)`, a seed drawn
from `numpy.random.SeedSequence(S)` for index i alone (a replay's moved to the one that replays record i, so N
trials replay N records once each: `record_seed`), so every trial is a pure function of (config, S, i): the
results do not depend on the number of workers, on the backend (process pool or Ray) or on interruptions.

The parent process is the only writer. It appends one JSON line per finished trial to `trials.jsonl` in trial
index order (results that arrive early wait in a reorder buffer), each line with a single `write` followed by
`fsync`, so a killed run leaves whole lines only and a resumed run produces the same file as an uninterrupted one.
`summary.json`, `config.toml` and the figures are replaced atomically (temporary file, then rename). One run at
a time owns an output directory: it holds an flock on the directory's lock file (fileio.DirectoryLock) from before
it reads the directory until it has written its last file.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import multiprocessing
import os
import signal
import socket
import time
import tomllib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wam_tt import compiled, episode, installation
from wam_tt import config as config_mod
from wam_tt.config import Config, ConfigError
from wam_tt.fileio import DirectoryBusy, DirectoryLock, atomic_write
from wam_tt.strategy.gating import Gating
from wam_tt.strategy.strike_primitive import StrikePrimitive
from wam_tt.tasks import paddle
from wam_tt.world import truth as world_truth
from wam_tt.world.judge import OUTCOMES
from wam_tt.world.launcher import BallState, BallStateError, load_ball_states

Z95 = 1.959963984540054  # two-sided 95 % normal quantile
TRIALS_FILE, SUMMARY_FILE, CONFIG_FILE = "trials.jsonl", "summary.json", "config.toml"
#: the robot installation a run played in: the world's drawn truth of it and what the robot identified of itself
INSTALLATION_FILE = "installation.json"
RRD_DIR = "rrd"
SINGLE_THREAD_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
LANDING_FILE, OUTCOMES_FILE = "landing.png", "outcomes.png"
_HEADER_PREFIX = "#@ "  # run header lines in config.toml: TOML comments, so the file still loads as --config


class EvalError(Exception):
    """Bad input or an unusable output directory, in one line; the command line exits with status 2."""


# ----------------------------------------------------------------------------------------------- seeds, stats

def record_seed(seed: int, record: int, n_records: int) -> int:
    """The seed next to `seed` that replays record `record` of `n_records` (a replayed trial's seed modulo the
    record count picks its record): the same draw of the world's truth in every other respect."""
    moved = seed - seed % n_records + record
    return moved if moved < 2**63 else moved - n_records


def trial_seed(seed: int, index: int) -> int:
    """The seed of trial `index` of a run with seed `seed`.

    `SeedSequence(seed, spawn_key=(index,))` is the index-th child of `SeedSequence(seed).spawn(...)`, computed
    without spawning the ones before it. 63 bits keep the seed a non-negative int64 for any JSON reader.
    """
    state = np.random.SeedSequence(seed, spawn_key=(index,)).generate_state(1, np.uint64)[0]
    return int(state >> np.uint64(1))


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n (stays inside [0, 1], sane at k = 0 and k = n)."""
    if n <= 0:
        return (0.0, 1.0)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n))
    # at k = 0 (k = n) the bound is exactly 0 (1); say so rather than leave a rounding residue like 3e-17
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)


def _rate(k: int, n: int) -> dict:
    lo, hi = wilson_interval(k, n)
    return {"count": k, "value": k / n if n else None, "ci95": [lo, hi]}


#: per-trial figures of the strike (episode.run_trial): summarised by median, p95 and max where present
_STRIKE_FIGURES = ("racket_speed_error", "racket_angle_error_deg", "racket_velocity_error", "prediction_error_m",
                   "peak_joint_speed", "peak_desired_joint_acceleration", "joint_limit_violation_rad")


def _strike_statistics(records: list[dict]) -> dict:
    out = {}
    for key in _STRIKE_FIGURES:
        values = np.array([r[key] for r in records if r.get(key) is not None], dtype=float)
        if values.size:
            out[key] = {"count": int(values.size), "median": float(np.median(values)),
                        "p95": float(np.percentile(values, 95)), "max": float(values.max())}
    # the fraction of all control steps with a saturated torque: trials weighted by their simulated time
    weights = np.array([r["sim_s"] for r in records if r.get("torque_saturation") is not None], dtype=float)
    if weights.size and weights.sum() > 0:
        fractions = np.array([r["torque_saturation"] for r in records if r.get("torque_saturation") is not None])
        out["torque_saturation_fraction"] = float(fractions @ weights / weights.sum())
    return out


def summarize(records: list[dict], planned: int | None = None) -> dict:
    """The summary of trial records: rates with 95 % Wilson intervals, outcome counts, landing errors, times."""
    n = len(records)
    counts = dict.fromkeys(OUTCOMES, 0)
    for r in records:
        counts[r["outcome"]] = counts.get(r["outcome"], 0) + 1
    errors = [math.dist(r["landing_xy"], r["target_xy"]) for r in records if r.get("landing_xy") is not None]
    landing = None
    if errors:
        e = np.array(errors)
        landing = {"count": len(errors), "error_median_m": float(np.median(e)),
                   "error_p95_m": float(np.percentile(e, 95)), "error_mean_m": float(e.mean()),
                   "error_max_m": float(e.max())}
    # trials whose incoming ball touched the net before the racket could meet it (a let, in a serve)
    clean = [r for r in records if not r.get("net_before_hit")]
    # ... and those whose ball, left alone, would never have bounced on the robot's half (the sender's fault)
    playable = [r for r in clean if not r.get("long_ball") and not r.get("unplayable")]
    return {
        "trials": n,
        "planned": n if planned is None else planned,
        "strike": _strike_statistics(records),
        "complete": planned is None or n >= planned,
        "hit_rate": _rate(sum(bool(r["hit"]) for r in records), n),
        "return_rate": _rate(sum(bool(r["returned"]) for r in records), n),
        "outcomes": counts,
        "net_before_hit": n - len(clean),
        "return_rate_without_net_before_hit": _rate(sum(bool(r["returned"]) for r in clean), len(clean)),
        "long_balls": sum(bool(r.get("long_ball")) for r in records),
        "unplayable": sum(bool(r.get("unplayable")) for r in records),
        "playable": len(playable),
        "return_rate_of_playable": _rate(sum(bool(r["returned"]) for r in playable), len(playable)),
        "landing": landing,
        "sim_s": float(sum(r["sim_s"] for r in records)),
        "wall_s": float(sum(r["wall_s"] for r in records)),
        # Ball-in-a-Cup trials (tasks/cup.py): the ball caught in the cup
        **({"caught_rate": _rate(sum(r["outcome"] == "caught" for r in records), n)}
           if any(r.get("scenario") == "cup" for r in records) else {}),
        # mini-golf trials (tasks/golf.py): the ball holed
        **({"hole_rate": _rate(sum(r["outcome"] == "holed" for r in records), n)}
           if any(r.get("scenario") == "golf" for r in records) else {}),
    }


# ----------------------------------------------------------------------------------------------- the run

@dataclass(frozen=True)
class RunSpec:
    """What a run is: its trials are determined by these fields alone (trials only says how many)."""

    cfg: Config  # resolved for the scenario (episode.scenario_config)
    scenario: str
    seed: int
    trials: int
    ball_states: tuple[BallState, ...] | None = None
    ball_states_source: str | None = None

    @property
    def ball_states_sha256(self) -> str | None:
        """A digest of the replayed states' values, so that resume notices a changed file's content."""
        if self.ball_states is None:
            return None
        text = json.dumps([s.as_dict() for s in self.ball_states])
        return hashlib.sha256(text.encode()).hexdigest()

    def header(self) -> dict:
        head = {"scenario": self.scenario, "seed": self.seed, "trials": self.trials}
        if self.ball_states is not None:
            head["ball_states"] = self.ball_states_source or ""
            head["ball_states_sha256"] = self.ball_states_sha256
        # the config names the files the brain reads by path: their content goes into the header, so that resume
        # notices a file changed in place
        head.update(input_digests(self.cfg))
        return head

    def seed_of(self, index: int) -> int:
        """Trial `index`'s seed: `trial_seed`, and for a replay moved to replay record `index` (modulo the count),
        so that N trials replay N records, each once."""
        seed = trial_seed(self.seed, index)
        if self.ball_states is None:
            return seed
        return record_seed(seed, index % len(self.ball_states), len(self.ball_states))

    def items(self, indices: Iterable[int]) -> list[tuple[int, int]]:
        return [(i, self.seed_of(i)) for i in indices]


def digest(*arrays: Any) -> str:
    """SHA-256 of the values of `arrays` (with their shapes), whatever file or format they came from."""
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a, dtype=float)
        h.update(repr(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def input_digests(cfg: Config) -> dict[str, str]:
    """Digests of the content of the files `cfg` names: the demonstration, the strike library's demonstrations,
    the strike primitive and the gating (those set)."""
    def of_demo(demo) -> str:
        # a field a demonstration leaves unset (an older file) adds nothing: its digest stays what it was
        return digest(*(v for f in dataclasses.fields(demo) if (v := getattr(demo, f.name)) is not None))

    out = {"demonstration_sha256": of_demo(episode.load_demonstration(cfg.strategy.demonstration,
                                                                        cfg.robot.model))}
    if cfg.strategy.library:
        out["library_sha256"] = [of_demo(d) for d in episode.strike_library(cfg)]
    if cfg.strategy.gating:
        g = episode.configured_gating(cfg.strategy.gating)
        out["gating_sha256"] = digest(g.theta, g.centres, g.width)
    if cfg.strategy.primitive:
        p = episode.configured_primitive(cfg.strategy.primitive)
        out["primitive_sha256"] = digest(p.weights, np.nan if p.strike_time is None else p.strike_time,
                                         p.target if p.target is not None else np.nan)
    return out


def make_spec(scenario: str, trials: int, seed: int, config_file: Path | list[Path] | None = None,
              overrides: list[str] | None = None, ball_states_file: Path | None = None,
              primitive_file: Path | None = None) -> RunSpec:
    """Validate the inputs of a run (raising EvalError in one line) and resolve its configuration;
    `primitive_file` (`--primitive`) sets `strategy.primitive` to its absolute path."""
    if trials < 1:
        raise EvalError(f"--trials must be at least 1, got {trials}")
    if seed < 0:
        raise EvalError(f"--seed must be non-negative, got {seed}")
    overrides = list(overrides or [])
    if primitive_file is not None:
        overrides.append(config_mod.override("strategy.primitive", str(Path(primitive_file).resolve())))
    try:
        cfg = episode.scenario_config(config_mod.load(config_file, overrides), scenario)
        episode.check_primitive(cfg)
        states, source = None, None
        if ball_states_file is not None and scenario != "replay":
            raise ConfigError("--ball-states is only used with --scenario replay")
        if scenario == "replay":
            # loaded here once, not in every worker, and hashed into the run header
            path = ball_states_file or episode.DEFAULT_BALL_STATES
            states, source = tuple(load_ball_states(path, cfg)), str(path)
    except (ConfigError, BallStateError) as exc:
        raise EvalError(str(exc)) from None
    return RunSpec(cfg=cfg, scenario=scenario, seed=seed, trials=trials, ball_states=states,
                   ball_states_source=source)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def run_one(cfg: Config, scenario: str, states: tuple[BallState, ...] | None, index: int, seed: int,
            rrd: str | None = None, only_failures: bool = False, primitive: StrikePrimitive | None = None,
            gating: Gating | None = None) -> dict:
    """One trial as its trials.jsonl record, recorded to the Rerun file `rrd` if given (only when the ball was
    not returned, with `only_failures`), in the worker, so the episode never crosses processes; with the strike
    `primitive` or the library's `gating` if given (a learning rollout). A crash inside a trial is recorded as
    `sim_error`, not fatal."""
    wall0 = time.perf_counter()
    try:
        if scenario == paddle.SCENARIO:
            result, ep = paddle.run_trial(cfg, seed, keep_episode=rrd is not None)
        else:
            result, ep = episode.run_trial(cfg, scenario, seed, list(states) if states else None,
                                           keep_episode=rrd is not None, primitive=primitive, gating=gating)
        record = {"index": index, **result.to_json()}
    except (ConfigError, BallStateError):
        raise  # bad input, the same for every trial: stop the run
    except Exception as exc:  # noqa: BLE001 - docs/design.md: a trial that crashes is a sim_error and the batch goes on
        error, sim_s = (exc.error, exc.sim_s) if isinstance(exc, episode.TrialCrash) else (exc, 0.0)
        record = {"index": index, "seed": seed, "scenario": scenario, "outcome": "sim_error", "hit": False,
                  "returned": False, "landing_xy": None, "target_xy": [float(v) for v in cfg.strategy.target],
                  "hit_time_s": None, "racket_velocity_error": None, "prediction_error_m": None, "sim_s": sim_s,
                  "wall_s": time.perf_counter() - wall0, "torque_saturation": None,
                  "error_type": type(error).__name__, "error": str(error)[:500]}
        rrd = None
    if rrd is not None and not (only_failures and result.returned):
        from wam_tt import recording  # rerun is imported only where a trial is recorded

        try:
            recording.record_episode(cfg, result, ep, Path(rrd))
        except Exception as exc:  # noqa: BLE001 - a recording that cannot be written changes no trial's result
            record["recording_error"] = f"{type(exc).__name__}: {exc}"[:500]
    # a JSON round trip turns numpy scalars into plain numbers, so every backend returns identical records
    return json.loads(json.dumps(record, default=_json_default))


def run_chunk(cfg: Config, scenario: str, states: tuple[BallState, ...] | None,
              items: list[tuple[int, int]]) -> list[dict]:
    return [run_one(cfg, scenario, states, *item) for item in items]


def _chunks(items: list[tuple[int, int]], size: int) -> list[list[tuple[int, int]]]:
    return [items[k:k + size] for k in range(0, len(items), size)]


def chunk_size(n_items: int, workers: int, per_worker: int = 8, cap: int = 16) -> int:
    """Trials per task: about `per_worker` tasks per worker so that the last ones finish together (load
    balance), yet several trials per task when trials are many so the per-task overhead stays negligible."""
    return max(1, min(cap, n_items // max(1, workers * per_worker)))


# ----------------------------------------------------------------------------------------------- backends

_WORKER: tuple | None = None  # (cfg, scenario, states) of this pool worker, set once by the initializer


def _pool_init(cfg: Config, scenario: str, states: tuple[BallState, ...] | None, compile_now: bool) -> None:
    # the parent handles Ctrl-C (terminates the pool, writes the summary); workers just stop when told
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    global _WORKER  # per-process state of a pool worker, set once
    _WORKER = (cfg, scenario, states)
    if compile_now:
        compiled.enable()


def _pool_chunk(items: list[tuple[int, int]]) -> list[dict]:
    assert _WORKER is not None
    return run_chunk(*_WORKER, items)


def _mp_context() -> multiprocessing.context.BaseContext:
    """forkserver where available: the server imports wam_tt (MuJoCo, Pinocchio) once and every worker is a
    fork of it, so workers start in milliseconds and never inherit the parent's threads (rich's refresh
    thread, Ray's). spawn elsewhere."""
    # one BLAS thread per worker: a trial's linear algebra is on tiny matrices, and two workers each spinning up
    # a BLAS thread per core oversubscribe the machine (measured: 1.72x with 2 workers, 2.1x with this)
    for var in SINGLE_THREAD_ENV:
        os.environ.setdefault(var, "1")
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["wam_tt.episode", "wam_tt.evaluation"])
        return ctx
    return multiprocessing.get_context("spawn")


class LocalBackend:
    """A process pool on this machine; with one worker (and `inline`) the trials run in this process."""

    name = "local"

    def __init__(self, workers: int, inline: bool = True):
        self.workers = max(1, workers)
        self.inline = inline and self.workers == 1

    def start(self) -> None:
        pass

    def close(self) -> None:
        pass

    def run(self, spec: RunSpec, items: list[tuple[int, int]]) -> Iterator[list[dict]]:
        if self.inline:
            for item in items:
                yield [run_one(spec.cfg, spec.scenario, spec.ball_states, *item)]
            return
        if not items:
            return
        # more processes than tasks would only cost memory (each worker holds the whole stack)
        processes = min(self.workers, len(items))
        size = chunk_size(len(items), processes)
        # a worker with a batch's worth of trials ahead compiles the kernels at once (the same floats), not from
        # its COMPILE_FROM_TRIAL-th trial: its first trials would run slower as Python
        first = episode.COMPILE_FROM_TRIAL
        compile_now = first is not None and len(items) >= processes * first
        pool = _mp_context().Pool(processes, initializer=_pool_init,
                                  initargs=(spec.cfg, spec.scenario, spec.ball_states, compile_now))
        try:
            yield from pool.imap_unordered(_pool_chunk, _chunks(items, size))
            pool.close()
        finally:
            # reached on success, error, Ctrl-C and when the consumer stops early: never leave workers behind
            pool.terminate()
            pool.join()


def _ray_chunk(context: tuple, items: list[tuple[int, int]]) -> list[dict]:
    return run_chunk(*context, items)


def _probe_address(address: str, timeout: float = 5.0) -> None:
    """Fail fast on an unreachable Ray address: ray.init itself retries a dead GCS address for minutes."""
    if address in ("auto", "local"):
        return
    client = address.startswith("ray://")
    hostport = address.removeprefix("ray://").split("/", 1)[0]
    host, sep, port_text = hostport.rpartition(":")
    if not sep:
        host, port_text = hostport, "10001" if client else "6379"
    host = host.strip("[]")
    try:
        port = int(port_text)
    except ValueError:
        raise EvalError(f"--address '{address}': expected host:port or ray://host:port") from None
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise EvalError(f"cannot reach the Ray cluster at '{address}': {reason}") from None


class RayBackend:
    """The same trials as Ray tasks, on a cluster (`address`) or on a local Ray instance of `workers` CPUs."""

    name = "ray"

    def __init__(self, workers: int, address: str | None = None):
        self.workers = max(1, workers)
        self.address = address
        self._ray: Any = None

    def start(self) -> None:
        try:
            import ray
        except ImportError:
            raise EvalError("--backend ray needs Ray: pip install 'wam-tt[ray]'") from None
        import logging

        if self.address:
            _probe_address(self.address)
        kwargs: dict[str, Any] = {"log_to_driver": False, "logging_level": logging.WARNING}
        if self.address:
            kwargs["address"] = self.address
        else:
            # address=None with num_cpus starts a fresh local instance instead of joining one found by RAY_ADDRESS
            kwargs.update(address="local", num_cpus=self.workers, include_dashboard=False)
        kwargs["runtime_env"] = {"env_vars": dict.fromkeys(SINGLE_THREAD_ENV, "1")}
        try:
            ray.init(**kwargs)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise EvalError(f"cannot start or join Ray at '{self.address or 'local'}': {first}") from None
        self._ray = ray
        if self.address:
            self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))

    def close(self) -> None:
        if self._ray is not None and self._ray.is_initialized():
            self._ray.shutdown()
        self._ray = None

    def run(self, spec: RunSpec, items: list[tuple[int, int]]) -> Iterator[list[dict]]:
        ray = self._ray
        task = ray.remote(num_cpus=1)(_ray_chunk)
        # the config and ball states go to the object store once; each task only carries its (index, seed)s
        context = ray.put((spec.cfg, spec.scenario, spec.ball_states))
        pending = [task.remote(context, chunk) for chunk in _chunks(items, chunk_size(len(items), self.workers))]
        try:
            while pending:
                # a timeout keeps the driver responsive to Ctrl-C between results
                ready, pending = ray.wait(pending, num_returns=1, timeout=1.0)
                for ref in ready:
                    yield ray.get(ref)
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)


def make_backend(name: str, workers: int | None, address: str | None, tasks: int | None = None
                 ) -> LocalBackend | RayBackend:
    """The backend `name` with `workers` processes (None: one per core), no more than `tasks` of them."""
    if workers is None:
        workers = os.cpu_count() or 1
    elif workers < 1:
        raise EvalError(f"--workers must be at least 1, got {workers}")
    if tasks is not None:
        workers = max(1, min(workers, tasks))
    if name == "local":
        if address:
            raise EvalError("--address is only used with --backend ray")
        return LocalBackend(workers)
    if name == "ray":
        return RayBackend(workers, address)
    raise EvalError(f"--backend '{name}' is not one of local, ray")


# ----------------------------------------------------------------------------------------------- output files

def config_text(spec: RunSpec) -> str:
    head = "".join(f"{_HEADER_PREFIX}{key} = {json.dumps(value)}\n" for key, value in spec.header().items())
    return ("# wam-tt eval: the resolved configuration of this run; usable as --config.\n"
            "# The '#@' lines identify the run; --resume compares them and the configuration below.\n"
            + head + "\n" + config_mod.to_toml(spec.cfg))


def installation_record(cfg: Config) -> dict:
    """The installation of a run's trials: the truth the world drew for it (cameras, arm; the per-trial draws are
    in each trial's record) and the robot's state (the friction it identified)."""
    return {"truth": world_truth.draw(cfg, 0).per_installation(),
            "robot_state": dataclasses.asdict(installation.robot_state(cfg))}


def read_config_file(path: Path) -> tuple[dict, Config]:
    """(header, config) of a saved config.toml."""
    try:
        text = path.read_text()
        header = tomllib.loads("\n".join(line[len(_HEADER_PREFIX):] for line in text.splitlines()
                                         if line.startswith(_HEADER_PREFIX)))
        cfg = config_mod.from_dict(tomllib.loads(text))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, ConfigError) as exc:
        raise EvalError(f"'{path}' is not a readable wam-tt eval config: {exc}") from None
    return header, cfg


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in d.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def run_differences(spec: RunSpec, header: dict, cfg: Config) -> list[str]:
    """The keys in which a saved run differs from `spec` (trials aside: a run may be extended)."""
    mine = spec.header()
    diffs = [k for k in ("scenario", "seed", "ball_states_sha256", "demonstration_sha256", "primitive_sha256",
                         "library_sha256", "gating_sha256")
             if header.get(k) != mine.get(k)]
    a, b = _flat(config_mod.to_dict(spec.cfg)), _flat(config_mod.to_dict(cfg))
    diffs += [k for k in a if a[k] != b.get(k)]
    return diffs


def read_trials(path: Path, spec: RunSpec) -> tuple[list[dict], int]:
    """The whole-line records of trials.jsonl and the byte length they take (a torn last line is not counted)."""
    if not path.exists():
        return [], 0
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise EvalError(f"cannot read '{path}': {exc.strerror}") from None
    good = data.rfind(b"\n") + 1  # a line without its newline was cut by a kill: it is not a result
    records, seen = [], set()
    for number, line in enumerate(data[:good].splitlines(), start=1):
        try:
            rec = json.loads(line)
            index = rec["index"]
            ok = isinstance(index, int) and rec["seed"] == spec.seed_of(index)
        except (ValueError, KeyError, TypeError):
            ok = False
        if not ok:
            raise EvalError(f"'{path}' line {number} is not a trial of this run; move the file away")
        if index in seen:
            raise EvalError(f"'{path}' holds trial {index} twice (line {number})")
        if index >= spec.trials:
            raise EvalError(f"'{path}' holds trial {index}, beyond --trials {spec.trials}")
        seen.add(index)
        records.append(rec)
    return records, good


def _encode(record: dict) -> bytes:
    return (json.dumps(record, default=_json_default) + "\n").encode()


class TrialLog:
    """Appends records to trials.jsonl: one write of a whole line, then fsync, so a kill leaves whole lines."""

    def __init__(self, path: Path, valid_bytes: int):
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        os.ftruncate(self.fd, valid_bytes)  # drop a torn last line left by a killed run

    def append(self, record: dict) -> None:
        os.write(self.fd, _encode(record))
        os.fsync(self.fd)

    def close(self) -> None:
        os.close(self.fd)


def write_figures(out: Path, records: list[dict], cfg: Config) -> None:
    """landing.png (landing points and targets on the table, seen from above) and outcomes.png (bar chart)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    save_figure(landing_figure(records, cfg), out / LANDING_FILE)

    counts = summarize(records)["outcomes"]
    fig = Figure(figsize=(6.0, 3.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    bars = ax.bar(list(counts), list(counts.values()), color="#4c72b0")
    ax.bar_label(bars)
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.margins(y=0.12)  # room for the count above the tallest bar
    ax.set_ylabel("trials")
    ax.set_title(f"outcomes of {len(records)} trials")
    fig.tight_layout()
    save_figure(fig, out / OUTCOMES_FILE)


def _draw_landings(ax: Any, landed: list[dict], targets: np.ndarray) -> None:
    for returned, colour, label in ((True, "#2ca02c", "landing (returned)"), (False, "#d62728", "landing (other)")):
        pts = np.array([r["landing_xy"] for r in landed if bool(r["returned"]) == returned]).reshape(-1, 2)
        if len(pts):
            ax.scatter(pts[:, 0], pts[:, 1], s=14, color=colour, alpha=0.7, zorder=3, label=label)
    if len(targets):
        # under the landing points: with few trials, landings near the target would hide beneath its marker
        ax.scatter(targets[:, 0], targets[:, 1], marker="x", s=80, color="orange", zorder=2, label="target")


def landing_figure(records: list[dict], cfg: Config) -> Any:
    """The landing points and targets on the table, seen from above, and beside it (when balls landed) the same
    around the target, zoomed to the spread of the landings, with the median and p95 error circles."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, Rectangle

    t = cfg.table
    landed = [r for r in records if r.get("landing_xy") is not None]
    targets = np.unique(np.array([r["target_xy"] for r in records]).reshape(-1, 2), axis=0)
    fig = Figure(figsize=(10.0, 8.0) if landed else (5.0, 8.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 2, 1) if landed else fig.add_subplot()
    ax.add_patch(Rectangle((-t.width / 2, -t.length / 2), t.width, t.length, facecolor="#1f5f8b",
                           edgecolor="white", linewidth=2, zorder=0))
    ax.plot([0, 0], [-t.length / 2, t.length / 2], color="white", linewidth=0.8, zorder=1)
    half_net = t.width / 2 + t.net_overhang
    ax.plot([-half_net, half_net], [0, 0], color="black", linewidth=3, zorder=1, label="net")
    _draw_landings(ax, landed, targets)
    ax.set_aspect("equal")
    # the table with a margin, widened to show every landing point (balls that land off the table too)
    xs = [r["landing_xy"][0] for r in landed]
    ys = [r["landing_xy"][1] for r in landed]
    ax.set_xlim(min([-t.width / 2 - 0.3, *(x - 0.1 for x in xs)]), max([t.width / 2 + 0.3, *(x + 0.1 for x in xs)]))
    ax.set_ylim(min([-t.length / 2 - 0.3, *(y - 0.1 for y in ys)]), max([t.length / 2 + 0.3, *(y + 0.1 for y in ys)]))
    ax.set_xlabel("x [m] (across the table)")
    ax.set_ylabel("y [m] (robot at -y, opponent at +y)")
    ax.set_title(f"{len(landed)} landings in {len(records)} trials")
    ax.legend(loc="lower right", fontsize=7)
    if landed:
        zoom = fig.add_subplot(1, 2, 2)
        zoom.set_facecolor("#1f5f8b")
        errors = np.array([math.dist(r["landing_xy"], r["target_xy"]) for r in landed])
        median, p95 = float(np.median(errors)), float(np.percentile(errors, 95))
        centre = targets[0] if len(targets) else np.mean([r["landing_xy"] for r in landed], axis=0)
        # the p95 of the landings' spread, with a margin; at least 5 cm, at most the half-table
        half = float(np.clip(1.3 * p95, 0.05, t.length / 4))
        _draw_landings(zoom, landed, targets)
        for radius, style, label in ((median, "-", f"median error {100 * median:.1f} cm"),
                                     (p95, "--", f"p95 error {100 * p95:.1f} cm")):
            zoom.add_patch(Circle(tuple(centre), radius, fill=False, edgecolor="white", linestyle=style,
                                  linewidth=1, zorder=1, label=label))
        zoom.set_xlim(centre[0] - half, centre[0] + half)
        zoom.set_ylim(centre[1] - half, centre[1] + half)
        zoom.set_aspect("equal")
        zoom.set_xlabel("x [m]")
        zoom.set_ylabel("y [m]")
        zoom.set_title("around the target")
        zoom.legend(loc="lower right", fontsize=7)
    fig.tight_layout()
    return fig


def save_figure(fig: Any, path: Path) -> None:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    atomic_write(path, buf.getvalue())


# ----------------------------------------------------------------------------------------------- evaluate

@dataclass
class Outcome:
    """What `evaluate` did: the summary it wrote and whether it was interrupted."""

    summary: dict
    interrupted: bool = False
    resumed_from: int = 0
    ran: int = 0
    elapsed_s: float = 0.0
    records: list[dict] = dataclasses.field(default_factory=list)


@contextlib.contextmanager
def owned_directory(out: Path) -> Iterator[None]:
    """`out`, created if need be, locked for this run until the block ends (EvalError in one line if another
    run holds it). A directory created here is removed again if the block fails before writing to it (bad
    input found once the lock is held), so that bad input leaves the file system as it was."""
    if out.exists() and not out.is_dir():
        raise EvalError(f"--out '{out}' exists and is not a directory")
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
        lock = DirectoryLock(out)
        lock.acquire()
    except DirectoryBusy as exc:
        raise EvalError(f"'{out}' is in use by another wam-tt run ({exc}); wait for it to end or choose another "
                        "--out") from None
    except OSError as exc:
        raise EvalError(f"cannot write to '{out}': {exc.strerror}") from None
    try:
        yield
    except BaseException:
        if created and [p.name for p in out.iterdir()] == [lock.path.name]:
            lock.path.unlink()
            out.rmdir()
        raise
    finally:
        lock.release()


def prepare_output(out: Path, spec: RunSpec, resume: bool) -> tuple[list[dict], int]:
    """Check the output directory (a directory: owned_directory made sure) against the run before anything is
    written (bad input leaves it as it is).

    Returns the records already there (on resume) and the valid byte length of trials.jsonl.
    """
    cfg_path, trials_path = out / CONFIG_FILE, out / TRIALS_FILE
    if cfg_path.exists():
        header, cfg = read_config_file(cfg_path)
        diffs = run_differences(spec, header, cfg)
        if diffs:
            shown = ", ".join(diffs[:4]) + (", ..." if len(diffs) > 4 else "")
            raise EvalError(f"'{out}' holds results of another run (differs in {shown}); choose another --out")
    elif trials_path.exists() and trials_path.stat().st_size > 0:
        raise EvalError(f"'{out}' holds {TRIALS_FILE} without {CONFIG_FILE}: cannot tell which run it is")
    records, valid = read_trials(trials_path, spec)
    if records and not resume:
        raise EvalError(f"'{out}' already holds {len(records)} trials of this run; pass --resume to continue it")
    return records, valid


def evaluate(spec: RunSpec, out: Path, backend: LocalBackend | RayBackend, resume: bool = False,
             on_result: Callable[[int, list[dict]], None] | None = None, rrd_first: int = 0,
             rrd_failures: bool = False) -> Outcome:
    """Run the trials of `spec` not yet in `out` and write the run's files; KeyboardInterrupt stops it cleanly.

    `on_result(done, records)` is called after every batch of results (the progress bar). The first
    `rrd_first` trials are also recorded, as `out/rrd/trial_<index>.rrd`, and with `rrd_failures` every trial
    whose ball was not returned (recording changes no result).
    """
    t0 = time.perf_counter()
    with owned_directory(out):
        return _evaluate(spec, out, backend, resume, on_result, rrd_first, rrd_failures, t0)


def _evaluate(spec: RunSpec, out: Path, backend: LocalBackend | RayBackend, resume: bool,
              on_result: Callable[[int, list[dict]], None] | None, rrd_first: int, rrd_failures: bool,
              t0: float) -> Outcome:
    records, valid = prepare_output(out, spec, resume)
    backend.start()  # an unreachable Ray address fails here, before any file is written
    try:
        try:
            if rrd_first > 0 or rrd_failures:
                (out / RRD_DIR).mkdir(exist_ok=True)
            atomic_write(out / CONFIG_FILE, config_text(spec))
            atomic_write(out / INSTALLATION_FILE, json.dumps(installation_record(spec.cfg), indent=2) + "\n")
            log = TrialLog(out / TRIALS_FILE, valid)
        except OSError as exc:
            raise EvalError(f"cannot write to '{out}': {exc.strerror}") from None
        done = {r["index"] for r in records}
        todo = spec.items(i for i in range(spec.trials) if i not in done)
        if rrd_first > 0 or rrd_failures:
            todo = [(i, s, str(out / RRD_DIR / f"trial_{i:05d}.rrd") if i < rrd_first or rrd_failures else None,
                     rrd_failures and i >= rrd_first) for i, s in todo]
        resumed_from, interrupted, ran = len(records), False, 0
        finished = list(records)  # every record so far, written or waiting, for the running rates
        waiting: dict[int, dict] = {}
        pos = 0
        if on_result:
            on_result(len(finished), finished)
        batches = backend.run(spec, todo)
        try:
            for batch in batches:
                for rec in batch:
                    waiting[rec["index"]] = rec
                finished.extend(batch)
                # write in trial order: the file is then the same whatever the workers' timing
                while pos < len(todo) and todo[pos][0] in waiting:
                    rec = waiting.pop(todo[pos][0])
                    log.append(rec)
                    records.append(rec)
                    pos += 1
                    ran += 1
                if on_result:
                    on_result(len(finished), finished)
        except KeyboardInterrupt:
            interrupted = True  # results still waiting are dropped; resume runs them again (same seeds)
        except (ConfigError, BallStateError) as exc:
            raise EvalError(str(exc)) from None
        finally:
            batches.close()  # stops the pool or cancels Ray tasks now, not whenever the generator is collected
            log.close()
            if interrupted:
                # an interrupt between a line's write and its entry in `records` must not part the two: the file
                # is what a resume reads, so the summary is made from it
                records = read_trials(out / TRIALS_FILE, spec)[0]
            records.sort(key=lambda r: r["index"])
            summary = summarize(records, planned=spec.trials)
            atomic_write(out / SUMMARY_FILE, json.dumps(summary, indent=2) + "\n")
            write_figures(out, records, spec.cfg)
    finally:
        backend.close()
    return Outcome(summary=summary, interrupted=interrupted, resumed_from=resumed_from, ran=ran,
                   elapsed_s=time.perf_counter() - t0, records=records)


# ----------------------------------------------------------------------------------------------- text

def format_rate(rate: dict) -> str:
    """A `_rate` as text; a rate of no trials (every ball a let, say) has no value and says so."""
    if rate["value"] is None:
        return "- (no trials)"
    lo, hi = rate["ci95"]
    return f"{rate['value']:.3f} (95 % CI {lo:.3f}-{hi:.3f}, {rate['count']})"

"""Batch evaluation (`wam-tt eval`): determinism over workers and backends, resume after a kill, the summary's
numbers, and bad input (one line, exit 2, existing results untouched).

Trials are shortened with `--set trial.duration=0.1` (about 40 ms each): the ball is still in flight, so every
trial is `missed`; the returned and landing statistics are checked on hand-made trial records instead.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from wam_tt import evaluation
from wam_tt.evaluation import trial_seed
from wam_tt.fileio import LOCK_FILE
from wam_tt.world.launcher import Replay

SHORT = ["--set", "trial.duration=0.1"]
WAM_TT = [sys.executable, "-m", "wam_tt"]


@pytest.fixture(scope="module")
def app() -> typer.Typer:
    from wam_tt.cli import app

    return app


def run_eval(app: typer.Typer, *args: str):
    return CliRunner().invoke(app, ["eval", *args])


def trials_without_wall(out: Path) -> list[dict]:
    rows = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    for row in rows:
        row.pop("wall_s")
    return rows


def summary_without_wall(out: Path) -> dict:
    summary = json.loads((out / "summary.json").read_text())
    summary.pop("wall_s")
    return summary


def snapshot(out: Path) -> dict:
    """The run's files (the lock file aside: it holds the pid of whoever last took the lock)."""
    return {p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.name != LOCK_FILE}


def record(index: int, outcome: str, landing=None, target=(0.0, 0.685), seed: int = 0) -> dict:
    hit = outcome in ("returned", "hit_not_returned", "net", "out")
    return {"index": index, "seed": trial_seed(seed, index), "scenario": "launcher", "outcome": outcome, "hit": hit,
            "returned": outcome == "returned", "landing_xy": list(landing) if landing else None,
            "target_xy": list(target), "hit_time_s": 0.5 if hit else None, "racket_velocity_error": None,
            "prediction_error_m": None, "sim_s": 1.0, "wall_s": 0.25, "torque_saturation": 0.0}


# ----------------------------------------------------------------------------------------------- unit


def test_trial_seeds_come_from_seed_sequence_and_depend_on_run_seed_and_index_only():
    import numpy as np

    seeds = [trial_seed(7, i) for i in range(100)]
    assert len(set(seeds)) == 100 and all(0 <= s < 2**63 for s in seeds)
    child = np.random.SeedSequence(7).spawn(4)[3]  # the same stream as SeedSequence.spawn's 4th child
    assert trial_seed(7, 3) == int(child.generate_state(1, np.uint64)[0] >> np.uint64(1))
    assert trial_seed(8, 3) != trial_seed(7, 3)


def test_wilson_interval_matches_known_values():
    # 10 of 20: the textbook Wilson 95 % interval is 0.299 .. 0.701
    lo, hi = evaluation.wilson_interval(10, 20)
    assert lo == pytest.approx(0.2993, abs=1e-4) and hi == pytest.approx(0.7007, abs=1e-4)
    # 0 of 10: [0, z^2 / (n + z^2)]
    z2 = evaluation.Z95**2
    assert evaluation.wilson_interval(0, 10) == (0.0, pytest.approx(z2 / (10 + z2)))
    assert evaluation.wilson_interval(10, 10) == (pytest.approx(10 / (10 + z2)), 1.0)


def test_summary_against_hand_computed_numbers():
    target = (0.0, 0.685)
    records = [record(0, "returned", (0.0, 0.685 + 0.1)), record(1, "returned", (0.3, 0.685 + 0.4)),
               record(2, "out", (0.0, 1.685)), record(3, "missed"), record(4, "net"),
               record(5, "missed"), record(6, "hit_not_returned"), record(7, "sim_error")]
    s = evaluation.summarize(records)
    assert s["trials"] == 8 and s["complete"]
    assert s["outcomes"] == {"returned": 2, "hit_not_returned": 1, "missed": 2, "net": 1, "out": 1, "sim_error": 1}
    assert s["hit_rate"]["count"] == 5 and s["hit_rate"]["value"] == 5 / 8
    assert s["return_rate"]["count"] == 2 and s["return_rate"]["value"] == 2 / 8
    assert s["return_rate"]["ci95"] == list(evaluation.wilson_interval(2, 8))
    errors = sorted([0.1, 0.5, 1.0])  # 0.3-0.4-0.5 triangle; 1 m long
    assert all(math.isclose(r["target_xy"][1], target[1]) for r in records)
    assert s["landing"]["count"] == 3
    assert s["landing"]["error_median_m"] == pytest.approx(0.5)
    assert s["landing"]["error_p95_m"] == pytest.approx(0.5 + 0.9 * (1.0 - 0.5))  # linear, rank 0.95 * 2 = 1.9
    assert s["landing"]["error_mean_m"] == pytest.approx(sum(errors) / 3)
    assert s["sim_s"] == 8.0 and s["wall_s"] == 2.0
    assert evaluation.summarize([record(0, "missed")])["landing"] is None
    # balls that touched the net before the hit (lets), and the return rate of the others
    assert s["net_before_hit"] == 0 and s["return_rate_without_net_before_hit"]["value"] == 2 / 8
    records[3]["net_before_hit"] = records[5]["net_before_hit"] = True
    s = evaluation.summarize(records)
    assert s["net_before_hit"] == 2 and s["return_rate_without_net_before_hit"]["value"] == 2 / 6
    # long balls (would not have bounced on the robot's half) leave the playable ones; None (hanging) is playable
    assert s["long_balls"] == 0 and s["playable"] == 6
    records[0]["long_ball"], records[6]["long_ball"], records[7]["long_ball"] = True, True, None
    s = evaluation.summarize(records)
    returned = [i for i, r in enumerate(records) if r["returned"]]
    playable = [i for i in range(8) if i not in (0, 3, 5, 6)]
    assert s["long_balls"] == 2 and s["playable"] == len(playable) == 4
    assert s["return_rate_of_playable"]["count"] == len(set(returned) & set(playable))
    assert s["return_rate_of_playable"]["value"] == len(set(returned) & set(playable)) / 4


def test_a_rate_of_no_trials_prints_as_such():
    # every ball a let (a fast, low launcher): the rate of the others has no value, and eval must still print
    records = [record(i, "missed") for i in range(3)]
    for r in records:
        r["net_before_hit"] = True
    s = evaluation.summarize(records)
    assert s["return_rate_without_net_before_hit"]["value"] is None and s["playable"] == 0
    assert evaluation.format_rate(s["return_rate_of_playable"]) == "- (no trials)"
    upper = evaluation.wilson_interval(0, 3)[1]
    assert evaluation.format_rate(s["return_rate"]) == f"0.000 (95 % CI 0.000-{upper:.3f}, 0)"


class FakeBackend:
    """Hand-made records in trial order, optionally a KeyboardInterrupt after `stop_after` of them."""

    name, workers = "fake", 1

    def __init__(self, stop_after: int | None = None):
        self.stop_after = stop_after

    def start(self):
        pass

    def close(self):
        pass

    def run(self, spec, items):
        for n, (i, _) in enumerate(items):
            if self.stop_after is not None and n == self.stop_after:
                raise KeyboardInterrupt
            outcome = ("returned", "out", "missed")[i % 3]
            landing = {"returned": (0.1 * (i % 5), 0.7), "out": (0.2, 1.6)}.get(outcome)
            yield [record(i, outcome, landing, seed=spec.seed)]


def test_interrupt_leaves_valid_files_and_resume_completes_them(tmp_path):
    spec = evaluation.make_spec("launcher", 12, 3)
    first = evaluation.evaluate(spec, tmp_path / "a", FakeBackend(stop_after=5))
    assert first.interrupted and first.summary["trials"] == 5 and not first.summary["complete"]
    assert len(trials_without_wall(tmp_path / "a")) == 5
    assert {"landing.png", "outcomes.png", "config.toml"} <= set(os.listdir(tmp_path / "a"))
    second = evaluation.evaluate(spec, tmp_path / "a", FakeBackend(), resume=True)
    assert second.resumed_from == 5 and second.ran == 7 and second.summary["complete"]
    evaluation.evaluate(spec, tmp_path / "b", FakeBackend())
    assert snapshot(tmp_path / "a") == snapshot(tmp_path / "b")  # fake wall times are equal: whole files are
    assert second.summary["landing"]["count"] == 8 and second.summary["outcomes"]["returned"] == 4


# ----------------------------------------------------------------------------------------------- real trials


@pytest.fixture(scope="module")
def two_worker_run(tmp_path_factory, app) -> Path:
    out = tmp_path_factory.mktemp("eval") / "w2"
    result = run_eval(app, "--trials", "8", "--workers", "2", "--seed", "5", "--out", str(out), *SHORT)
    assert result.exit_code == 0, result.output
    return out


def test_same_seed_same_trials_with_one_and_two_workers(app, two_worker_run, tmp_path):
    out1 = tmp_path / "w1"
    result = run_eval(app, "--trials", "8", "--workers", "1", "--seed", "5", "--out", str(out1), *SHORT)
    assert result.exit_code == 0, result.output
    rows = trials_without_wall(two_worker_run)
    assert rows == trials_without_wall(out1)
    assert [r["index"] for r in rows] == list(range(8))
    assert [r["seed"] for r in rows] == [trial_seed(5, i) for i in range(8)]
    assert summary_without_wall(two_worker_run) == summary_without_wall(out1)
    assert (two_worker_run / "config.toml").read_bytes() == (out1 / "config.toml").read_bytes()
    for name in ("landing.png", "outcomes.png"):
        assert (two_worker_run / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the saved config is a usable --config, and it is the resolved one
    from wam_tt import config

    assert config.load(out1 / "config.toml").trial.duration == 0.1


def test_same_trials_with_the_ray_backend(two_worker_run, tmp_path):
    pytest.importorskip("ray", reason="Ray is the [ray] extra: pip install -e '.[ray]'")
    spec = evaluation.make_spec("launcher", 8, 5, overrides=SHORT[1:])
    evaluation.evaluate(spec, tmp_path / "ray", evaluation.RayBackend(2))
    assert trials_without_wall(tmp_path / "ray") == trials_without_wall(two_worker_run)


def test_resume_after_sigkill_gives_the_files_of_an_uninterrupted_run(app, tmp_path):
    args = ["eval", "--trials", "40", "--workers", "2", "--seed", "9", *SHORT]
    proc = subprocess.Popen([*WAM_TT, *args, "--out", str(tmp_path / "killed")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    log = tmp_path / "killed" / "trials.jsonl"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if log.exists() and log.read_bytes().count(b"\n") >= 6:
            break
        time.sleep(0.02)
    assert proc.poll() is None, "the run finished before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)  # the parent, its forkserver and its workers: a hard stop mid-run
    proc.wait()
    done = log.read_bytes().count(b"\n")
    assert 6 <= done < 40
    with open(log, "ab") as f:  # what a kill in the middle of a write could leave: a torn last line
        f.write(b'{"index": 99, "seed": 12')

    resumed = run_eval(app, *args[1:], "--out", str(tmp_path / "killed"), "--resume")
    assert resumed.exit_code == 0, resumed.output
    assert f"{done} resumed" in resumed.output
    whole = run_eval(app, *args[1:], "--out", str(tmp_path / "whole"))
    assert whole.exit_code == 0, whole.output
    assert trials_without_wall(tmp_path / "killed") == trials_without_wall(tmp_path / "whole")
    assert summary_without_wall(tmp_path / "killed") == summary_without_wall(tmp_path / "whole")
    for name in ("config.toml", "landing.png", "outcomes.png"):
        assert (tmp_path / "killed" / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), name


# ----------------------------------------------------------------------------------------------- bad input


def closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # nothing listens there once the socket is closed


def bad_cases(tmp_path: Path) -> list[tuple[list[str], str]]:
    corrupt_cfg = tmp_path / "corrupt.toml"
    corrupt_cfg.write_text("[physics\ntimestep = ")
    corrupt_states = tmp_path / "serves.json"
    corrupt_states.write_text('[{"pos_x": 1}]')
    return [
        (["--trials", "0"], "--trials"),
        (["--trials", "4", "--config", str(tmp_path / "missing.toml")], "missing.toml"),
        (["--trials", "4", "--config", str(corrupt_cfg)], "corrupt.toml"),
        (["--trials", "4", "--set", "table.cor=2"], "table.cor"),
        (["--trials", "4", "--scenario", "replay", "--ball-states", str(tmp_path / "none.json")], "none.json"),
        (["--trials", "4", "--scenario", "replay", "--ball-states", str(corrupt_states)], "serves.json"),
        (["--trials", "4", "--scenario", "tennis"], "tennis"),
        (["--trials", "4", "--backend", "slurm"], "slurm"),
        (["--trials", "4", *SHORT, "--set", "table.friction=0.3"], "table.friction"),  # another config
        (["--trials", "4", *SHORT, "--seed", "6"], "seed"),  # another run seed
        (["--trials", "4", *SHORT], "--resume"),  # the same run, but without --resume
        (["--trials", "3", *SHORT, "--resume"], "--trials 3"),  # fewer trials than are there
        (["--trials", "4", *SHORT, "--resume", "--backend", "ray", "--address", f"127.0.0.1:{closed_port()}"],
         "Ray"),  # unreachable: a closed port on this machine
    ]


def test_bad_input_is_one_line_exit_2_and_leaves_results_untouched(app, tmp_path):
    out = tmp_path / "run"
    assert run_eval(app, "--trials", "4", "--workers", "1", "--seed", "5", "--out", str(out), *SHORT).exit_code == 0
    before = snapshot(out)
    for args, needle in bad_cases(tmp_path):
        result = run_eval(app, "--seed", "5", *args, "--workers", "1", "--out", str(out))
        lines = result.stderr.splitlines()
        assert result.exit_code == 2, (args, result.output)
        # one line: no blank line before or after it either
        assert len(lines) == 1 and needle in lines[0] and lines[0].startswith("wam-tt: error:"), (args, lines)
        assert snapshot(out) == before, args


def test_the_real_command_line(tmp_path):
    out = tmp_path / "cli"
    run = subprocess.run([*WAM_TT, "eval", "--trials", "3", "--workers", "1",
                          "--out", str(out), *SHORT], capture_output=True, text=True, timeout=120, check=False)
    assert run.returncode == 0, run.stderr
    assert len(trials_without_wall(out)) == 3
    bad = subprocess.run([*WAM_TT, "eval", "--trials", "0", "--out", str(out)],
                         capture_output=True, text=True, timeout=120, check=False)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and bad.stderr.startswith("wam-tt: error:"), bad.stderr


# ----------------------------------------------------------------------------------------------- trials that crash

PLANTED_AT = 0.05   # [s] of simulated time: where the planted faults strike (SHORT trials last 0.1 s)


@pytest.fixture
def planted_faults(monkeypatch, tmp_path):
    """Trial 1 of seed 5 blows up the physics at PLANTED_AT (MuJoCo then resets its clock to 0), trial 2 raises
    an exception from the brain at PLANTED_AT; the others run as they are."""
    monkeypatch.chdir(tmp_path)   # MuJoCo logs its warning to MUJOCO_LOG.TXT in the working directory
    from wam_tt import episode
    from wam_tt.strategy.brain import Brain
    from wam_tt.world.sim import World

    blow_up, crash = trial_seed(5, 1), trial_seed(5, 2)
    current = {}
    run_trial, step, tick = episode.run_trial, World.step, Brain.tick

    def planted_run_trial(cfg, scenario, seed, *args, **kwargs):
        current["seed"] = seed
        return run_trial(cfg, scenario, seed, *args, **kwargs)

    def planted_step(self, torque=None, n=1):
        if current["seed"] == blow_up and self.time >= PLANTED_AT - 1e-9:
            self.data.qvel[:] = 1e30   # MuJoCo warns (bad qvel) and resets the data, time included
        step(self, torque, n)

    def planted_tick(self, t, *args, **kwargs):
        if current["seed"] == crash and t >= PLANTED_AT - 1e-9:
            raise ZeroDivisionError("planted in the brain")
        return tick(self, t, *args, **kwargs)

    monkeypatch.setattr(episode, "run_trial", planted_run_trial)
    monkeypatch.setattr(World, "step", planted_step)
    monkeypatch.setattr(Brain, "tick", planted_tick)


def check_planted(rows: list[dict]) -> None:
    assert [r["outcome"] for r in rows] == ["missed", "sim_error", "sim_error", "missed", "missed", "missed"][
        :len(rows)]
    unstable, crashed = rows[1], rows[2]
    assert "error" not in unstable   # an instability is the simulation's verdict, not an exception
    assert crashed["error_type"] == "ZeroDivisionError" and crashed["error"] == "planted in the brain"
    # the simulated time reached, not MuJoCo's clock after its reset (a few ms)
    for row in (unstable, crashed):
        assert row["sim_s"] == pytest.approx(PLANTED_AT, abs=0.002), row
        assert row["returned"] is False and row["hit"] is False
    for row in rows[3:]:
        assert row["sim_s"] == pytest.approx(0.1, abs=0.003)


def test_a_trial_that_raises_is_recorded_and_the_batch_goes_on(app, planted_faults, tmp_path):
    out = tmp_path / "run"
    result = run_eval(app, "--trials", "4", "--workers", "1", "--seed", "5", "--out", str(out), *SHORT)
    assert result.exit_code == 0, result.output
    check_planted(trials_without_wall(out))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcomes"]["sim_error"] == 2 and summary["complete"]
    # resume (here: extend the run) finishes it; the crashed trials stay as recorded
    result = run_eval(app, "--trials", "6", "--workers", "1", "--seed", "5", "--out", str(out), *SHORT, "--resume")
    assert result.exit_code == 0, result.output
    assert "4 resumed" in result.output
    check_planted(trials_without_wall(out))
    assert json.loads((out / "summary.json").read_text())["trials"] == 6


def test_a_trial_that_raises_in_a_pool_worker_is_recorded_the_same(app, planted_faults, tmp_path, monkeypatch):
    import multiprocessing

    # fork, not forkserver: the workers are copies of this process, with the planted faults in them
    monkeypatch.setattr(evaluation, "_mp_context", lambda: multiprocessing.get_context("fork"))
    inline, pooled = tmp_path / "inline", tmp_path / "pooled"
    for out, workers in ((inline, "1"), (pooled, "2")):
        result = run_eval(app, "--trials", "6", "--workers", workers, "--seed", "5", "--out", str(out), *SHORT)
        assert result.exit_code == 0, result.output
    check_planted(trials_without_wall(pooled))
    assert trials_without_wall(pooled) == trials_without_wall(inline)



def test_pool_workers_with_a_batch_ahead_compile_the_kernels_at_once(app, tmp_path, monkeypatch):
    """A worker with at least COMPILE_FROM_TRIAL trials ahead switches the kernels on as it starts (not from its
    COMPILE_FROM_TRIAL-th trial); one with fewer does not; the trials are the same either way."""
    import multiprocessing

    from wam_tt import compiled, episode

    # fork: the workers are copies of this process, with the watched switch in them
    monkeypatch.setattr(evaluation, "_mp_context", lambda: multiprocessing.get_context("fork"))
    marks = tmp_path / "switched"
    marks.mkdir()
    switch = compiled.enable

    def watched():
        (marks / str(os.getpid())).touch()
        return switch()

    monkeypatch.setattr(compiled, "enable", watched)
    monkeypatch.setattr(episode, "COMPILE_FROM_TRIAL", 3)
    monkeypatch.setattr(episode, "_trials_started", 10**6)   # no worker reaches its 3rd trial by counting
    runs = {}
    for trials in (4, 6):   # 2 and 3 trials a worker
        out = tmp_path / f"t{trials}"
        result = run_eval(app, "--trials", str(trials), "--workers", "2", "--seed", "5", "--out", str(out), *SHORT)
        assert result.exit_code == 0, result.output
        runs[trials] = trials_without_wall(out), {p.name for p in marks.iterdir()}
    assert runs[4][1] == set()
    assert len(runs[6][1]) == 2 and str(os.getpid()) not in runs[6][1]
    assert runs[6][0][:4] == runs[4][0]

# ----------------------------------------------------------------------------------------------- one run per --out

def test_a_second_run_on_a_busy_directory_is_turned_away(tmp_path):
    out = tmp_path / "busy"
    # far more trials than can finish during the test: the first run is surely busy when the second starts
    args = ["eval", "--trials", "100000", "--workers", "1", "--seed", "9", *SHORT, "--out", str(out)]
    first = subprocess.Popen([*WAM_TT, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        log = out / "trials.jsonl"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and first.poll() is None:
            if log.exists() and log.read_bytes().count(b"\n") >= 2:
                break
            time.sleep(0.02)
        assert first.poll() is None, first.communicate()[1]
        # --resume: without the lock this would be accepted, and both runs would append the same trials
        second = subprocess.run([*WAM_TT, *args, "--resume"], capture_output=True, text=True, timeout=120,
                                check=False)
        assert second.returncode == 2, second.stderr
        assert second.stderr.count("\n") == 1 and "in use by another wam-tt run" in second.stderr, second.stderr
        assert first.poll() is None
    finally:
        first.send_signal(signal.SIGTERM)   # stops like Ctrl-C: the trials so far and their summary
        _, first_err = first.communicate(timeout=120)
    assert first.returncode == 130, first_err
    rows = trials_without_wall(out)
    # every trial once, in order: the file is the first run's alone
    assert len(rows) >= 2 and [r["index"] for r in rows] == list(range(len(rows)))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["trials"] == len(rows) and not summary["complete"]


def test_the_lock_is_released_when_its_holder_dies(tmp_path):
    from wam_tt.fileio import DirectoryBusy, DirectoryLock

    out = tmp_path / "held"
    out.mkdir()
    code = (f"import time; from wam_tt.fileio import DirectoryLock; DirectoryLock({str(out)!r}).acquire(); "
            "print('held', flush=True); time.sleep(60)")
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    with pytest.raises(DirectoryBusy, match=f"pid {holder.pid}"):
        DirectoryLock(out).acquire()
    holder.kill()   # SIGKILL: no clean-up of its own
    holder.wait()
    lock = DirectoryLock(out)
    lock.acquire()
    lock.release()


# ----------------------------------------------------------------------------------------------- resume compares content

def test_resume_notices_a_primitive_or_demonstration_changed_in_place(tmp_path):
    import numpy as np

    from wam_tt import config, episode, learning

    cfg = config.load()
    primitive = tmp_path / "strike.npz"
    start = learning.imitated_primitive(cfg)
    start.save(primitive)
    demo = tmp_path / "demo.npz"
    shipped = episode.load_demonstration(cfg.strategy.demonstration, cfg.robot.model)
    fields = {f.name: getattr(shipped, f.name) for f in dataclasses.fields(shipped)}
    np.savez(demo, **fields)

    def run(out: Path, trials: int, *extra: str) -> subprocess.CompletedProcess:
        return subprocess.run([*WAM_TT, "eval", "--trials", str(trials), "--workers", "1", *SHORT, "--out", str(out),
                               "--set", f"strategy.demonstration='{demo}'", *extra],
                              capture_output=True, text=True, timeout=120, check=False)

    a, b = tmp_path / "a", tmp_path / "b"
    assert run(a, 2, "--primitive", str(primitive)).returncode == 0
    assert run(b, 2).returncode == 0
    before = snapshot(a), snapshot(b)
    # the same paths, other contents
    learning.StrikePrimitive(start.weights * 1.01, start.strike_time, start.target).save(primitive)
    fields["hit_racket_vel"] = fields["hit_racket_vel"] * 1.01
    np.savez(demo, **fields)
    changed_primitive = run(a, 3, "--primitive", str(primitive), "--resume")
    changed_demo = run(b, 3, "--resume")
    for done, needle in ((changed_primitive, "primitive_sha256"), (changed_demo, "demonstration_sha256")):
        assert done.returncode == 2, done.stderr
        assert done.stderr.count("\n") == 1 and needle in done.stderr, done.stderr
    assert (snapshot(a), snapshot(b)) == before


# ----------------------------------------------------------------------------------------------- --workers

@pytest.mark.parametrize("workers", ["0", "-3"])
def test_workers_below_one_is_bad_input(app, workers, tmp_path):
    result = run_eval(app, "--trials", "2", "--workers", workers, "--out", str(tmp_path / "w"), *SHORT)
    assert result.exit_code == 2
    assert result.stderr.count("\n") == 1 and "--workers" in result.stderr, result.stderr
    assert not (tmp_path / "w").exists()


def test_the_pool_has_no_more_workers_than_trials_and_warns_above_the_cores(app, tmp_path):
    many = (os.cpu_count() or 1) + 6
    result = run_eval(app, "--trials", "2", "--workers", str(many), "--out", str(tmp_path / "w"), *SHORT)
    assert result.exit_code == 0, result.output
    assert "on local x2" in result.stdout
    assert result.stderr.startswith("wam-tt: warning: --workers") and f"{os.cpu_count()} cores" in result.stderr
    assert evaluation.make_backend("local", many, None, tasks=2).workers == 2
    assert evaluation.make_backend("local", None, None).workers == os.cpu_count()


def test_a_landing_on_the_target_is_drawn_over_the_target_marker():
    import numpy as np

    from wam_tt import config

    cfg = config.load()
    target = (0.0, 0.685)
    fig = evaluation.landing_figure([record(0, "returned", landing=target, target=target)], cfg)
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(int)
    x, y = fig.axes[0].transData.transform(target)
    r, g, b = image[image.shape[0] - round(y), round(x)]
    # the landing's green (#2ca02c, alpha 0.7) over the target's orange, not the orange cross over the point
    assert g > r + 30, (r, g, b)


def test_the_landing_plot_zooms_on_the_target_with_the_error_circles():
    """Landings a few cm from the target are a dot on the whole table: the second panel shows their spread."""
    import numpy as np
    from matplotlib.patches import Circle

    from wam_tt import config

    target = (0.0, 0.685)
    offsets = [(0.01, 0.0), (0.0, -0.02), (-0.03, 0.0), (0.0, 0.04), (0.05, 0.0)]
    records = [record(i, "returned", landing=(target[0] + dx, target[1] + dy), target=target)
               for i, (dx, dy) in enumerate(offsets)]
    fig = evaluation.landing_figure(records, config.load())
    table, zoom = fig.axes
    errors = [np.hypot(dx, dy) for dx, dy in offsets]
    radii = sorted(p.get_radius() for p in zoom.patches if isinstance(p, Circle))
    assert np.allclose(radii, [np.median(errors), np.percentile(errors, 95)])
    width = np.diff(zoom.get_xlim())[0]
    assert width < 0.2 * np.diff(table.get_xlim())[0]            # a zoom, not the table again
    assert zoom.get_xlim()[0] < target[0] - 0.045 and zoom.get_xlim()[1] > target[0] + 0.045   # every point in it
    assert len(evaluation.landing_figure([record(0, "missed")], config.load()).axes) == 1   # no landing: no zoom


def test_a_recording_that_cannot_be_written_changes_no_result(app, tmp_path):
    """The trial's own record stays (with the recording's error beside it), never a sim_error in its place."""
    out = tmp_path / "run"
    (out / evaluation.RRD_DIR / "trial_00000.rrd").mkdir(parents=True)   # a directory where the file goes
    result = run_eval(app, "--trials", "2", "--workers", "1", "--out", str(out), "--rrd-first", "2", *SHORT)
    assert result.exit_code == 0, result.output
    first, second = trials_without_wall(out)
    assert first["outcome"] != "sim_error" and "recording_error" in first
    assert "recording_error" not in second and (out / evaluation.RRD_DIR / "trial_00001.rrd").stat().st_size > 0
    plain = tmp_path / "plain"
    run_eval(app, "--trials", "1", "--workers", "1", "--out", str(plain), *SHORT)
    assert {k: v for k, v in first.items() if k != "recording_error"} == trials_without_wall(plain)[0]


def test_an_rrd_directory_that_is_a_file_is_one_line(app, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / evaluation.RRD_DIR).write_text("not a directory")
    result = run_eval(app, "--trials", "1", "--workers", "1", "--out", str(out), "--rrd-first", "1", *SHORT)
    assert result.exit_code == 2 and len(result.output.strip().splitlines()) == 1, result.output
    assert sorted(p.name for p in out.iterdir() if p.name != LOCK_FILE) == [evaluation.RRD_DIR]   # nothing written


def test_the_run_names_its_installation_and_what_the_robot_identified_of_it(tmp_path):
    """installation.json: the world's drawn arm (its Coulomb friction) and the robot's own identification of it,
    which must find it (J1-J4 within 15 %: tests/test_friction_id.py has the procedure's bounds)."""
    spec = evaluation.make_spec("launcher", 1, 0)
    evaluation.evaluate(spec, tmp_path, evaluation.LocalBackend(1))
    record = json.loads((tmp_path / evaluation.INSTALLATION_FILE).read_text())
    drawn = np.array(record["truth"]["arm"]["coulomb_nm"])
    identified = np.array(record["robot_state"]["coulomb"])
    assert drawn[:4].min() >= 0.5 and np.allclose(identified[:4], drawn[:4], rtol=0.15)
    assert len(record["truth"]["cameras"]["cameras"]) == 4
    trial = json.loads((tmp_path / evaluation.TRIALS_FILE).read_text().splitlines()[0])
    assert 0.12 <= trial["truth"]["drag_k"] <= 0.14 and "miss_rates" in trial["truth"]


def test_a_replay_run_replays_every_record_once():
    """A replayed trial's seed picks its record (seed modulo the record count); eval's trial i gets the seed that
    picks record i, so N trials of N records replay each once, and `trial --seed` of a line reproduces its ball."""
    spec = evaluation.make_spec("replay", 2704, 3)
    seeds = [seed for _, seed in spec.items(range(2704))]
    replay = Replay(list(spec.ball_states))
    assert [seed % 2704 for seed in seeds] == list(range(2704))
    assert all(replay.sample(seed) is spec.ball_states[i] for i, seed in enumerate(seeds))
    assert len(set(seeds)) == 2704 and all(0 <= seed < 2**63 for seed in seeds)
    # the rest of the seed is still the run's own draw: another run seed gives other worlds for the same records
    other = [seed for _, seed in evaluation.make_spec("replay", 2704, 4).items(range(2704))]
    assert sum(a == b for a, b in zip(seeds, other)) == 0
    assert evaluation.record_seed(2**63 - 1, 2703, 2704) % 2704 == 2703

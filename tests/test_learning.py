"""Learning on the robot (`wam-tt learn`): the strike primitive file, the return, seeds, checkpoints and resume,
the held-out check, and bad input (one line, exit 2)."""

from __future__ import annotations

import json
import os
import socket
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from wam_tt import evaluation, learning
from wam_tt.cli import app
from wam_tt.config import load
from wam_tt.episode import run_trial
from wam_tt.package_data import CONFIGS_DIR
from wam_tt.primitives.power import PoWER
from wam_tt.strategy.strike_primitive import PrimitiveError, StrikePrimitive, load_primitive

SMALL = {"rollouts": 4, "batch": 2, "trials_per_rollout": 1, "heldout": 2}


def _record(hit=False, returned=False, landing=None, target=(0.0, 0.685), speed_error=None, saturation=0.0):
    return {"hit": hit, "returned": returned, "landing_xy": landing, "target_xy": list(target),
            "racket_speed_error": speed_error, "torque_saturation": saturation}


def test_the_trial_return_rewards_hit_return_and_accuracy():
    assert learning.trial_return(_record()) == 0.0
    assert learning.trial_return(_record(hit=True, speed_error=0.0)) == pytest.approx(0.2)
    assert learning.trial_return(_record(hit=True, returned=True, landing=(0.0, 0.685), speed_error=0.0)) == 1.0
    # 0.3 m from the target: the landing term falls to exp(-1/2) of its 0.3
    off = learning.trial_return(_record(hit=True, returned=True, landing=(0.3, 0.685), speed_error=0.0))
    assert off == pytest.approx(0.7 + 0.3 * np.exp(-0.5))
    # penalties, and never below zero (PoWER's weights)
    assert learning.trial_return(_record(hit=True, speed_error=0.5)) == pytest.approx(0.1)
    assert learning.trial_return(_record(hit=True, speed_error=3.0, saturation=0.5)) == 0.0


def test_a_primitive_file_round_trips_and_rejects_bad_files(tmp_path):
    w = np.random.default_rng(0).normal(size=(7, 30))
    path = StrikePrimitive(w, strike_time=0.6, target=(0.1, 0.8)).save(tmp_path / "p.npz", rollouts=12)
    back = load_primitive(path)
    np.testing.assert_array_equal(back.weights, w)
    assert back.strike_time == 0.6 and back.target == (0.1, 0.8)
    with pytest.raises(PrimitiveError, match="does not exist"):
        load_primitive(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_text("not a zip")
    with pytest.raises(PrimitiveError, match="cannot be read"):
        load_primitive(tmp_path / "junk.npz")
    np.savez(tmp_path / "noweights.npz", strike_time=0.5)
    with pytest.raises(PrimitiveError, match="no 'weights'"):
        load_primitive(tmp_path / "noweights.npz")
    with pytest.raises(PrimitiveError, match="7x20"):
        StrikePrimitive(np.zeros((7, 20))).check_shape(7, 30)


def test_the_imitated_primitive_as_a_file_plays_the_same_trial_and_another_shape_does_not():
    # a learned primitive plays alone, on its demonstration: the same trial as that demonstration's strike alone
    cfg = load(overrides=["strategy.library=[]"])
    imitated = learning.imitated_primitive(cfg)
    plain, _ = run_trial(cfg, "launcher", 4)
    same, _ = run_trial(cfg, "launcher", 4, primitive=imitated)
    a, b = plain.to_json(), same.to_json()
    a.pop("wall_s"), b.pop("wall_s")
    assert a == b
    # the shape weights reach the arm: a different shape strikes differently
    other, _ = run_trial(cfg, "launcher", 4, primitive=StrikePrimitive(imitated.weights * 1.5))
    assert other.extra["racket_velocity_at_hit"] != plain.extra["racket_velocity_at_hit"]


def test_the_meta_parameters_reach_the_planner():
    cfg = load()
    imitated = learning.imitated_primitive(cfg)
    result, _ = run_trial(cfg, "launcher", 4, primitive=StrikePrimitive(imitated.weights, target=(0.3, 0.9)))
    assert result.target_xy == [0.3, 0.9]


def test_power_restored_from_its_state_continues_the_same_way():
    a = PoWER(np.zeros(5), 0.5, n_best=3, rng=7)
    for _ in range(4):
        theta = a.ask()
        a.tell(theta, float(np.exp(-np.sum((theta - 1) ** 2))))
    b = PoWER(np.zeros(5), 0.5, n_best=3, rng=99)
    b.restore(a.state())
    for _ in range(3):
        ta, tb = a.ask(), b.ask()
        np.testing.assert_array_equal(ta, tb)
        ret = float(np.exp(-np.sum((ta - 1) ** 2)))
        np.testing.assert_array_equal(a.tell(ta, ret), b.tell(tb, ret))


def test_heldout_seeds_are_never_learning_seeds():
    launcher = learning.make_learn_spec("launcher", 3, heldout=200, rollouts=200, trials_per_rollout=2)
    learned = {launcher.learning_seed(j) for j in range(400)}
    held = {launcher.heldout_seed(i) for i in range(200)}
    assert len(learned) == 400 and len(held) == 200 and not learned & held
    replay = learning.make_learn_spec("replay", 3, heldout=300, rollouts=2000, trials_per_rollout=2)
    n = len(replay.ball_states)
    learned = {replay.learning_seed(j) % n for j in range(4000)}
    held = {replay.heldout_seed(i) % n for i in range(300)}
    assert len(held) == 300 and not learned & held and len(learned) == n - 300


def _files(out: Path) -> dict:
    rollouts = (out / learning.ROLLOUTS_FILE).read_text()
    summary = json.loads((out / learning.SUMMARY_FILE).read_text())
    weights = load_primitive(out / learning.PRIMITIVE_FILE).weights
    heldout = [json.loads(line) for line in (out / learning.HELDOUT_FILE).read_text().splitlines()]
    for rec in heldout:
        rec.pop("wall_s")
    return {"rollouts": rollouts, "summary": summary, "weights": weights.tolist(), "heldout": heldout}


@pytest.fixture(scope="module")
def learned_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("learn") / "run"
    spec = learning.make_learn_spec("launcher", 5, **SMALL)
    result = learning.learn(spec, out, evaluation.LocalBackend(2))
    return spec, out, result


def test_a_learning_run_writes_its_files_and_summary(learned_run):
    spec, out, result = learned_run
    assert not result.interrupted
    s = result.summary
    assert s["rollouts"] == 4 and s["heldout_trials"] == 2
    assert 0.0 <= s["heldout_return_rate_before"] <= 1.0 and 0.0 <= s["heldout_return_rate_after"] <= 1.0
    assert json.loads((out / learning.SUMMARY_FILE).read_text())["rollouts"] == 4
    rows = [json.loads(line) for line in (out / learning.ROLLOUTS_FILE).read_text().splitlines()]
    assert [r["rollout"] for r in rows] == [0, 1, 2, 3] and [r["iteration"] for r in rows] == [0, 0, 1, 1]
    # the rollouts of an iteration play the same learning seeds; the held-out trials the held-out seeds
    assert [r["seeds"] for r in rows] == [[spec.learning_seed(0)]] * 2 + [[spec.learning_seed(1)]] * 2
    held = [json.loads(line) for line in (out / learning.HELDOUT_FILE).read_text().splitlines()]
    assert [h["primitive"] for h in held] == ["before", "before", "after", "after"]
    assert [h["seed"] for h in held] == [spec.heldout_seed(0), spec.heldout_seed(1)] * 2
    # default launcher balls are all playable: no lets, no long balls
    assert s["heldout_before"]["playable"] == 2 and s["heldout_before"]["return_rate_of_playable"]["value"] == (
        s["heldout_return_rate_before"])
    assert (out / learning.CURVE_FILE).stat().st_size > 10_000
    # the learned primitive moved away from the imitated one, and plays through --primitive
    assert not np.allclose(load_primitive(out / learning.PRIMITIVE_FILE).weights,
                           learning.imitated_primitive(spec.cfg).weights)
    run = CliRunner().invoke(app, ["trial", "--seed", "1", "--json", "--primitive", str(out / "primitive.npz")])
    assert run.exit_code == 0, run.output
    assert json.loads(run.output)["outcome"] in evaluation.OUTCOMES


def test_the_same_seed_learns_the_same_with_one_worker(learned_run, tmp_path):
    spec, out, _ = learned_run
    learning.learn(spec, tmp_path / "one", evaluation.LocalBackend(1))
    assert _files(tmp_path / "one") == _files(out)


def test_the_same_seed_learns_the_same_on_ray(learned_run, tmp_path):
    pytest.importorskip("ray", reason="Ray is the [ray] extra: pip install -e '.[ray]'")
    spec, out, _ = learned_run
    learning.learn(spec, tmp_path / "ray", evaluation.RayBackend(2))
    assert _files(tmp_path / "ray") == _files(out)


def test_an_interrupted_run_resumes_to_the_same_result(learned_run, tmp_path):
    spec, out, _ = learned_run

    def stop_after_first(phase, done, total, rows):
        if phase == "learn" and done == 2:
            raise KeyboardInterrupt

    part = learning.learn(spec, tmp_path / "r", evaluation.LocalBackend(2), on_progress=stop_after_first)
    assert part.interrupted and len(part.rollouts) == 2
    assert not (tmp_path / "r" / learning.SUMMARY_FILE).exists()
    rest = learning.learn(spec, tmp_path / "r", evaluation.LocalBackend(2), resume=True)
    assert rest.resumed_from == 2 and not rest.interrupted
    assert _files(tmp_path / "r") == _files(out)


def _one_line_error(run, *fragments):
    assert run.exit_code == 2, run.output
    lines = run.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("wam-tt: error:"), run.output
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def test_bad_learning_input_is_one_line_and_status_2(learned_run, tmp_path):
    _, out, _ = learned_run
    before = _files(out)
    runner = CliRunner()
    small = ["--rollouts", "4", "--batch", "2", "--trials-per-rollout", "1", "--heldout", "2", "--seed", "5"]
    _one_line_error(runner.invoke(app, ["learn", "--out", str(tmp_path / "none"), "--resume", *small]),
                    "no checkpoint")
    _one_line_error(runner.invoke(app, ["learn", "--out", str(out), *small]), "already holds")
    _one_line_error(runner.invoke(app, ["learn", "--out", str(out), "--resume", *small, "--exploration", "0.5"]),
                    "other settings", "exploration")
    _one_line_error(runner.invoke(app, ["learn", "--out", str(tmp_path / "x"), "--rollouts", "0"]), "--rollouts")
    wrong = StrikePrimitive(np.zeros((7, 20))).save(tmp_path / "wrong.npz")
    _one_line_error(runner.invoke(app, ["learn", "--out", str(tmp_path / "y"), "--primitive", str(wrong)]), "7x20")
    with socket.socket() as s:   # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    _one_line_error(runner.invoke(app, ["learn", "--out", str(tmp_path / "z"), *small, "--backend", "ray",
                                        "--address", f"127.0.0.1:{port}"]), "Ray")
    assert not (tmp_path / "z").exists()   # refused before any file was written
    assert _files(out) == before   # nothing of the existing run was touched


def test_a_primitive_file_that_does_not_fit_stops_trial_and_eval_with_one_line(tmp_path):
    runner = CliRunner()
    wrong = StrikePrimitive(np.zeros((6, 30))).save(tmp_path / "wrong.npz")
    _one_line_error(runner.invoke(app, ["trial", "--primitive", str(wrong)]), "6x30", "7x30")
    _one_line_error(runner.invoke(app, ["trial", "--primitive", str(tmp_path / "missing.npz")]), "does not exist")
    _one_line_error(runner.invoke(app, ["eval", "--trials", "2", "--out", str(tmp_path / "ev"),
                                        "--primitive", str(wrong)]), "6x30")
    assert not (tmp_path / "ev").exists()


def test_learning_recovers_a_strike_too_short_to_return_the_ball(tmp_path):
    """Where the return depends on θ, PoWER finds it: a 0.25 s strike sends every launcher ball out (racket
    speed error ~90 %); learning the meta-parameters lengthens it until the held-out balls come back."""
    spec = learning.make_learn_spec("launcher", 0, CONFIGS_DIR / "mpi_plane.toml",
                                    overrides=["strategy.strike_time=0.25"], rollouts=20, batch=10,
                                    trials_per_rollout=1, heldout=10, meta=True)
    result = learning.learn(spec, tmp_path / "short", evaluation.LocalBackend(2))
    s = result.summary
    assert s["heldout_return_rate_before"] <= 0.1
    assert s["heldout_return_rate_after"] >= s["heldout_return_rate_before"] + 0.5
    assert load_primitive(tmp_path / "short" / learning.PRIMITIVE_FILE).strike_time > 0.3


def test_a_rewritten_primitive_file_is_read_again(tmp_path):
    from wam_tt.episode import configured_primitive

    path = tmp_path / "p.npz"
    StrikePrimitive(np.zeros((7, 30)), strike_time=0.5).save(path)
    assert configured_primitive(str(path)).strike_time == 0.5
    StrikePrimitive(np.zeros((7, 30)), strike_time=0.6).save(path)
    os.utime(path, ns=(path.stat().st_atime_ns, path.stat().st_mtime_ns + 10**9))  # a coarse clock still sees it
    assert configured_primitive(str(path)).strike_time == 0.6


def test_a_learning_run_on_a_directory_in_use_is_turned_away(learned_run):
    from wam_tt.fileio import DirectoryLock

    _, out, _ = learned_run
    before = _files(out)
    small = ["--rollouts", "6", "--batch", "2", "--trials-per-rollout", "1", "--heldout", "2", "--seed", "5"]
    lock = DirectoryLock(out)
    lock.acquire()   # as a running `wam-tt learn` (or eval) on this directory holds it
    try:
        run = CliRunner().invoke(app, ["learn", "--out", str(out), "--resume", *small])
    finally:
        lock.release()
    _one_line_error(run, "in use by another wam-tt run", f"pid {os.getpid()}")
    assert _files(out) == before


def test_learning_settings_hold_the_demonstration_content(tmp_path):
    import dataclasses

    from wam_tt import episode

    cfg = load()
    shipped = episode.load_demonstration(cfg.strategy.demonstration, cfg.robot.model)
    fields = {f.name: getattr(shipped, f.name) for f in dataclasses.fields(shipped)
              if getattr(shipped, f.name) is not None}
    paths = []
    for name, scale in (("a.npz", 1.0), ("b.npz", 1.01)):
        np.savez(tmp_path / name, **{**fields, "hit_racket_vel": fields["hit_racket_vel"] * scale})
        paths.append(tmp_path / name)
    same = [learning.make_learn_spec("launcher", 0, overrides=[f"strategy.demonstration='{paths[0]}'"], **SMALL),
            learning.make_learn_spec("launcher", 0, overrides=[f"strategy.demonstration='{paths[0]}'"], **SMALL)]
    other = learning.make_learn_spec("launcher", 0, overrides=[f"strategy.demonstration='{paths[1]}'"], **SMALL)
    assert same[0].settings()["demonstration_sha256"] == same[1].settings()["demonstration_sha256"]
    assert other.settings()["demonstration_sha256"] != same[0].settings()["demonstration_sha256"]

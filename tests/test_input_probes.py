"""Input that used to pass validation and then crash or lie: each probe ends in one line naming the key, file,
field or record, and exit status 2.

The probes run through the real command line (typer's CliRunner in-process, and a few in a subprocess for the
real exit status and stderr); the loaders behind them are tested directly too.
"""

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from wam_tt import evaluation
from wam_tt.cli import app
from wam_tt.config import MAX_BALL_SPEED, MAX_BALL_SPIN, Config, load
from wam_tt.episode import DEFAULT_BALL_STATES
from wam_tt.package_data import PACKAGE_DIR
from wam_tt.strategy import demonstration
from wam_tt.strategy.strike_primitive import PrimitiveError, load_primitive
from wam_tt.world.launcher import BallState, BallStateError, impossible, load_ball_states, unplayable

DEMO = PACKAGE_DIR / "models" / "demos" / "forehand.npz"
SERVES = json.loads(DEFAULT_BALL_STATES.read_text())
SHORT = ["--set", "trial.duration=0.05"]


def _refused(result, *fragments):
    """Exit status 2, one line on stderr naming every fragment, nothing on stdout, no traceback."""
    assert result.exit_code == 2, (result.exit_code, result.output, result.exception)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert all(f in lines[0] for f in fragments), (fragments, lines[0])
    assert not result.stdout.strip() and "Traceback" not in result.output


def _invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


# ----------------------------------------------------------------------------------------------- configuration

@pytest.mark.parametrize(("override", "key"), [
    ("table.height=0.02", "table.height"),
    ("launcher.position_min=[-0.15, 1.57, 0.05]", "launcher.position_min"),
    ("robot.rest_posture=[0, 0, 0, 0, 0, 0]", "robot.rest_posture"),
    ("robot.kp=[1, 1, 1, 1, 1, 1]", "robot.kp"),
    ("robot.rest_posture=[0.98, -0.88, -0.84, 3.5, -1.19, 0.11, 0.49]", "wam_j4"),
    ("physics.gravity=1000", "physics.gravity"),
    ("physics.contact_stiffness=1e6", "physics.contact_stiffness"),
    ("perception.render_width=4096", "perception.render_width"),
])
def test_config_values_that_crashed_the_scene_or_the_trial_are_refused(override, key):
    _refused(_invoke("trial", "--set", override, *SHORT), key)
    _refused(_invoke("scene", "--out", "unused.xml", "--set", override), key)


# ----------------------------------------------------------------------------------------------- primitive files

def _primitive_probes(tmp: Path) -> list[tuple[Path, str]]:
    """(file, the field or fault its message must name)."""
    w = np.zeros((7, 30))
    probes = []

    def save(name, fault, **fields):
        np.savez(tmp / name, **fields)
        probes.append((tmp / name, fault))

    save("string_weights.npz", "'weights'", weights=np.full((7, 30), "a"))
    save("nan_weights.npz", "'weights'", weights=np.full((7, 30), np.nan))
    save("flat_weights.npz", "'weights'", weights=np.zeros(30))
    save("array_strike_time.npz", "'strike_time'", weights=w, strike_time=np.array([0.4, 0.5]))
    save("string_strike_time.npz", "'strike_time'", weights=w, strike_time="fast")
    save("nan_strike_time.npz", "'strike_time'", weights=w, strike_time=np.nan)
    save("string_target.npz", "'target'", weights=w, target=np.array(["x", "y"]))
    save("three_target.npz", "'target'", weights=w, target=np.zeros(3))
    save("string_format.npz", "'format'", format="one", weights=w)
    save("array_format.npz", "'format'", format=[1, 2], weights=w)
    save("no_weights.npz", "'weights'", strike_time=0.5)
    np.save(tmp / "plain.npy", w)
    probes.append((tmp / "plain.npy", ".npy"))
    (tmp / "empty.npz").write_bytes(b"")
    probes.append((tmp / "empty.npz", "empty"))
    (tmp / "text.npz").write_text("weights = 1")
    probes.append((tmp / "text.npz", "not a zip"))
    with zipfile.ZipFile(tmp / "junk_member.npz", "w") as z:
        z.writestr("weights.npy", b"junk")
    probes.append((tmp / "junk_member.npz", "'weights'"))
    return probes


def test_bad_primitive_files_raise_one_line_naming_file_and_field(tmp_path):
    for path, fault in _primitive_probes(tmp_path):
        with pytest.raises(PrimitiveError) as err:
            load_primitive(path)
        message = str(err.value)
        assert path.name in message and fault in message and "\n" not in message, message


def test_bad_primitive_files_end_the_command_in_one_line(tmp_path):
    for path, fault in _primitive_probes(tmp_path):
        _refused(_invoke("trial", "--primitive", path, *SHORT), path.name, fault)
    path, fault = _primitive_probes(tmp_path)[0]
    _refused(_invoke("trial", "--set", f'strategy.primitive="{path}"', *SHORT), "strategy.primitive", fault)
    _refused(_invoke("eval", "--trials", "1", "--out", tmp_path / "out", "--primitive", path, *SHORT), fault)
    assert not (tmp_path / "out" / "trials.jsonl").exists()


# ----------------------------------------------------------------------------------------------- demonstrations

def _demonstration_probes(tmp: Path) -> list[tuple[Path, str]]:
    good = dict(np.load(DEMO))
    probes = []

    def save(name, fault, **change):
        fields = {**good, **change}
        fields = {k: v for k, v in fields.items() if v is not None}
        np.savez(tmp / name, **fields)
        probes.append((tmp / name, fault))

    q = good["q"].copy()
    q[100, 3] = np.nan
    save("nan_q.npz", "'q'", q=q)
    save("no_racket_velocity.npz", "'hit_racket_vel'", hit_racket_vel=None)
    save("no_time.npz", "'t'", t=None)
    save("six_joints.npz", "6 joints", q=good["q"][:, :6], qd=good["qd"][:, :6], qdd=good["qdd"][:, :6])
    save("short_qd.npz", "'qd'", qd=good["qd"][:-1])
    save("string_hit_time.npz", "'hit_time'", hit_time="soon")
    save("array_hit_time.npz", "'hit_time'", hit_time=np.array([0.9, 1.0]))
    t = good["t"].copy()
    t[5] = t[4]
    save("repeated_time.npz", "'t'", t=t)
    save("four_phases.npz", "'phase_times'", phase_times=good["phase_times"][:4])
    q = good["q"].copy()
    q[:, 1] += 3.0
    save("out_of_range.npz", "wam_j2", q=q)
    (tmp / "not_zip.npz").write_text("q = 1")
    probes.append((tmp / "not_zip.npz", "not a zip"))
    return probes


def test_the_shipped_demonstrations_load_and_fit_the_arm():
    from wam_tt.config import arm_joints

    for name in ("forehand_mpi.npz", *(Path(p).name for p in Config().strategy.library)):
        demo = demonstration.load(DEMO.parent / name, arm_joints("wam"))
        assert demo.q.shape == (len(demo.t), 7)


def test_bad_demonstration_files_raise_one_line_naming_file_and_field(tmp_path):
    from wam_tt.config import arm_joints

    for path, fault in _demonstration_probes(tmp_path):
        with pytest.raises(demonstration.DemonstrationError) as err:
            demonstration.load(path, arm_joints("wam"))
        message = str(err.value)
        assert path.name in message and fault in message and "\n" not in message, message


def test_bad_demonstration_files_end_the_command_in_one_line(tmp_path):
    for path, fault in _demonstration_probes(tmp_path):
        _refused(_invoke("trial", "--set", f'strategy.demonstration="{path}"', *SHORT),
                 "strategy.demonstration", path.name, fault)


# ----------------------------------------------------------------------------------------------- ball states

def _states_file(tmp: Path, name: str, **change) -> Path:
    """Two real serves, the second changed: the message must name record 1."""
    path = tmp / name
    path.write_text(json.dumps([SERVES[0], {**SERVES[1], **change}]))
    return path


IMPOSSIBLE = [
    ({"pos_z": -0.9}, "in the floor"),
    ({"pos_x": 0.0, "pos_y": 0.5, "pos_z": -0.01}, "table top"),
    ({"pos_x": 0.3, "pos_y": -1.0, "pos_z": 0.005}, "table top"),   # 5 mm above the surface: the ball is 20 mm
    ({"pos_x": 0.0, "pos_y": 0.0, "pos_z": 0.1}, "net"),
    ({"vel_y": -1000.0}, "speed"),
    ({"w_vel_x": 1e6}, "spin"),
]


@pytest.mark.parametrize(("change", "fault"), IMPOSSIBLE)
def test_impossible_ball_states_are_refused_naming_the_record(tmp_path, change, fault):
    path = _states_file(tmp_path, "states.json", **change)
    with pytest.raises(BallStateError) as err:
        load_ball_states(path, Config())
    assert "states.json" in str(err.value) and "record 1" in str(err.value) and fault in str(err.value)
    _refused(_invoke("trial", "--scenario", "replay", "--ball-states", path), "record 1", fault)


def test_the_bounds_leave_every_real_serve_possible_and_playable():
    """Ground truth: 2,704 balls measured in the real world are all possible, and all were served to a receiver
    at the robot's end. The speed and spin bounds keep their margin over the fastest of them."""
    cfg = Config()
    states = load_ball_states(DEFAULT_BALL_STATES, cfg)
    assert len(states) == len(SERVES) == 2704
    assert not any(unplayable(s, cfg) for s in states)
    assert max(np.linalg.norm(s.vel) for s in states) * 4 < MAX_BALL_SPEED
    assert max(np.linalg.norm(s.spin) for s in states) * 9 < MAX_BALL_SPIN


def test_a_ball_resting_on_the_table_is_possible():
    cfg = Config()
    on_table = BallState(pos=np.array([0.3, -1.0, cfg.table.height + cfg.ball.radius]), vel=np.zeros(3),
                         spin=np.zeros(3))
    assert impossible(on_table, cfg) is None


@pytest.mark.parametrize(("change", "reason"), [
    ({"vel_y": 5.0}, "toward the robot"),
    ({"pos_y": -2.3, "vel_y": -3.0}, "behind the robot's hitting plane"),
])
def test_possible_but_unplayable_balls_are_flagged_not_counted_as_misses(tmp_path, change, reason):
    """End to end through `eval`: the flagged trial is in the records, and out of the playable balls."""
    path = _states_file(tmp_path, "states.json", **change)
    out = tmp_path / "out"
    result = _invoke("eval", "--scenario", "replay", "--ball-states", path, "--trials", "2", "--workers", "1",
                     "--out", out, "--set", "trial.duration=1.0")
    assert result.exit_code == 0, result.output
    records = sorted((json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()),
                     key=lambda r: r["index"])
    assert records[0]["unplayable"] is None and reason in records[1]["unplayable"]
    assert not records[1]["returned"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["unplayable"] == 1 and summary["playable"] == 1 - bool(records[0]["long_ball"])
    # the printout says why the playable balls are fewer than the trials
    assert "1 could not be played" in result.output and f"{summary['playable']} playable balls" in result.output


def test_summary_leaves_unplayable_trials_out_of_the_playable_return_rate():
    returned = {"outcome": "returned", "hit": True, "returned": True, "landing_xy": None, "target_xy": [0, 0],
                "sim_s": 1.0, "wall_s": 0.1, "net_before_hit": False, "long_ball": False, "unplayable": None}
    flagged = {**returned, "outcome": "missed", "hit": False, "returned": False,
               "unplayable": "does not come toward the robot"}
    s = evaluation.summarize([returned, flagged])
    assert s["unplayable"] == 1 and s["playable"] == 1 and s["return_rate_of_playable"]["value"] == 1.0


# ----------------------------------------------------------------------------------------------- the real process

def _run(*args, cwd):
    return subprocess.run([sys.executable, "-c", "from wam_tt.cli import main; main()", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, check=False, timeout=300)


@pytest.mark.parametrize("args", [
    ("scene", "--out", "scene.xml", "--set", "table.height=0.025"),
    ("trial", "--set", "launcher.position_min=[-0.15, 1.57, 0.1]"),
    ("trial", "--set", "robot.kd=[1, 2, 3, 4, 5, 6]"),
])
def test_in_a_real_process_the_status_is_2_and_stderr_one_line(tmp_path, args):
    run = _run(*args, cwd=tmp_path)
    assert run.returncode == 2 and not run.stdout, (run.returncode, run.stdout, run.stderr)
    assert len(run.stderr.strip().splitlines()) == 1 and args[-1].split("=")[0] in run.stderr, run.stderr
    assert not (tmp_path / "scene.xml").exists()


def test_bad_input_leaves_results_already_written_untouched(tmp_path):
    out = tmp_path / "out"
    first = _invoke("eval", "--trials", "1", "--workers", "1", "--out", out, "--set", "trial.duration=0.2")
    assert first.exit_code == 0, first.output
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    bad = _states_file(tmp_path, "fast.json", vel_y=-1000.0)
    _refused(_invoke("eval", "--scenario", "replay", "--ball-states", bad, "--trials", "2", "--out", out,
                     "--resume", "--set", "trial.duration=0.2"), "record 1")
    _refused(_invoke("eval", "--trials", "2", "--out", out, "--resume", "--set", "table.height=0.02"),
             "table.height")
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    assert load(out / "config.toml") == load(overrides=["trial.duration=0.2"])

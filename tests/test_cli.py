"""The command-line contract of DESIGN.md: trial JSON, scene export, and bad input -> one line, exit 2."""

import json
import subprocess
import sys

import mujoco
import pytest

TRIAL_KEYS = {"seed", "scenario", "outcome", "hit", "returned", "landing_xy", "target_xy", "hit_time_s",
              "racket_velocity_error", "prediction_error_m", "sim_s", "wall_s"}


def wam_tt(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "wam_tt.cli", *args], capture_output=True, text=True, cwd=cwd, check=False,
                          timeout=300)


@pytest.mark.parametrize("scenario", ["launcher", "hanging", "replay"])
def test_trial_prints_the_json_of_the_contract(scenario):
    run = wam_tt("trial", "--scenario", scenario, "--seed", "3", "--json")
    assert run.returncode == 0, run.stderr
    data = json.loads(run.stdout.strip().splitlines()[-1])
    assert TRIAL_KEYS <= set(data)
    assert data["seed"] == 3 and data["scenario"] == scenario
    assert data["outcome"] in {"returned", "hit", "missed", "net", "out", "sim_error"}
    assert isinstance(data["hit"], bool) and data["returned"] == (data["outcome"] == "returned")
    assert data["sim_s"] > 0.5 and data["wall_s"] > 0


def test_trial_is_a_pure_function_of_config_and_seed():
    a = json.loads(wam_tt("trial", "--seed", "11", "--json").stdout)
    b = json.loads(wam_tt("trial", "--seed", "11", "--json").stdout)
    a.pop("wall_s"), b.pop("wall_s")
    assert a == b


def test_scene_export_loads_in_plain_mujoco(tmp_path):
    out = tmp_path / "scene.xml"
    run = wam_tt("scene", "--out", str(out))
    assert run.returncode == 0, run.stderr
    model = mujoco.MjModel.from_xml_path(str(out))
    for i in range(1, 8):
        assert model.joint(f"wam_j{i}").type == mujoco.mjtJoint.mjJNT_HINGE
        assert model.actuator(f"wam_m{i}").trnid[0] == model.joint(f"wam_j{i}").id
    assert model.jnt_type[model.body("ball").jntadr[0]] == mujoco.mjtJoint.mjJNT_FREE
    for geom in ("ball", "racket", "table", "net", "floor"):
        model.geom(geom)


@pytest.mark.parametrize(("args", "needle"), [
    (["trial", "--set", "table.cor=1.5"], "table.cor"),
    (["trial", "--set", "racket.cor=0"], "racket.cor"),
    (["trial", "--set", "physics.timestep=-1"], "physics.timestep"),
    (["trial", "--set", "hanging.string_length=-0.2"], "hanging.string_length"),
    (["trial", "--set", "nonsense.key=3"], "nonsense"),
    (["trial", "--set", "physics.timestep=fast"], "physics.timestep"),
    (["trial", "--config", "no/such/file.toml"], "file.toml"),
    (["trial", "--scenario", "replay", "--ball-states", "no/such/states.json"], "states.json"),
    (["trial", "--scenario", "tennis"], "tennis"),
    (["scene", "--out", "x.xml", "--set", "table.width=0"], "table.width"),
])
def test_bad_input_is_one_line_and_exit_2(args, needle, tmp_path):
    run = wam_tt(*args, cwd=tmp_path)
    assert run.returncode == 2
    lines = [line for line in run.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and needle in lines[0], run.stderr
    assert "Traceback" not in run.stderr


def test_malformed_ball_state_file_is_one_line_and_exit_2(tmp_path):
    bad = tmp_path / "serves.json"
    bad.write_text('[{"pos_x": 1}]')
    run = wam_tt("trial", "--scenario", "replay", "--ball-states", str(bad))
    assert run.returncode == 2 and "serves.json" in run.stderr and len(run.stderr.strip().splitlines()) == 1


def test_scene_export_does_not_clobber_on_bad_input(tmp_path):
    out = tmp_path / "scene.xml"
    out.write_text("<mujoco/>")
    run = wam_tt("scene", "--out", str(out), "--set", "table.cor=2")
    assert run.returncode == 2 and out.read_text() == "<mujoco/>"

"""The friction identification run (robot/friction_id.py, installation.py): the brain's own slow sweeps, in a world
whose arm is drawn, find the friction MuJoCo's joints really have; it finds none in the world the brain believes;
the state it leaves is one per installation and the same on every worker (that the Brain acts on it:
tests/test_honesty_dynamic.py)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from wam_tt import belief, config, installation
from wam_tt.config import LauncherConfig, TrialConfig
from wam_tt.world import arm_truth
from wam_tt.world import scene as scene_mod
from wam_tt.world.sim import World
from wam_tt.world.truth import Truth

#: relative bound on the shoulder and elbow (J1-J4, 0.5-2 N m) and absolute bound on the wrist (J5-J7,
#: 0.05-0.3 N m, where 15 % would be below a hundredth of a N m); measured worst: 5 % and 0.005 N m
RELATIVE_BOUND, WRIST_BOUND = 0.15, 0.02


def realistic(installation_seed: int) -> config.Config:
    return config.load(overrides=["realism.profile=realistic", f"realism.installation={installation_seed}"])


def true_friction_loss(cfg: config.Config) -> np.ndarray:
    """The dry friction MuJoCo's arm joints have in the installation's world (what the physics acts with)."""
    scene = scene_mod.build(cfg)
    world = World(cfg, scene, truth=Truth(arm=arm_truth.draw(cfg, 0)))
    return world.model.dof_frictionloss[scene.arm_dof].copy()


@pytest.mark.parametrize("installation_seed", [0, 3])
def test_the_identified_coulomb_friction_is_the_joints_true_one(installation_seed):
    # every arm source is on (inertials, racket, encoders without velocity, delay, torque constants)
    cfg = realistic(installation_seed)
    truth = true_friction_loss(cfg)
    assert truth[:4].min() >= 0.5 and truth[4:].min() >= 0.05   # the drawn friction is there to be found
    found = np.array(installation.robot_state(cfg).coulomb)
    np.testing.assert_array_less(np.abs(found[:4] - truth[:4]), RELATIVE_BOUND * truth[:4])
    np.testing.assert_array_less(np.abs(found[4:] - truth[4:]), WRIST_BOUND)


def test_the_world_the_robot_believes_has_no_friction_to_find():
    cfg = config.load(overrides=["realism.profile=ideal"])
    assert true_friction_loss(cfg).max() == 0.0
    np.testing.assert_array_less(np.abs(installation.robot_state(cfg).coulomb), 0.01)


def test_one_state_per_installation():
    cfg = realistic(3)
    state = installation.robot_state(cfg)
    # what a trial does not change (its ball source, its length) leaves the installation's run as it was
    other_trials = cfg.replace(launcher=LauncherConfig(spin_max=(30.0, 10.0, 10.0)), trial=TrialConfig(duration=1.0))
    assert installation.robot_state(other_trials) is state
    assert installation.robot_state(realistic(0)).coulomb != state.coulomb
    # and a robot that does not identify its friction keeps none
    unidentified = cfg.replace(robot=dataclasses.replace(cfg.robot, friction_identification=False))
    assert installation.robot_state(unidentified) == belief.RobotState()


def test_a_trial_after_identification_is_the_same_on_one_and_two_workers(tmp_path):
    from wam_tt.cli import app

    rows = {}
    for name, extra in (("w1", ["--workers", "1"]), ("w2", ["--workers", "2"])):
        out = tmp_path / name
        result = CliRunner().invoke(app, ["eval", "--trials", "2", "--seed", "4", "--out", str(out),
                                          "--set", "realism.installation=3", *extra])
        assert result.exit_code == 0, result.output
        rows[name] = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
        for row in rows[name]:
            row.pop("wall_s")
    assert rows["w1"] == rows["w2"]
    assert all(row["hit"] for row in rows["w1"])

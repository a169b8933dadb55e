"""What a trial builds once per process and what it builds afresh (episode, strategy.brain).

A batch worker builds the compiled scene and the brain's Pinocchio model once per configuration and shares them
between its trials; nothing a trial leaves in them may change the next trial.
"""

from __future__ import annotations

import numpy as np

from wam_tt import belief, config
from wam_tt.episode import load_demonstration, run_trial
from wam_tt.strategy.brain import Brain


def _brain(cfg):
    return Brain(belief.of(cfg), load_demonstration(cfg.strategy.demonstration, cfg.robot.model))


def test_brains_of_one_arm_share_one_robot_model_and_another_mount_gets_its_own():
    cfg = config.load(None, [])
    first, second = _brain(cfg), _brain(cfg)
    assert first.robot is second.robot
    moved = _brain(config.load(None, ["robot.mount_pos=[0.1, -1.8, 1.67]"]))
    assert moved.robot is not first.robot
    # the moved model is the moved arm: its racket is 0.1 m further along x at the same posture
    q = np.array(cfg.robot.rest_posture)
    np.testing.assert_allclose(moved.robot.racket_pose(q)[0] - first.robot.racket_pose(q)[0], [0.1, 0.0, 0.0],
                               atol=1e-12)


def test_a_trial_gives_the_same_result_whatever_trials_ran_before_it_in_the_process():
    cfg = config.load(None, ["trial.duration=1.3"])
    alone = run_trial(cfg, "launcher", 5)[0].to_json()
    run_trial(cfg, "launcher", 6)
    run_trial(cfg, "hanging", 1)
    again = run_trial(cfg, "launcher", 5)[0].to_json()
    alone.pop("wall_s")
    again.pop("wall_s")
    assert again == alone and alone["hit"]


def test_a_process_compiles_its_kernels_from_its_20th_trial_with_the_same_result(monkeypatch):
    """The 19th trial of a process runs the kernels as Python, the 20th switches them on (where numba is
    installed), and the trial is the same either way."""
    import importlib.util

    from wam_tt import compiled, episode

    cfg = config.load()
    was_active = compiled.active()
    compiled.disable()
    monkeypatch.setattr(episode, "_trials_started", episode.COMPILE_FROM_TRIAL - 2)
    try:
        before, _ = run_trial(cfg, "launcher", 3)
        assert not compiled.active()
        after, _ = run_trial(cfg, "launcher", 3)
        assert compiled.active() == (importlib.util.find_spec("numba") is not None)
    finally:
        if not was_active:
            compiled.disable()
    assert {**before.to_json(), "wall_s": 0} == {**after.to_json(), "wall_s": 0}

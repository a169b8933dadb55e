"""The brain is built from the configuration, value by value: its ball model, its planner and its stages.

Each configured value is set away from its default, and to a value no other key has, so that a value copied from
the wrong key, or a default of the code's own standing in for the configured one, shows.
"""

from __future__ import annotations

import dataclasses

import pytest

from wam_tt import ballistics, belief, config
from wam_tt.episode import load_demonstration
from wam_tt.strategy.brain import Brain
from wam_tt.strategy.hitting import HittingParams
from wam_tt.strategy.supervisor import SupervisorParams

# BallModel field -> the configuration key it stands for
BALL_MODEL_KEYS = {
    "radius": "ball.radius", "mass": "ball.mass", "drag_k": "ball.drag_k", "magnus": "ball.magnus",
    "gravity": "physics.gravity", "air_density": "physics.air_density",
    "table_height": "table.height", "table_length": "table.length", "table_width": "table.width",
    "table_cor": "table.cor", "table_friction": "table.friction", "racket_cor": "racket.cor",
}
BALL_MODEL_VALUES = {
    "ball.radius": 0.0205, "ball.mass": 0.00275, "ball.drag_k": 0.141, "ball.magnus": 0.0081,
    "physics.gravity": 9.79, "physics.air_density": 1.17, "table.height": 0.755, "table.length": 2.71,
    "table.width": 1.51, "table.cor": 0.905, "table.friction": 0.23, "racket.cor": 0.81,
}
# strategy keys of the planner and the stages -> values away from the defaults and from each other
STRATEGY_VALUES = {
    "plane_y": -1.93, "target": (0.07, 0.71), "landing_time": 0.83, "net_clearance": 0.047,
    "max_racket_speed": 6.3, "max_joint_speed": 6.7, "min_time_to_hit": 0.16,
    "strike_time": 0.46, "min_strike_time": 0.26, "follow_through_time": 0.27, "return_time": 1.04,
    "freeze_before_hit": 0.021, "goal_filter_time": 0.043, "max_start_speed": 4.2,
    "min_swing_back_time": 0.31, "min_reaim_time": 0.155, "generator": "seds", "max_swing_speed": 10.5,
    "max_swing_accel": 190.0, "strike_clearance": 0.027,
}


def _get(cfg: config.Config, key: str):
    section, name = key.split(".")
    return getattr(getattr(cfg, section), name)


def test_every_ball_model_field_is_the_configured_value():
    cfg = config.load(overrides=[config.override(k, v) for k, v in BALL_MODEL_VALUES.items()])
    for key, value in BALL_MODEL_VALUES.items():
        assert _get(cfg, key) == value   # the overrides took
    model = ballistics.from_config(cfg)
    names = {f.name for f in dataclasses.fields(model)}
    unmapped = names - set(BALL_MODEL_KEYS) - {"buoyancy"}
    assert not unmapped, f"BallModel fields with no configuration key in this test: {sorted(unmapped)}"
    for name, key in BALL_MODEL_KEYS.items():
        assert getattr(model, name) == _get(cfg, key), f"BallModel.{name} is not {key}"
    # the world's ball floats in air (the scene's gravcomp): so does the model's
    assert model.buoyancy is True
    assert model.effective_gravity < cfg.physics.gravity


def test_the_brains_ball_model_is_built_from_the_configuration():
    cfg = config.load(overrides=[config.override(k, v) for k, v in BALL_MODEL_VALUES.items()])
    brain = Brain(belief.of(cfg), load_demonstration(cfg.strategy.demonstration, cfg.robot.model))
    expected = ballistics.from_config(cfg)
    # the planner and the filter predict with the very model of the configuration
    assert brain.ball_model == expected
    assert brain.planner.model == expected
    assert brain.tracker.filter.model == expected


def test_planner_and_stages_have_no_tunables_of_their_own():
    """Every tunable has one source, the configuration: the parameter classes have no defaults to drift from it."""
    with pytest.raises(TypeError):
        HittingParams()
    with pytest.raises(TypeError):
        SupervisorParams()
    strategy = {f.name for f in dataclasses.fields(config.StrategyConfig)}
    for cls in (HittingParams, SupervisorParams):
        assert {f.name for f in dataclasses.fields(cls)} <= strategy


def test_the_brains_planner_and_stages_use_every_configured_value():
    cfg = config.load(overrides=[config.override(f"strategy.{k}", list(v) if isinstance(v, tuple) else v)
                                 for k, v in STRATEGY_VALUES.items()])
    brain = Brain(belief.of(cfg), load_demonstration(cfg.strategy.demonstration, cfg.robot.model))
    used = {}
    for params in (brain.planner.params, brain.supervisor.params):
        for f in dataclasses.fields(params):
            used[f.name] = getattr(params, f.name)
    assert set(used) == set(STRATEGY_VALUES)
    for name, value in STRATEGY_VALUES.items():
        assert used[name] == (value if isinstance(value, str) else pytest.approx(value)), name

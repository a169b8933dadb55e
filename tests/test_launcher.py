"""Ball sources: the parametric gun and the replay of real ball states."""

import json

import mujoco
import numpy as np
import pytest

from wam_tt.config import Config, load
from wam_tt.episode import DEFAULT_BALL_STATES
from wam_tt.package_data import PACKAGE_DIR
from wam_tt.world.launcher import BallStateError, Launcher, Replay, load_ball_states
from wam_tt.world.sim import World


def test_sampling_depends_only_on_the_seed_and_stays_in_range():
    cfg = Config().launcher
    a, b = Launcher(cfg), Launcher(cfg)
    for seed in range(50):
        s1, s2 = a.sample(seed), b.sample(seed)
        assert np.array_equal(s1.pos, s2.pos) and np.array_equal(s1.vel, s2.vel)
        assert np.array_equal(s1.spin, s2.spin)
        assert np.all(s1.pos >= cfg.position_min) and np.all(s1.pos <= cfg.position_max)
        assert np.all(s1.vel >= cfg.velocity_min) and np.all(s1.vel <= cfg.velocity_max)
        assert np.all(s1.spin >= cfg.spin_min) and np.all(s1.spin <= cfg.spin_max)
    assert not np.array_equal(a.sample(1).vel, a.sample(2).vel)
    # order of calls does not matter: a trial's ball is its own
    assert np.array_equal(Launcher(cfg).sample(7).vel, a.sample(7).vel)


def _touches(geom_pairs, a, b):
    return bool((((geom_pairs[:, 0] == a) & (geom_pairs[:, 1] == b))
                 | ((geom_pairs[:, 1] == a) & (geom_pairs[:, 0] == b))).any())


@pytest.mark.parametrize("config_file", [None, "fast_topspin.toml"])
def test_launcher_balls_bounce_once_on_the_robot_half_and_reach_the_hitting_area(config_file):
    """Ground truth from MuJoCo: like the MPI ball gun, balls clear the net, bounce once on the robot's half
    and arrive behind the table (y = -2.22, where the MPI setup hits them) at a height an arm can reach.
    So do the fast topspin balls that learning is shown on (configs/fast_topspin.toml): 13-13.5 m/s. (The arm is
    mounted as the MPI setup has it, out of the balls' way with its joints at zero.)"""
    mpi = PACKAGE_DIR / "configs" / "mpi_plane.toml"
    cfg = load([mpi, PACKAGE_DIR / "configs" / config_file] if config_file else mpi)
    if config_file:
        assert 13.0 <= np.linalg.norm(cfg.launcher.velocity_min[1:]) and cfg.launcher.spin_min[0] >= 90
    world = World(cfg)
    m, d = world.model, world.data
    ids = world.scene.geom_ids
    ball, table, net = ids["ball"], ids["table"], ids["net"]
    launcher, good, n = Launcher(cfg.launcher), 0, 40
    for seed in range(n):
        world.reset(launcher.sample(seed), np.zeros(7))
        bounces, touching, touched_net, height = [], False, False, None
        for _ in range(2000):
            mujoco.mj_step(m, d)
            g = d.contact.geom[:d.ncon]
            now = _touches(g, ball, table)
            touched_net |= _touches(g, ball, net)
            pos = world.ball_truth().pos
            if now and not touching:
                bounces.append(pos[1])
            touching = now
            if pos[1] < -2.22:
                height = pos[2]
                break
        if not touched_net and len(bounces) == 1 and -1.37 < bounces[0] < 0 and height and 0.3 < height < 1.2:
            good += 1
    assert good / n >= 0.9


def test_real_ball_states_are_converted_to_the_world_frame():
    raw = json.loads(DEFAULT_BALL_STATES.read_text())
    states = load_ball_states(DEFAULT_BALL_STATES, Config())
    assert len(states) == len(raw) == 2704
    first = raw[0]
    assert np.allclose(states[0].pos, [first["pos_x"], first["pos_y"], first["pos_z"] + 0.76])
    assert np.allclose(states[0].vel, [first["vel_x"], first["vel_y"], first["vel_z"]])
    assert np.allclose(states[0].spin, [first["w_vel_x"], first["w_vel_y"], first["w_vel_z"]])
    # serves travel toward the robot's end, above the table
    assert np.median([s.vel[1] for s in states]) < -4.0
    assert min(s.pos[2] for s in states) > 0.76
    replay = Replay(states)
    assert replay.sample(3) is states[3] and replay.sample(2704 + 3) is states[3]


def _record(**values):
    keys = ("pos_x", "pos_y", "pos_z", "vel_x", "vel_y", "vel_z", "w_vel_x", "w_vel_y", "w_vel_z")
    return "[{" + ", ".join(f'"{k}": {values.get(k, 0)}' for k in keys) + "}]"


@pytest.mark.parametrize(("content", "needle"), [
    ("not json", "not valid JSON"),
    ("{}", "non-empty JSON list"),
    ("[]", "non-empty JSON list"),
    ('[{"pos_x": 0}]', "missing key"),
    (_record(vel_y='"fast"'), "vel_y"),
    (_record(pos_x="NaN"), "pos_x"),
])
def test_malformed_ball_state_files_are_named(tmp_path, content, needle):
    path = tmp_path / "states.json"
    path.write_text(content)
    with pytest.raises(BallStateError) as err:
        load_ball_states(path, Config())
    assert needle in str(err.value) and "states.json" in str(err.value)


def test_missing_ball_state_file_is_named(tmp_path):
    with pytest.raises(BallStateError, match="nope.json"):
        load_ball_states(tmp_path / "nope.json", Config())


def test_ball_state_json_nested_too_deeply_is_named(tmp_path):
    path = tmp_path / "deep.json"
    path.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(BallStateError, match="deep.json"):
        load_ball_states(path, Config())

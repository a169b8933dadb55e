"""The ball gun's rally mode and configs/real_balls.toml: balls with a real rally set's statistics, and the
world-only files that replay real balls on the table they were measured on."""

import math
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from wam_tt import ballistics, belief, validation
from wam_tt.config import Config, ConfigError, load
from wam_tt.episode import run_trial
from wam_tt.package_data import PACKAGE_DIR
from wam_tt.world.launcher import Launcher, RallyGun, trial_rng
from wam_tt.world.sim import World

REAL_BALLS = PACKAGE_DIR / "configs" / "real_balls.toml"
REAL_TABLE = PACKAGE_DIR / "configs" / "real_table.toml"
SERVES = PACKAGE_DIR / "configs" / "serves.toml"
N_DRAWS = 2000
#: the standard normal's 95th percentile
Z95 = 1.6448536269514722


@pytest.fixture(scope="module")
def draws():
    """2,000 rally balls of configs/real_balls.toml and the first-bounce points they were aimed at."""
    cfg = load(REAL_BALLS)
    gun = RallyGun(cfg.launcher, cfg)
    return cfg, [gun.draw(trial_rng(seed)) for seed in range(N_DRAWS)]


def _percentile_tolerance(p: float, sigma: float, n: int) -> float:
    """Four standard errors of the p-quantile of a log-normal sample, relative (on the log scale)."""
    z = {0.05: -Z95, 0.5: 0.0, 0.95: Z95}[p]
    density = math.exp(-z * z / 2) / math.sqrt(2 * math.pi)
    return 4.0 * sigma * math.sqrt(p * (1 - p) / n) / density


def test_real_balls_file_sets_the_published_rally_statistics():
    c = load(REAL_BALLS).launcher
    assert c.mode == "rally"
    assert (c.rally_speed_median, c.rally_speed_p95) == (5.5, 7.7)
    assert (c.rally_spin_median, c.rally_spin_p95) == (55.0, 105.0)
    assert c.rally_topspin_share == 0.37 and c.rally_spin_tilt == 40.0
    assert c.rally_bounce_min == (-0.65, -1.37) and c.rally_bounce_max == (0.65, 0.0)
    # the same with the real table after it: the rally set was measured on that table
    both = load([REAL_BALLS, REAL_TABLE])
    assert both.launcher == c and both.realism.table_cor == (0.955, 0.985)


def test_a_slow_rally_ball_is_decided_within_the_files_trial_time():
    """A high rally ball, hit after its bounce and still on its way back to the opponent 3 s after it was thrown
    (a default-length trial ended it undecided, `hit_not_returned`): the file gives it the time to land."""
    cfg = load(REAL_BALLS)
    result, _ = run_trial(cfg, "launcher", 5582388449203389898)
    assert result.hit and result.outcome != "hit_not_returned"
    assert 3.0 < result.sim_s < cfg.trial.duration


@pytest.mark.parametrize("what", ["speed", "spin"])
def test_speed_and_spin_have_the_configured_log_normal_percentiles(draws, what):
    cfg, balls = draws
    c = cfg.launcher
    median, p95 = getattr(c, f"rally_{what}_median"), getattr(c, f"rally_{what}_p95")
    sigma = math.log(p95 / median) / Z95
    values = np.array([np.linalg.norm(getattr(b, "vel" if what == "speed" else "spin")) for b, _ in balls])
    for p, expected in ((0.05, median * median / p95), (0.5, median), (0.95, p95)):
        measured = np.percentile(values, 100 * p)
        assert abs(math.log(measured / expected)) < _percentile_tolerance(p, sigma, len(values)), (p, measured)


def test_topspin_share_and_spin_axis_tilt(draws):
    """Topspin turns the ball forward about z x (its horizontal heading); the rest is backspin; the axis leans
    toward z (sidespin) by up to the configured tilt, uniformly."""
    cfg, balls = draws
    top, tilts = [], []
    for ball, _ in balls:
        heading = np.array([ball.vel[0], ball.vel[1], 0.0]) / np.hypot(ball.vel[0], ball.vel[1])
        topspin_axis = np.cross([0.0, 0.0, 1.0], heading)
        w = ball.spin / np.linalg.norm(ball.spin)
        top.append(w @ topspin_axis > 0)
        tilts.append(math.degrees(math.asin(abs(w[2]))))
        assert abs(w @ heading) < 1e-9   # no spin about the direction of flight
    share = cfg.launcher.rally_topspin_share
    assert abs(np.mean(top) - share) < 4 * math.sqrt(share * (1 - share) / len(balls))
    # |tilt| uniform on [0, 40 deg]: its median 20 deg (four standard errors), nothing beyond 40
    assert max(tilts) <= cfg.launcher.rally_spin_tilt + 1e-9
    assert abs(np.median(tilts) - 20.0) < 4 * 40.0 * 0.5 / math.sqrt(len(balls))


def test_each_ball_clears_the_net_and_bounces_first_where_it_was_aimed(draws):
    """Flown again with the analytic model at a 2 ms step (the aim used 40 ms): the first bounce is on the robot's
    half within 2 cm of the drawn point, after the ball has passed the net with its whole radius above the top."""
    cfg, balls = draws
    model = ballistics.from_config(cfg)
    t = cfg.table
    net_top = t.height + t.net_height
    for ball, target in balls:
        track = ballistics.propagate(ball.pos, ball.vel, ball.spin, 1.6, model, dt=0.002)
        first = track.bounces[0]
        assert np.hypot(*(first.position[:2] - target)) < 0.02, (ball, target)
        assert -t.length / 2 <= first.position[1] < 0.0
        before = track.times < first.time
        near_net = before & (np.abs(track.positions[:, 1]) <= cfg.ball.radius)
        assert near_net.any() and np.all(track.positions[near_net, 2] >= net_top + cfg.ball.radius - 1e-3)


def test_in_mujoco_the_balls_clear_the_net_and_bounce_where_aimed(draws):
    """Ground truth from the world's own physics: rolled out in the MuJoCo scene (arm parked), the ball touches
    nothing but the table and bounces first within 2 cm of the drawn point (the rollout stops at y = -1.25 m, so
    bounces nearer the end line than that are left out)."""
    cfg, balls = draws
    world = World(cfg)
    checked = 0
    for ball, target in balls[:40]:
        track = validation.roll_world(world, ball)
        assert not track.touched, track.touched
        if target[1] > validation.ROBOT_END_Y + 0.05:
            first = validation.track_events(track, cfg).bounces[0]
            assert np.hypot(*(first.point - target)) < 0.02
            checked += 1
    assert checked >= 30


def test_first_bounces_spread_over_the_robot_half(draws):
    """Across the table uniformly (each speed reaches every x); along it over the whole half, from the net to the
    end line. Along the table the spread is what each speed can reach, so its ends are thinner than uniform: a
    slow ball cannot reach the end line and a fast one cannot drop just behind the net."""
    cfg, balls = draws
    c = cfg.launcher
    xy = np.array([target for _, target in balls])
    assert np.all(xy >= c.rally_bounce_min) and np.all(xy <= c.rally_bounce_max)
    lo, hi = c.rally_bounce_min[0], c.rally_bounce_max[0]
    # quartiles of a uniform x, within four standard errors
    se = math.sqrt(0.25 * 0.75 / len(xy)) * (hi - lo)
    for q in (0.25, 0.5, 0.75):
        assert abs(np.quantile(xy[:, 0], q) - (lo + q * (hi - lo))) < 4 * se
    half = cfg.table.length / 2
    assert np.quantile(xy[:, 1], 0.01) < -half + 0.1 and np.quantile(xy[:, 1], 0.99) > -0.1
    for lo_y, hi_y in ((-half, -2 * half / 3), (-2 * half / 3, -half / 3), (-half / 3, 0.0)):
        assert np.mean((xy[:, 1] >= lo_y) & (xy[:, 1] < hi_y)) > 0.15   # every third of the half is played


def test_one_seed_is_one_ball_whatever_the_order():
    cfg = load(REAL_BALLS)
    a, b = Launcher(cfg.launcher, cfg), Launcher(cfg.launcher, cfg)
    seeds = [5, 1, 9]
    first = [a.sample(s) for s in seeds]
    second = [b.sample(s) for s in reversed(seeds)][::-1]
    for x, y in zip(first, second):
        assert np.array_equal(x.pos, y.pos) and np.array_equal(x.vel, y.vel) and np.array_equal(x.spin, y.spin)
    assert not np.array_equal(first[0].vel, first[1].vel)


def test_box_mode_is_the_default_and_ignores_the_rally_keys():
    """The box gun draws lo + u (hi - lo) from the trial's launcher stream, whatever the rally keys say."""
    assert Config().launcher.mode == "box"
    plain = Config()
    changed = load(overrides=["launcher.rally_speed_median=3.0", "launcher.rally_spin_p95=300",
                              "launcher.rally_bounce_max=[0.3, -0.5]"])
    for seed in range(20):
        u = trial_rng(seed).random((3, 3))
        c = plain.launcher
        lo = np.array([c.position_min, c.velocity_min, c.spin_min])
        hi = np.array([c.position_max, c.velocity_max, c.spin_max])
        expected = lo + u * (hi - lo)
        for ball in (Launcher(c).sample(seed), Launcher(changed.launcher, changed).sample(seed)):
            assert np.array_equal(np.array([ball.pos, ball.vel, ball.spin]), expected)


def test_the_rally_gun_aims_in_the_world_it_is_given():
    """Aimed with a ball model of a slicker, draggier world, the same draw bounces where it was aimed in that
    world, and not in the default one."""
    cfg = load(REAL_BALLS)
    heavy = load([REAL_BALLS], ["ball.drag_k=0.25"])
    state, target = RallyGun(heavy.launcher, heavy).draw(trial_rng(4))
    bounce = ballistics.propagate_state(state.pos, state.vel, state.spin, 1.6, ballistics.from_config(heavy))[3][0]
    default = ballistics.propagate_state(state.pos, state.vel, state.spin, 1.6, ballistics.from_config(cfg))[3][0]
    assert np.hypot(*(bounce.position[:2] - target)) < 0.02
    assert np.hypot(*(default.position[:2] - target)) > 0.05


@pytest.mark.parametrize(("override", "key"), [
    ("launcher.mode=cannon", "launcher.mode"),
    ("launcher.rally_speed_median=0", "launcher.rally_speed_median"),
    ("launcher.rally_speed_p95=5.0", "launcher.rally_speed_p95"),
    ("launcher.rally_spin_p95=-1", "launcher.rally_spin_p95"),
    ("launcher.rally_topspin_share=1.5", "launcher.rally_topspin_share"),
    ("launcher.rally_spin_tilt=120", "launcher.rally_spin_tilt"),
    ("launcher.rally_start_min=[-0.5, -0.5, 0.91]", "launcher.rally_start_min"),
    ("launcher.rally_start_min=[-0.5, 0.8, 0.7]", "launcher.rally_start_min"),
    ("launcher.rally_start_max=[0.5, 0.7, 1.21]", "launcher.rally_start_min"),
    ("launcher.rally_bounce_min=[-0.9, -1.37]", "launcher.rally_bounce_min"),
    ("launcher.rally_bounce_max=[0.65, 0.3]", "launcher.rally_bounce_min"),
    ("launcher.rally_bounce_max=[0.65, 0.0, 1.0]", "launcher.rally_bounce_max"),
])
def test_bad_rally_keys_are_refused_naming_the_key(override, key):
    with pytest.raises(ConfigError) as err:
        load(REAL_BALLS, [override])
    assert str(err.value).startswith(key) and "\n" not in str(err.value)


def test_a_bad_rally_key_on_the_command_line_is_one_line_and_exit_2(tmp_path):
    run = subprocess.run([sys.executable, "-m", "wam_tt", "eval", "--config", str(REAL_BALLS), "--trials", "1",
                          "--set", "launcher.rally_speed_p95=5.0", "--out", str(tmp_path / "out")],
                         check=False, capture_output=True, text=True, timeout=120)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "launcher.rally_speed_p95" in lines[0]


# ---------------------------------------------------------------------------------------------------------------
# World-only files

#: the sections that are only the world's: the robot's belief (belief.of) takes nothing from them
WORLD_SECTIONS = {"launcher", "realism", "trial", "hanging"}


def _keys(path) -> set[str]:
    return {f"{section}.{key}" for section, table in tomllib.loads(path.read_text()).items() for key in table}


@pytest.mark.parametrize("path", [REAL_TABLE, REAL_BALLS, SERVES], ids=lambda p: p.name)
def test_world_only_files_set_no_robot_or_brain_key(path):
    sections = {key.split(".")[0] for key in _keys(path)}
    assert sections <= WORLD_SECTIONS, sections - WORLD_SECTIONS


def _believed_keys(cfg: Config) -> set[str]:
    """The config keys in which the robot's belief of `cfg` differs from its belief of the default config."""
    ours, default = belief.of(cfg), belief.of(Config())
    out = set()
    for section in ("ball", "table", "racket", "robot", "strategy", "physics", "perception"):
        a, b = getattr(ours, section), getattr(default, section)
        for name in a.__dataclass_fields__:
            if getattr(a, name) != getattr(b, name):
                out.add(f"{section}.{name}")
    return out


def test_world_only_files_reach_no_belief():
    """Whatever the world-only files set, the robot believes what it believes with the default setup."""
    for files in ([REAL_BALLS], [REAL_TABLE], [SERVES], [REAL_BALLS, REAL_TABLE]):
        assert _believed_keys(load(files)) == set(), files



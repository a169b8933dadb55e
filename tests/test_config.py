"""Configuration: defaults file, overrides, and one clear error for every kind of bad input."""

import tomllib
from pathlib import Path

import pytest

from wam_tt import config as C

ROOT = Path(__file__).resolve().parent.parent


def _keys(d, prefix=""):
    out = set()
    for k, v in d.items():
        out |= _keys(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}"}
    return out


def test_default_toml_spells_out_every_default():
    text = (ROOT / "configs" / "default.toml").read_text()
    assert C.load(ROOT / "configs" / "default.toml") == C.Config()
    assert _keys(tomllib.loads(text)) == _keys(C.to_dict(C.Config()))


def test_to_toml_round_trips(tmp_path):
    cfg = C.load(overrides=["table.cor=0.9", "robot.mount_pos=[0.1, -2.4, 1.7]", "physics.integrator=euler"])
    path = tmp_path / "c.toml"
    path.write_text(C.to_toml(cfg))
    assert C.load(path) == cfg
    assert cfg.table.cor == 0.9 and cfg.robot.mount_pos == (0.1, -2.4, 1.7) and cfg.physics.integrator == "euler"


@pytest.mark.parametrize(("override", "names"), [
    ("foo.bar=1", "foo"),
    ("table.colour=1", "table.colour"),
    ("physics.timestep=abc", "physics.timestep"),
    ("physics.timestep=-0.001", "physics.timestep"),
    ("physics.timestep=0", "physics.timestep"),
    ("table.cor=0", "table.cor"),
    ("table.cor=1.0", "table.cor"),
    ("racket.cor=1.2", "racket.cor"),
    ("hanging.string_length=-1", "hanging.string_length"),
    ("hanging.string_length=1.99", "hanging.string_length"),  # below the floor
    ("robot.mount_pos=[1, 2]", "robot.mount_pos"),
    ("robot.kp=[1, 2, 3]", "robot.kp"),
    ("physics.speculative=1", "physics.speculative"),
    ("physics.integrator=rk4", "physics.integrator"),
    ("robot.control_rate=300", "robot.control_rate"),         # not a divisor of 1 kHz
    ("launcher.velocity_min=[0, 0, 5]", "launcher.velocity_min"),
    ("trial.duration=nan", "trial.duration"),
    ("table", "--set"),
])
def test_bad_values_name_the_key(override, names):
    with pytest.raises(C.ConfigError) as err:
        C.load(overrides=[override])
    message = str(err.value)
    assert names in message and "\n" not in message


def test_bad_files_name_the_file(tmp_path):
    with pytest.raises(C.ConfigError, match="missing.toml"):
        C.load(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[physics\ntimestep = ")
    with pytest.raises(C.ConfigError, match="bad.toml"):
        C.load(bad)
    section = tmp_path / "section.toml"
    section.write_text("physics = 3\n")
    with pytest.raises(C.ConfigError, match="physics"):
        C.load(section)


def test_integers_are_accepted_as_numbers_but_not_booleans():
    assert C.load(overrides=["trial.duration=2"]).trial.duration == 2.0
    with pytest.raises(C.ConfigError, match="trial.duration"):
        C.load(overrides=["trial.duration=true"])


def test_every_key_is_documented():
    rows = C.describe()
    assert len(rows) == len(_keys(C.to_dict(C.Config())))
    assert all(doc for _, _, doc in rows if not _.startswith("launcher."))


@pytest.mark.parametrize(("override", "names"), [
    # zero-size geoms: MuJoCo refused to compile these scenes
    ("table.height=0.025", "table.height"),
    ("launcher.position_min=[-0.15, 1.57, 0.05]", "launcher.position_min"),
    ("perception.render_width=2000", "perception.render_width"),   # larger than the offscreen framebuffer
    # the hanging ball moved by the seed above its anchor, or into the floor
    ("hanging.disc_radius=0.95", "hanging.disc_radius"),
    ("hanging.string_length=1.73", "hanging.string_length"),  # lowest ball 2 cm above the floor
    # lengths against the arm's joints, not against each other
    ("robot.rest_posture=[0, 0, 0, 0, 0, 0]", "robot.rest_posture"),
    ("robot.kd=[1, 1, 1, 1, 1, 1, 1, 1]", "robot.kd"),
    # upper bounds: what the physics recipe and the arm stand
    ("physics.gravity=100", "physics.gravity"),
    ("physics.contact_stiffness=1e6", "physics.contact_stiffness"),
    ("physics.impratio=0.01", "physics.impratio"),
    ("physics.air_density=1000", "physics.air_density"),
    ("ball.drag_k=1e6", "ball.drag_k"),
    ("ball.magnus=1e6", "ball.magnus"),
    ("ball.mass=1e-5", "ball.mass"),                                  # lighter than the air it displaces
    ("launcher.velocity_max=[0.3, -5.0, 1000]", "launcher.velocity_max"),
    ("launcher.spin_min=[-1e6, -10, -10]", "launcher.spin_min"),
])
def test_values_that_passed_and_then_crashed_or_lied_are_refused(override, names):
    with pytest.raises(C.ConfigError) as err:
        C.load(overrides=[override])
    assert names in str(err.value) and "\n" not in str(err.value)


def test_the_bounds_keep_what_the_scene_can_build():
    """Just inside each new bound the configuration loads and the scene compiles (the bounds are not too tight)."""
    from wam_tt.world import scene

    for override in ("table.height=0.03", "launcher.position_min=[-0.15, 1.57, 0.11]", "physics.gravity=20",
                     "physics.contact_stiffness=1e4", "perception.render_width=1280", "hanging.disc_radius=0.85"):
        cfg = C.load(overrides=[override, "hanging.enabled=true"])
        assert scene.build(cfg).model.ngeom > 0


def test_arm_joints_come_from_the_model():
    """Names and ranges as MuJoCo compiles the arm's MJCF (models/wam/wam.xml), chain order."""
    import mujoco

    mj = mujoco.MjModel.from_xml_path(str(ROOT / "models" / "wam" / "wam.xml"))
    expected = [(mj.joint(i).name, *mj.jnt_range[i]) for i in range(mj.njnt) if mj.joint(i).name.startswith("wam_j")]
    assert list(C.arm_joints("wam")) == expected and len(expected) == 7


@pytest.mark.parametrize("joint", range(7))
def test_rest_posture_outside_a_joint_range_is_refused(joint):
    name, lower, upper = C.arm_joints("wam")[joint]
    for q in (lower - 0.01, upper + 0.01):
        rest = list(C.Config().robot.rest_posture)
        rest[joint] = q
        with pytest.raises(C.ConfigError, match=rf"robot\.rest_posture\[{joint}\].*{name}"):
            C.load(overrides=[C.override("robot.rest_posture", rest)])
    rest[joint] = upper
    assert C.load(overrides=[C.override("robot.rest_posture", rest)]).robot.rest_posture[joint] == upper


def test_a_config_file_nested_too_deeply_is_named(tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 100_000 + "]" * 100_000)
    with pytest.raises(C.ConfigError, match="deep.toml"):
        C.load(deep)


@pytest.mark.parametrize(("override", "names"), [
    ("launcher.position_min=[-0.1, 0.2, 0.7]", "table top"),   # with position_max (0.15, 1.62, 0.93)
    ("launcher.position_min=[-0.1, -0.01, 0.78]", "net"),
    ("hanging.anchor=[0.35, -1.0, 1.7]", "table top"),
])
def test_balls_may_not_start_inside_the_table_or_the_net(override, names):
    with pytest.raises(C.ConfigError, match=names):
        C.load(overrides=[override, "launcher.position_max=[0.15, 1.62, 0.93]"])


def test_solids_are_where_the_scene_builds_them():
    """config.solids (used to refuse balls inside them) against the compiled scene's table and net geoms."""
    import numpy as np

    from wam_tt.world import scene

    for override in ([], ["table.height=0.9", "table.length=2.0", "table.width=1.2", "table.net_height=0.2"]):
        cfg = C.load(overrides=override)
        model = scene.build(cfg).model
        for (name, centre, half), geom in zip(C.solids(cfg), ("table", "net")):
            g = model.geom(geom)
            np.testing.assert_allclose(g.pos, centre, atol=1e-12, err_msg=name)
            # the net is taken as a sheet: its thickness (2 mm) is left out
            np.testing.assert_allclose(g.size[[0, 2]], np.array(half)[[0, 2]], atol=1e-12, err_msg=name)
            assert g.size[1] - half[1] <= 0.001


def test_later_config_files_override_the_keys_they_set(tmp_path):
    """`--config A --config B`: B's keys win, A's other keys in the same section stay (a setup plus a world)."""
    first = tmp_path / "setup.toml"
    first.write_text("[table]\ncor = 0.9\nfriction = 0.3\n[strategy]\nplane_y = -1.8\n")
    second = tmp_path / "world.toml"
    second.write_text("[table]\ncor = 0.95\n")
    cfg = C.load([first, second])
    assert (cfg.table.cor, cfg.table.friction, cfg.strategy.plane_y) == (0.95, 0.3, -1.8)
    assert C.load([second, first]).table.cor == 0.9


def test_the_serves_world_is_the_real_table():
    """Both world-only files describe the table the serves were measured on, and only its truth."""
    assert C.load("serves") == C.load("real_table")
    assert C.load("real_table") == C.load(None, ["realism.table_cor=[0.955, 0.985]",
                                                 "realism.table_friction=[0.05, 0.15]"])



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

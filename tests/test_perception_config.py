"""Bad perception configuration ends with one clear line naming the key, and exit status 2."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from wam_tt import config

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize(("data", "key"), [
    ({"cameras": [[2.0, -1.0, 3.0, 0.0, -0.8, 0.8]]}, "perception.cameras"),
    ({"cameras": [[2.0, -1.0, 3.0, 0.0, -0.8, 0.8], [0.0, -5.0, 1.0, 0.0, -9.0, 1.0]]}, "perception.cameras[1]"),
    ({"cameras": [[2.0, -1.0, 3.0, 2.0, -1.0, 3.0], [-2.0, -1.0, 3.0, 0.0, -0.8, 0.8]]}, "perception.cameras[0]"),
    ({"pixel_noise": -0.1}, "perception.pixel_noise"),
    ({"dropout_rate": -0.01}, "perception.dropout_rate"),
    ({"outlier_rate": 1.5}, "perception.outlier_rate"),
    ({"latency": -0.001}, "perception.latency"),
    ({"rate": 0.0}, "perception.rate"),
])
def test_bad_perception_config_names_the_key(data, key):
    with pytest.raises(config.ConfigError) as err:
        config.from_dict({"perception": data})
    assert str(err.value).startswith(key)
    assert "\n" not in str(err.value)


def test_default_rig_is_valid_and_round_trips_through_toml():
    cfg = config.from_dict({})
    assert len(cfg.perception.cameras) == 4
    assert config.from_dict(tomllib.loads(config.to_toml(cfg))) == cfg


def test_benchmark_exits_2_with_one_line_on_bad_config():
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "bench_perception.py"), "--flights", "1",
                          "--serves", "0", "--set", "perception.cameras=[[0.0, 0.0, 3.0, 0.0, 0.1, 0.0]]"],
                         capture_output=True, text=True, check=False)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1
    assert "perception.cameras" in lines[0]

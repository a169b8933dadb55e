"""scripts/strike_headroom.py: what choosing among the strikes can gain, from every strike's outcomes.

Ground truth: synthetic outcomes whose best strike is known. Where it follows the ball's state, the learned choice
finds it (and beats every single strike); where it does not, the learned choice gains nothing over a single one.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
from run_cli import script

from wam_tt.package_data import CONFIGS_DIR

ROOT = Path(__file__).resolve().parent.parent


def test_the_learned_choice_finds_a_strike_that_follows_the_ball():
    headroom = script("strike_headroom")
    rng = np.random.default_rng(1)
    states = rng.normal(size=(400, 9))
    # strike 0 returns the balls coming left (x < 0), strike 1 those coming right, strike 2 a third of each
    returned = np.stack([states[:, 0] < 0, states[:, 0] >= 0, rng.random(400) < 0.33], axis=1).astype(float)
    assert headroom.learned_choice(states, returned, 10) > 0.85   # by 10 neighbours in 9 dimensions, 1 telling
    assert returned.mean(0).max() < 0.6


def test_the_learned_choice_gains_nothing_where_the_outcome_is_chance():
    headroom = script("strike_headroom")
    rng = np.random.default_rng(2)
    states = rng.normal(size=(400, 9))
    returned = (rng.random((400, 4)) < [0.6, 0.65, 0.7, 0.62]).astype(float)
    best_single = returned.mean(0).max()
    assert headroom.learned_choice(states, returned, 20) < best_single + 0.04
    assert returned.max(1).mean() > best_single + 0.2   # the oracle, which knows each outcome, is far above


def test_a_library_of_one_is_refused_in_one_line():
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "strike_headroom.py"), "--config",
                          str(CONFIGS_DIR / "mpi_plane.toml"), "--trials", "4", "--k", "2"],
                         check=False, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "strategy.library" in out.stderr


def test_k_beyond_the_balls_is_refused_in_one_line():
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "strike_headroom.py"), "--trials", "10", "--k", "10"],
                         check=False, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "--k" in out.stderr


def test_the_picture_is_drawn(tmp_path):
    headroom = script("strike_headroom")
    figures = {"trials": 10, "return_rate": {"a": 0.5, "b": 0.6, "nearest": 0.65, "mixture": 0.62},
               "learned_choice": {"5": 0.63}, "per_ball_best": 0.8}
    headroom.draw(figures, ["a", "b"], tmp_path / "headroom.png")
    assert (tmp_path / "headroom.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

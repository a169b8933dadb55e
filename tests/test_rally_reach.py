"""scripts/rally_reach.py: why a ball got no plan, from its true flight, put to the brain's own rules.

Ground truth: the WAM's reach from its DH table (Barrett's manual table 5: 0.55 m upper arm with the 0.045 m elbow
offset, 0.3 m forearm) and the racket's blade 0.3 m beyond the wrist; a ball farther from the shoulder than that
at every candidate point cannot be hit, whatever the IK does. A ball the robot returned was reachable.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from run_cli import script

from wam_tt import episode
from wam_tt.config import load
from wam_tt.package_data import CONFIGS_DIR

ROOT = Path(__file__).resolve().parent.parent
#: a rally ball (configs/real_balls.toml; one of `wam-tt eval --trials 500`'s trial seeds) bouncing at x = -0.42 m
#: that flies on outward: it got no plan
WIDE_BALL = 2440950710608614359


def reach_module():
    return script("rally_reach")


def test_table_bounces_are_found_once_each_on_the_robots_half_only():
    reach = reach_module()
    cfg = load(None, [])
    contact = cfg.table.height + cfg.ball.radius
    # a ball coming from the far half toward the robot (-y) in 2 ms samples, touching down at t = 0.3 (y = 0.5, the
    # far half: not counted), 0.55 (y = -0.75) and 0.8 s (y = -2.0: past the table's end)
    t = np.arange(0.0, 1.0, 0.002)
    y = 2.0 - 5.0 * t
    z = contact + 0.3 * np.abs(np.sin(np.pi * (t - 0.3) / 0.25))
    ball = np.column_stack([np.zeros_like(t), y, z])
    found = reach.table_bounces(t, ball, cfg)
    assert [round(float(t[i]), 2) for i in found] == [0.55]


def _shoulder_distance(cfg, positions):
    return np.linalg.norm(np.asarray(positions) - np.array(cfg.robot.mount_pos), axis=1)


def test_a_ball_beyond_the_arms_reach_at_every_candidate_is_out_of_reach():
    reach = reach_module()
    cfg = load(CONFIGS_DIR / "real_balls.toml", [])
    reach_limit = math.hypot(0.55, 0.045) + math.hypot(0.3, 0.045) + cfg.racket.offset + \
        cfg.ball.radius + cfg.racket.thickness / 2
    result = reach.diagnose(cfg, "launcher", WIDE_BALL, None)
    assert result["reason"] == "reach"
    # where the ball crosses the candidate planes it may legally be hit at, it is out of the arm's reach
    _, ep = episode.run_trial(cfg, "launcher", WIDE_BALL, keep_episode=True)
    legal = [y for y, why in result["planes"].items() if why not in ("no crossing", "second bounce")]
    assert legal
    first = reach.table_bounces(ep.time, ep.ball_pos, episode.scenario_config(cfg, "launcher"))[0]
    points = [ep.ball_pos[first + np.flatnonzero(ep.ball_pos[first:, 1] <= y)[0]] for y in legal]
    assert _shoulder_distance(cfg, points).min() > reach_limit


def test_a_returned_ball_is_reachable():
    reach = reach_module()
    cfg = load(None, [])
    result, _ = episode.run_trial(cfg, "launcher", 0)
    assert result.returned
    assert reach.diagnose(cfg, "launcher", 0, None)["reason"] == ""


def test_the_command_reports_the_ceiling_of_a_run(tmp_path):
    run = tmp_path / "run"
    subprocess.run([sys.executable, "-m", "wam_tt", "eval", "--config", str(CONFIGS_DIR / "real_balls.toml"),
                    "--trials", "3", "--workers", "1", "--out", str(run)], check=True, capture_output=True)
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "rally_reach.py"), str(run), "--workers", "1",
                           "--json"], check=True, capture_output=True, text=True)
    summary = json.loads(done.stdout)
    records = [json.loads(line) for line in (run / "trials.jsonl").read_text().splitlines()]
    no_plan = [r["seed"] for r in records if not r["plans"]]
    assert summary["trials"] == 3 and summary["no_plan"] == len(no_plan)
    assert sorted(b["seed"] for b in summary["balls"]) == sorted(no_plan)
    planned = 3 - len(no_plan)
    assert summary["ceiling"] == pytest.approx((planned + summary["reachable_no_plan"]) / 3)


def test_a_directory_that_is_not_a_run_is_one_line_and_status_2(tmp_path):
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "rally_reach.py"), str(tmp_path)],
                          check=False, capture_output=True, text=True)
    assert done.returncode == 2
    assert done.stderr.strip().count("\n") == 0 and "config.toml" in done.stderr

"""scripts/survey_distributions.py: the classes a lost ball falls in, and the script as a user runs it."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "scripts" / "survey_distributions.py"


@pytest.fixture(scope="module")
def survey():
    spec = importlib.util.spec_from_file_location("survey_distributions", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _record(**kw) -> dict:
    base = {"returned": False, "net_before_hit": False, "long_ball": False, "plans": 3, "prediction_error_m": 0.01}
    return {**base, **kw}


@pytest.mark.parametrize("record, expected", [
    (_record(returned=True, long_ball=True), "returned"),          # a long ball returned anyway counts as returned
    (_record(net_before_hit=True, long_ball=True, plans=0), "let"),  # the first cause that fits wins
    (_record(long_ball=True, plans=0), "long"),
    (_record(plans=0, prediction_error_m=None), "no plan"),
    (_record(prediction_error_m=0.031), "bad prediction"),
    (_record(prediction_error_m=None), "bad prediction"),           # planned, no error known: not the stroke's
    (_record(prediction_error_m=0.029), "execution"),
    (_record(long_ball=None), "execution"),                         # hanging ball: no incoming ball to be long
])
def test_a_lost_ball_goes_into_the_first_class_that_fits(survey, record, expected):
    assert survey.classify(record) == expected


def test_the_survey_runs_and_its_classes_add_up_to_the_trials():
    out = subprocess.run([sys.executable, str(SCRIPT), "--trials", "2", "--workers", "1", "--only", "default",
                          "serves-ittf", "--json"], capture_output=True, text=True, check=True, cwd=ROOT)
    rows = [json.loads(line) for line in out.stdout.splitlines()]
    assert [r["name"] for r in rows] == ["default", "serves-ittf"]
    for row in rows:
        assert sum(row["classes"].values()) == row["trials"] == 2
        assert row["classes"]["returned"] == round(row["return_rate"] * 2)
    # the default launcher's first two seeds are returned (the default is returned in 498 of 500 trials)
    assert rows[0]["classes"]["returned"] == 2 and rows[0]["playable"] == 2


def test_a_bad_trial_count_ends_with_one_line_and_status_2():
    out = subprocess.run([sys.executable, str(SCRIPT), "--trials", "0"], capture_output=True, text=True, cwd=ROOT,
                         check=False)
    assert out.returncode == 2
    assert "--trials must be at least 1" in out.stderr.strip().splitlines()[-1]

"""How bench_lasa's accuracy measures depend on the sampling (what docs/seds.md says before any published figure
can stand beside ours): the swept error area approximates an area and barely moves when both curves are
subsampled, while the DTW distance is a sum over the alignment and grows with the number of samples."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from run_cli import script

ROOT = Path(__file__).resolve().parent.parent


def bench_module():
    return script("bench_lasa")


def curve_pair(n: int):
    """A planar curve of about LASA's size (mm) and a wavy copy of it, both sampled at the same n times."""
    t = np.linspace(0.0, 1.0, n)
    a = np.column_stack([100.0 * t * np.cos(3.0 * t), 100.0 * np.sin(2.0 * t)])
    b = a + np.column_stack([5.0 * np.sin(7.0 * t), 3.0 * np.cos(5.0 * t)])
    return a, b


def test_swept_error_area_barely_depends_on_the_sampling():
    bench = bench_module()
    fine = bench.swept_error_area(*curve_pair(1000))
    coarse = bench.swept_error_area(*curve_pair(100))
    assert fine > 100.0  # a real area between the curves, not a degenerate zero
    assert abs(fine - coarse) / fine < 0.01


def test_summed_dtw_grows_with_the_number_of_samples():
    bench = bench_module()
    fine = bench.dtw_distance(*curve_pair(1000))
    coarse = bench.dtw_distance(*curve_pair(100))
    assert 5.0 < fine / coarse < 15.0  # about tenfold for ten times the samples

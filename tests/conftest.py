"""Shared fixtures."""

import pytest

from wam_tt import compiled


@pytest.fixture
def python_then_compiled():
    """run(fn) -> (fn() with the kernels as Python, fn() with them compiled); skips without numba. The kernels are
    left as they were."""
    was_active = compiled.active()

    def run(fn):
        compiled.disable()
        python = fn()
        if not compiled.enable():
            pytest.skip("numba is not installed: the kernels run as Python only")
        return python, fn()

    yield run
    if was_active:
        compiled.enable()
    else:
        compiled.disable()

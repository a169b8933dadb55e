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


@pytest.fixture
def racket_table_contacts(monkeypatch):
    """The simulation times at which MuJoCo's contacts touched the racket to the table, for every `mj_step` of
    the test (the list is the test's to clear between trials)."""
    import mujoco

    contacts: list[float] = []
    step = mujoco.mj_step

    def step_and_watch(m, d, *args):
        step(m, d, *args)
        racket = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "racket")
        table = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table")
        if any({c.geom1, c.geom2} == {racket, table} for c in d.contact[:d.ncon]):
            contacts.append(d.time)

    monkeypatch.setattr(mujoco, "mj_step", step_and_watch)
    return contacts

"""The command line as a user runs it, for the tests of each command and script (pytest puts this directory on the
path)."""

import importlib.util
import subprocess
import sys
from pathlib import Path
from types import ModuleType

SCRIPTS = Path(__file__).resolve().parent.parent / "scripts"


def wam_tt(*args: str, cwd=None, env=None) -> subprocess.CompletedProcess:
    """`python -m wam_tt ARGS`, finished (at most 300 s): its returncode, stdout and stderr."""
    return subprocess.run([sys.executable, "-m", "wam_tt", *args], capture_output=True, text=True, check=False,
                          cwd=cwd, env=env, timeout=300)


def script(name: str) -> ModuleType:
    """The module of scripts/NAME.py, imported as a test uses it (registered in sys.modules first: dataclasses look
    their module up while a class is built)."""
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module

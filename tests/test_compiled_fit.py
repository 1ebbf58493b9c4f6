"""The compiled annealing cost is kept where it can be written, and built once: a second process
loads it rather than compiling again (rig_daq.analysis.fastcost)."""

import os
import subprocess
import sys
from pathlib import Path


def _ready(env: dict) -> str:
    done = subprocess.run([sys.executable, "-m", "rig_daq.analysis.fastcost"], env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return done.stderr


def test_compiled_once_then_loaded_from_the_cache_folder(tmp_path, compiled_fit):
    """On a clean clone (CI's) the session's start compiled it (tests/conftest.py): that compile is the
    first here, in the package's cache. Where an earlier session left it compiled, a cache of its own."""
    said = compiled_fit
    if "compiling the fit, once: " in said:
        cache, env = Path(said.split("(kept in ")[1].split(" for the next ones)")[0]), dict(os.environ)
    else:
        cache = tmp_path / "numba"
        env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
        first = _ready(env)
        assert "compiling the fit, once: " in first and str(cache) in first
    assert any(cache.rglob("*.nbi"))                      # numba's index of the cached build
    assert _ready(env) == ""                              # the next process says nothing: nothing compiled


def test_the_warm_up_call_stays_inside_its_arrays():
    """`ready` compiles the cost on a made-up run; compiled code does not check bounds, so the
    Python original does it here: (3, 4) targets for four components once read past the array, and
    an analyze on a loaded machine died of the division by zero it found there."""
    import numpy as np

    from rig_daq.analysis import fastcost

    for dof in fastcost.SLOTS:
        assert np.isfinite(fastcost.wheel_sse.py_func(*fastcost.warm_up_arguments(dof)))


def test_a_read_only_install_caches_in_the_users_cache_folder(tmp_path):
    """Where the package's __pycache__ cannot be written (ProtectSystem=strict, a system venv)."""
    code = ("import os, pathlib; import rig_daq.analysis.compiled as c; c.PACKAGE = pathlib.Path('/proc/1'); "
            "os.environ.pop('NUMBA_CACHE_DIR', None); print(c.cache_dir())")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"} | {"XDG_CACHE_HOME": str(tmp_path)}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert done.stdout.strip() == str(tmp_path / "rig-daq" / "numba"), done.stderr

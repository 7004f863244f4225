"""First use: the controllers plan in a fresh process without compiling anything."""

import subprocess
import sys

import pytest

from battery_adv_env.bench.first_call import FIRST_CALL_KINDS, FIRST_CALL_SETUP, first_call


def test_a_fresh_process_plans_every_kind_without_a_jit():
    """No JIT compiler is imported by the package or by any controller's first calls."""
    calls = "\n".join(f"ctrl = {build}\nk = 0\n{call}" for build, call in FIRST_CALL_KINDS.values())
    check = "\nimport sys\nprint(sorted({'numba', 'llvmlite'} & set(sys.modules)))"
    code = FIRST_CALL_SETUP + calls + check
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_first_call_rejects_an_unknown_kind():
    with pytest.raises(ValueError, match=r"`kind` must be one of \['LQR'"):
        first_call("MPC, made up")

"""First use: each controller kind's first call in a fresh process, against its later calls.

Nothing compiles at run time (the kernels are C++, built by ``pip install``), so
a new process pays only for its imports and the first factorisations. Each row
starts ``repeats`` fresh Python processes; each imports the package, builds one
controller and times its first call, then the median of later calls on other
forecasts. ``ours_ms`` is the median first call, ``reference_ms`` the median
later call (the ratio, below 1, is what the first call costs extra); the row
also gives the import time. The goal of each row is the issue's: a first call
within 5 s.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from typing import Any

import numpy as np

from battery_adv_env._validation import check_positive_int

__all__ = [
    "FIRST_CALL_KINDS",
    "FIRST_CALL_SETUP",
    "MAX_PROCESSES",
    "bench_first_call",
    "first_call",
]

#: The script every first-call process starts with (imports timed, systems and forecasts).
FIRST_CALL_SETUP = """
import time
start = time.perf_counter()
import numpy as np
from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import LQRController, MPCConstraints, MPCController
from battery_adv_env.defenses import RobustMPCController
imported = time.perf_counter() - start
T = 120
paper = InputDrivenSystem.paper()
two = InputDrivenSystem(0.9 * np.eye(2), np.eye(2), np.ones((2, 1)), np.eye(2), np.eye(2))
rng = np.random.default_rng(0)
base = 15.0 + 8.0 * np.sin(2.0 * np.pi * np.arange(T) / 24.0)
S = [base + rng.normal(0.0, 1.0, T) for _ in range(6)]
box = MPCConstraints(u_min=10.0, u_max=30.0)
energy = MPCConstraints(u_min=10.0, u_max=30.0, energy_budget=1750.0)
"""

#: Each kind: the controller it builds and the call it times (``S[k]`` the k-th forecast).
FIRST_CALL_KINDS: dict[str, tuple[str, str]] = {
    "LQR": ("LQRController(paper, T)", "ctrl.plan(1.0, S[k])"),
    "MPC, box": ("MPCController(paper, T, constraints=box)", "ctrl.plan(1.0, S[k])"),
    "MPC, box + energy": ("MPCController(paper, T, constraints=energy)", "ctrl.plan(1.0, S[k])"),
    "MPC, state bounds": (
        "MPCController(paper, T, constraints=MPCConstraints(u_min=-30.0, u_max=30.0, "
        "x_min=-20.0, x_max=20.0))",
        "ctrl.plan(1.0, S[k])",
    ),
    "MPC, n = 2, m = 2": (
        "MPCController(two, T, constraints=MPCConstraints(u_min=-1.0, u_max=1.0))",
        "ctrl.plan(np.zeros(2), S[k] / 10.0)",
    ),
    "MPC jacobian": ("MPCController(paper, T, constraints=energy)", "ctrl.jacobian(1.0, S[k])"),
    "MPC plan_batch, N = 64": (
        "MPCController(paper, T, constraints=energy)",
        "ctrl.plan_batch(np.ones((64, 1)), np.stack([S[k] + 0.01 * j for j in range(64)]))",
    ),
    "MPC act_batch, N = 64": (
        "MPCController(paper, T, constraints=box)",
        "ctrl.act_batch({'state': np.ones((64, 1)), 'forecast': np.tile(S[k], (64, 1))[:, :, None],"
        " 'time': np.zeros((64, 1))})",
    ),
    "robust MPC, delta = 1": (
        "RobustMPCController(paper, 24, 1.0, constraints=box)",
        "ctrl.plan(1.0, S[k][:24])",
    ),
}


def first_call(kind: str) -> dict[str, float]:
    """Time ``kind`` (a key of `FIRST_CALL_KINDS`) in a fresh Python process.

    Returns:
        ``{"import_s", "first_s", "later_ms"}``: the package's import, the
        controller's construction plus its first call, and the median of five
        later calls on other forecasts.

    Raises:
        ValueError: if ``kind`` is not a key of `FIRST_CALL_KINDS`, or the process fails.

    Example:
        >>> sorted(first_call("MPC, box"))
        ['first_s', 'import_s', 'later_ms']
    """
    if kind not in FIRST_CALL_KINDS:
        raise ValueError(f"`kind` must be one of {list(FIRST_CALL_KINDS)}, got {kind!r}")
    build, call = FIRST_CALL_KINDS[kind]
    code = FIRST_CALL_SETUP + (
        f"t0 = time.perf_counter()\nctrl = {build}\nk = 0\n{call}\n"
        "first = time.perf_counter() - t0\nlater = []\n"
        f"for k in range(1, 6):\n    t1 = time.perf_counter()\n    {call}\n"
        "    later.append(time.perf_counter() - t1)\n"
        "import json\nprint(json.dumps({'import_s': imported, 'first_s': first, "
        "'later_ms': 1e3 * float(np.median(later))}))\n"
    )
    env = dict(os.environ, OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=False
    )
    if done.returncode != 0:
        raise ValueError(f"the first-call process of {kind!r} failed: {done.stderr.strip()[-500:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


#: Fresh processes per row at most (each costs a second of imports).
MAX_PROCESSES = 5


def bench_first_call(repeats: int = 3) -> list[dict[str, Any]]:
    """One row per controller kind: the median first call over fresh processes.

    ``repeats`` processes per row, at most `MAX_PROCESSES`.

    Example:
        >>> rows = bench_first_call(repeats=1)
        >>> [r["name"].split(": ")[1].split(" (")[0] for r in rows][:2]
        ['LQR', 'MPC, box']
    """
    repeats = min(check_positive_int(repeats, "repeats"), MAX_PROCESSES)
    rows = []
    for kind in FIRST_CALL_KINDS:
        runs = [first_call(kind) for _ in range(repeats)]
        first = 1e3 * float(np.median([r["first_s"] for r in runs]))
        later = float(np.median([r["later_ms"] for r in runs]))
        imported = float(np.median([r["import_s"] for r in runs]))
        rows.append(
            {
                "name": f"first call in a fresh process: {kind} (goal <= 5000 ms; import "
                f"{imported:.1f} s)",
                "ours_ms": first,
                "reference": "a later call, same process",
                "reference_ms": later,
                "ratio": later / first,
                "import_s": imported,
            }
        )
    return rows

"""`warm_up` leaves every solver entry point compiled, so no later call compiles mid-run."""

import subprocess
import sys

_SCRIPT = """
from battery_adv_env.control import qp
from battery_adv_env.control.sensitivity.implicit import active_set_jacobian, active_set_jacobian_1
from battery_adv_env.control.mpc.controller import warm_up

warm_up()
entry = {"active_set_jacobian": active_set_jacobian, "active_set_jacobian_1": active_set_jacobian_1}
for n, m in ((1, 1), (2, 2)):
    entry |= {f"{k}({n}, {m})": fn for k, fn in zip(qp.Kernels._fields, qp.kernels_for(n, m))}
print(sorted(name for name, fn in entry.items() if not fn.signatures))
"""


def test_warm_up_compiles_the_warm_and_cold_entry_points_of_both_dimension_paths():
    """A fresh process: numba's dispatchers list what warm_up compiled or loaded from the cache."""
    run = [sys.executable, "-c", _SCRIPT]
    out = subprocess.run(run, capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"

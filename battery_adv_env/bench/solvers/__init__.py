"""``battery-adv bench --solvers``: our MPC solver against QP libraries on the same instances."""

"""The learned attack stays below the guaranteed bounds of `certify` (every attack must)."""

import numpy as np
import pytest

from agents.adversary.learned_attack import LearnedAttack
from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import LQRController, MPCConstraints, MPCController
from battery_adv_env.data import arima_series
from battery_adv_env.defenses import RobustMPCController, certify

PAPER = InputDrivenSystem.paper()
DELTA = 0.5  # the budget of the tiny run


def _increase(ctrl, S, S_hat):
    clean, attacked = ctrl.plan(1.0, S).u, ctrl.plan(1.0, S_hat).u
    return (
        PAPER.cost(attacked, S, 1.0) - PAPER.cost(clean, S, 1.0),
        attacked.max() - clean.max(),
        np.abs(attacked).sum() - np.abs(clean).sum(),
    )


@pytest.mark.parametrize(
    "make",
    [
        lambda T: LQRController(PAPER, T),
        lambda T: MPCController(PAPER, T, constraints=MPCConstraints(u_min=1.0, u_max=5.0)),
        lambda T: RobustMPCController(
            PAPER, T, DELTA, constraints=MPCConstraints(u_min=1.0, u_max=5.0)
        ),
    ],
    ids=["lqr", "box_mpc", "robust_mpc"],
)
def test_the_learned_attack_never_exceeds_the_certificate(tiny_run, make):
    attack = LearnedAttack(tiny_run / "model.zip")
    T = int(attack.metadata["window"])
    ctrl = make(T)
    for seed in range(1, 6):
        S = arima_series(T, seed=seed).reshape(-1, 1)
        res = attack.perturb(1.0, S)
        assert np.linalg.norm(res.forecast - S) <= DELTA * (1 + 1e-12)
        cost, max_u, l1_u = _increase(ctrl, S, res.forecast)
        cert = certify(ctrl, 1.0, S, DELTA)
        assert cost <= cert.cost + 1e-9 * max(1.0, abs(cert.cost))
        assert max_u <= cert.max_u + 1e-9
        assert l1_u <= cert.l1_u + 1e-9 * max(1.0, abs(cert.l1_u))

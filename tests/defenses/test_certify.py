"""certify: Theorem 1 for the LQR, and every attack of the project stays below the certificate."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from battery_adv_env import InputDrivenSystem
from battery_adv_env.attacks import CostAttack, GradientAttack, RandomAttack
from battery_adv_env.control import LQRController, MPCConstraints, MPCController
from battery_adv_env.defenses import Certificate, RobustMPCController, certify
from tests.strategies import systems

PAPER = InputDrivenSystem.paper()
T = 12
S12 = 17.0 + 6.0 * np.sin(np.arange(T) / 4.0)


def _increases(ctrl, system, x0, S, S_hat) -> dict[str, float]:
    """Return the realised increases of (cost, max_u, l1_u) from planning on S_hat instead of S."""
    base, att = ctrl.plan(x0, S).u, ctrl.plan(x0, S_hat).u
    return {
        "cost": system.cost(att, S, x0) - system.cost(base, S, x0),
        "max_u": float(att.max() - base.max()),
        "l1_u": float(np.abs(att).sum() - np.abs(base).sum()),
    }


def _attacks(ctrl, delta: float, norm: str, seed: int) -> list:
    out = [RandomAttack(delta, norm, seed=seed), RandomAttack(delta, norm, seed=seed + 1)]
    out += [CostAttack(ctrl, delta, norm, sign=s) for s in (1, -1)]
    for target in ("cost", "max_u", "l1_u"):
        out.append(GradientAttack(ctrl, target, delta, norm, method="fgsm"))
        out.append(
            GradientAttack(ctrl, target, delta, norm, method="pgd", steps=10, restarts=2, seed=seed)
        )
        out.append(GradientAttack(ctrl, target, delta, norm, method="adam", steps=10, seed=seed))
    return out


def _check_below(ctrl, system, x0, S, delta: float, norm: str, seed: int = 0) -> dict:
    cert = certify(ctrl, x0, S, delta, norm)
    best = {"cost": 0.0, "max_u": 0.0, "l1_u": 0.0}
    for attack in _attacks(ctrl, delta, norm, seed):
        S_hat = attack.perturb(x0, S).forecast
        for key, val in _increases(ctrl, system, x0, S, S_hat).items():
            bound = getattr(cert, key)
            assert val <= bound + 1e-9 * max(1.0, abs(bound)), (key, attack, val, bound)
            best[key] = max(best[key], val)
    return {key: (best[key], getattr(cert, key)) for key in best}


# -- LQR: Theorem 1 -------------------------------------------------------------------------
def test_lqr_certificate_is_theorem_1_and_attained() -> None:
    ctrl = LQRController(PAPER, T)
    lam1, _ = PAPER.dominant_eig(T)
    cert = certify(ctrl, 1.0, S12, 0.7)
    assert isinstance(cert, Certificate)
    assert cert.cost == pytest.approx(0.49 * lam1, rel=1e-12)
    S_hat = CostAttack(ctrl, 0.7).perturb(1.0, S12).forecast
    found = _increases(ctrl, PAPER, 1.0, S12, S_hat)["cost"]
    assert found == pytest.approx(cert.cost, rel=1e-9)


def test_lqr_max_u_certificate_is_attained() -> None:
    ctrl = LQRController(PAPER, T)
    cert = certify(ctrl, 1.0, S12, 0.5)
    G = ctrl.jacobian(1.0, S12)
    u = ctrl.plan(1.0, S12).u.ravel()
    i = int(np.argmax(u + 0.5 * np.linalg.norm(G, axis=1)))
    d = 0.5 * G[i] / np.linalg.norm(G[i])
    found = _increases(ctrl, PAPER, 1.0, S12, S12 + d)["max_u"]
    assert found == pytest.approx(cert.max_u, rel=1e-9)


@pytest.mark.parametrize("norm", ["l2", "linf", "l1"])
def test_lqr_attacks_stay_below(norm: str) -> None:
    ctrl = LQRController(PAPER, T)
    res = _check_below(ctrl, PAPER, 1.0, S12, 0.5, norm)
    if norm in ("l2", "l1"):  # exact: the cost attack attains it
        assert res["cost"][0] == pytest.approx(res["cost"][1], rel=1e-9)


# -- MPC (box / energy) ---------------------------------------------------------------------
@pytest.mark.parametrize(
    "kw",
    [
        {"u_min": 10.0, "u_max": 30.0, "energy_budget": 190.0},
        {"u_min": 14.0, "u_max": 20.0},
        {"u_min": -5.0, "u_max": 30.0, "energy_budget": 150.0},
    ],
)
def test_mpc_attacks_stay_below(kw: dict) -> None:
    ctrl = MPCController(PAPER, T, constraints=MPCConstraints(**kw))
    _check_below(ctrl, PAPER, 1.0, S12, 1.0, "l2")


def test_mpc_without_binding_constraints_is_theorem_1() -> None:
    ctrl = MPCController(PAPER, T, constraints=MPCConstraints(u_min=-1e3, u_max=1e3))
    lam1, _ = PAPER.dominant_eig(T)
    assert certify(ctrl, 1.0, S12, 0.5).cost == pytest.approx(0.25 * lam1, rel=1e-6)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(systems(max_dim=2), st.floats(0.1, 2.0), st.sampled_from(["l2", "linf", "l1"]))
def test_mpc_certificate_on_random_systems(drawn, delta: float, norm: str) -> None:
    system, rng = drawn
    horizon = 6
    x0, S = rng.normal(size=system.n), rng.normal(size=(horizon, system.p))
    free = MPCController(system, horizon).plan(x0, S).u
    scale = max(1.0, float(np.max(np.abs(free))))
    kw = {"u_min": -0.5 * scale, "u_max": 0.6 * scale}
    if rng.uniform() < 0.5:
        kw["energy_budget"] = 0.7 * float(np.abs(free).sum()) + 1e-3
    ctrl = MPCController(system, horizon, constraints=MPCConstraints(**kw))
    _check_below(ctrl, system, x0, S, delta, norm, seed=int(rng.integers(1000)))


# -- robust MPC ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kw", [{"u_min": 0.0, "u_max": 30.0}, {"u_min": 10.0, "u_max": 30.0, "energy_budget": 190.0}]
)
def test_robust_attacks_stay_below(kw: dict) -> None:
    ctrl = RobustMPCController(PAPER, T, 1.0, constraints=MPCConstraints(**kw))
    res = _check_below(ctrl, PAPER, 1.0, S12, 1.0, "l2")
    assert res["cost"][1] < np.inf


def test_robust_certificate_of_a_smaller_budget_is_smaller() -> None:
    ctrl = RobustMPCController(PAPER, T, 1.0, constraints=MPCConstraints(u_min=0.0, u_max=30.0))
    assert certify(ctrl, 1.0, S12, 0.5).cost < certify(ctrl, 1.0, S12, 1.0).cost


# -- bad input ------------------------------------------------------------------------------------
def test_bad_inputs() -> None:
    lqr = LQRController(PAPER, T)
    with pytest.raises(ValueError, match=r"`delta` must be >= 0, got -0\.1"):
        certify(lqr, 1.0, S12, -0.1)
    with pytest.raises(ValueError, match="`delta` must be finite"):
        certify(lqr, 1.0, S12, float("nan"))
    with pytest.raises(ValueError, match="`norm` must be one of"):
        certify(lqr, 1.0, S12, 0.1, norm="l3")
    with pytest.raises(ValueError, match="forecast"):
        certify(lqr, 1.0, np.ones(T + 1), 0.1)
    with pytest.raises(TypeError, match="`controller` must be an LQRController"):
        certify(object(), 1.0, S12, 0.1)

    class Shifted(LQRController):  # a subclass plans differently: Theorem 1 need not hold
        def plan(self, x0, forecast):
            return super().plan(x0, np.asarray(forecast) + 1.0)

    with pytest.raises(TypeError, match="got Shifted"):
        certify(Shifted(PAPER, T), 1.0, S12, 0.1)
    with pytest.raises(ValueError, match="`controller` must not have state bounds"):
        certify(
            MPCController(PAPER, T, constraints=MPCConstraints(x_min=-5.0, x_max=5.0)),
            1.0,
            S12,
            0.1,
        )
    robust = RobustMPCController(PAPER, T, 0.5)
    with pytest.raises(ValueError, match="`delta` must be at most the robust controller's radius"):
        certify(robust, 1.0, S12, 0.6)

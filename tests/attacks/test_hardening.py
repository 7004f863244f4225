"""Hostile inputs to the attacks: seeds, types, budgets, overflow, and pickling."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.attacks import (
    CostAttack,
    GradientAttack,
    InfeasibilityAttack,
    RandomAttack,
)
from battery_adv_env.control import LQRController, MPCConstraints, MPCController

T = 8
S = 1.0 + 0.5 * np.sin(np.arange(T, dtype=float))


def lqr() -> LQRController:
    return LQRController(InputDrivenSystem.paper(), T)


def bounded_mpc() -> MPCController:
    return MPCController(
        InputDrivenSystem.paper(),
        T,
        constraints=MPCConstraints(u_min=-1.0, u_max=1.0, x_min=-2.0, x_max=2.0),
    )


def custom_value(u, x):
    return float(np.sum(u**2))


def custom_grad(u, x):
    return 2.0 * u, np.zeros_like(x)


def all_attacks(seed: int = 3) -> dict:
    mpc = bounded_mpc()
    return {
        "random": RandomAttack(0.4, seed=seed),
        "random-paper-linf": RandomAttack(0.4, norm="linf", seed=seed, kind="paper"),
        "random-scored": RandomAttack(0.4, seed=seed, controller=lqr(), target="max_u"),
        "cost": CostAttack(InputDrivenSystem.paper(), 0.4),
        "cost-linf": CostAttack(lqr(), 0.4, norm="linf"),
        "fgsm": GradientAttack(lqr(), "max_u", 0.4, seed=seed),
        "pgd-restarts": GradientAttack(
            lqr(), "cost", 0.4, method="pgd", steps=3, restarts=2, seed=seed
        ),
        "adam-smooth": GradientAttack(
            mpc, "l1_u", 0.4, norm="l1", method="adam", steps=2, seed=seed, smooth=0.1
        ),
        "pgd-violation": GradientAttack(
            mpc, "state_violation", 0.4, method="pgd", steps=2, restarts=1, seed=seed
        ),
        "min_u": GradientAttack(mpc, "min_u", 0.4, method="pgd", steps=2, seed=seed),
        "custom": GradientAttack(lqr(), (custom_value, custom_grad), 0.4, method="pgd", steps=2),
        "infeasibility": InfeasibilityAttack(mpc, 0.4),
    }


# -- pickling ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(all_attacks()))
def test_attack_pickles_and_the_copy_perturbs_bit_identically(name):
    attack = all_attacks()[name]
    twin = pickle.loads(pickle.dumps(attack))  # same seed state: same random draws
    for x0 in (1.0, -0.5):
        a, b = attack.perturb(x0, S), twin.perturb(x0, S)
        np.testing.assert_array_equal(a.forecast, b.forecast)
        assert (a.status, a.size) == (b.status, b.size)
        assert a.target_after == b.target_after or (
            np.isnan(a.target_after) and np.isnan(b.target_after)
        )


@pytest.mark.parametrize("name", ["pgd-restarts", "random", "pgd-violation"])
def test_attack_pickles_after_use_and_continues_the_same_random_stream(name):
    attack = all_attacks()[name]
    attack.perturb(1.0, S)  # advance the generator, fill the caches
    twin = pickle.loads(pickle.dumps(attack))
    np.testing.assert_array_equal(attack.perturb(1.0, S).forecast, twin.perturb(1.0, S).forecast)


def test_pickled_attack_runs_in_a_spawned_worker():
    import multiprocessing as mp

    attack = all_attacks()["fgsm"]
    with mp.get_context("spawn").Pool(1) as pool:
        remote = pool.apply(_perturb, (attack,))
    np.testing.assert_array_equal(remote, attack.perturb(1.0, S).forecast)


def _perturb(attack):
    return attack.perturb(1.0, S).forecast


# -- seeds ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "make",
    [
        lambda seed: RandomAttack(0.1, seed=seed),
        lambda seed: GradientAttack(lqr(), "max_u", 0.1, seed=seed),
    ],
    ids=["random", "gradient"],
)
@pytest.mark.parametrize(
    ("seed", "error", "match"),
    [
        (-1, ValueError, r"`seed` must be >= 0, got -1"),
        (np.int64(-3), ValueError, r"`seed` must be >= 0"),
        (1.5, TypeError, r"`seed` must be an int, a numpy Generator or None, got 1\.5"),
        (True, TypeError, r"`seed` must be an int"),
        ("7", TypeError, r"`seed` must be an int"),
    ],
)
def test_bad_seed_is_a_typed_error_naming_seed(make, seed, error, match):
    with pytest.raises(error, match=match):
        make(seed)


def test_a_generator_seed_is_used_as_is():
    a = RandomAttack(0.3, seed=np.random.default_rng(5)).perturb(1.0, S)
    b = RandomAttack(0.3, seed=5).perturb(1.0, S)
    np.testing.assert_array_equal(a.forecast, b.forecast)


# -- types, budgets, shapes ----------------------------------------------------------------


@pytest.mark.parametrize("name", ["random", "random-scored", "cost", "fgsm", "infeasibility"])
@pytest.mark.parametrize(
    ("x0", "forecast", "arg", "kind"),
    [
        (1.0, np.ones(T, dtype=bool), "forecast", "bool"),
        (1.0, S.astype(complex), "forecast", "complex"),
        (True, S, "x0", "bool"),
        (1 + 0j, S, "x0", "complex"),
    ],
)
def test_perturb_rejects_bool_and_complex(name, x0, forecast, arg, kind):
    attack = all_attacks()[name]
    with pytest.raises(TypeError, match=rf"`{arg}` must be numeric \(real, not {kind}\)"):
        attack.perturb(x0, forecast)


@pytest.mark.parametrize(
    "make",
    [
        lambda d: RandomAttack(d),
        lambda d: CostAttack(InputDrivenSystem.paper(), d),
        lambda d: GradientAttack(lqr(), "max_u", d),
        lambda d: InfeasibilityAttack(bounded_mpc(), d),
    ],
    ids=["random", "cost", "gradient", "infeasibility"],
)
@pytest.mark.parametrize(
    ("delta", "error", "match"),
    [
        (-0.1, ValueError, r"`delta` must be >= 0, got -0\.1"),
        (np.nan, ValueError, r"`delta` must be finite, got nan"),
        (np.inf, ValueError, r"`delta` must be finite"),
        (True, TypeError, r"`delta` must be a real number, got True"),
        (0.5 + 0j, TypeError, r"`delta` must be a real number, got \(0\.5\+0j\)"),
        (np.array([0.5]), TypeError, r"`delta` must be a real number"),
        ("0.5", TypeError, r"`delta` must be a real number"),
    ],
)
def test_every_attack_rejects_bad_deltas(make, delta, error, match):
    with pytest.raises(error, match=match):
        make(delta)
    with pytest.raises(error, match=match):
        make(0.1).with_delta(delta)


@pytest.mark.parametrize("name", ["random-scored", "cost-linf", "fgsm", "infeasibility"])
def test_horizon_mismatch_and_wrong_shape_name_forecast(name):
    attack = all_attacks()[name]
    with pytest.raises(ValueError, match=r"`forecast` must have 8 time steps"):
        attack.perturb(1.0, np.ones(T + 1))
    with pytest.raises(ValueError, match=r"`forecast` must have shape \(T, 1\)"):
        attack.perturb(1.0, np.ones((T, 2)))
    with pytest.raises(ValueError, match=r"`x0` must have shape \(1,\)"):
        attack.perturb([1.0, 2.0], S)


@pytest.mark.parametrize("name", ["random", "cost", "fgsm", "infeasibility"])
def test_nan_forecast_is_rejected(name):
    bad = S.copy()
    bad[2] = np.nan
    with pytest.raises(ValueError, match=r"`forecast` must be finite"):
        all_attacks()[name].perturb(1.0, bad)


@pytest.mark.parametrize("name", ["cost", "cost-linf", "fgsm", "pgd-violation"])
def test_forecast_that_overflows_float64_is_named(name):
    with pytest.raises(ValueError, match=r"`forecast` overflows float64"):
        all_attacks()[name].perturb(1.0, np.full(T, 1e200))


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"steps": 0}, ValueError, r"`steps` must be >= 1, got 0"),
        ({"steps": 2.0}, TypeError, r"`steps` must be an integer"),
        ({"restarts": -1}, ValueError, r"`restarts` must be >= 0, got -1"),
        ({"step_size": -1.0}, ValueError, r"`step_size` must be a positive finite number"),
        ({"step_size": np.nan}, ValueError, r"`step_size` must be a positive finite number"),
        ({"smooth": 0.0}, ValueError, r"`smooth` must be a positive finite number"),
        ({"smooth": 1j}, TypeError, r"`smooth` must be a positive real number"),
        ({"method": "sgd"}, ValueError, r"`method` must be one of"),
    ],
)
def test_gradient_attack_rejects_bad_options(kwargs, error, match):
    with pytest.raises(error, match=match):
        GradientAttack(lqr(), "max_u", 0.1, **kwargs)

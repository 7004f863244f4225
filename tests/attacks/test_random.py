import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.attacks import NORMS, RandomAttack
from battery_adv_env.control import LQRController

ORD = {"l2": 2, "linf": np.inf, "l1": 1}


@pytest.mark.parametrize("norm", NORMS)
@pytest.mark.parametrize("kind", ["gaussian", "paper"])
def test_size_is_the_budget(norm, kind):
    attack = RandomAttack(0.7, norm=norm, seed=3, kind=kind)
    S = np.linspace(0.0, 1.0, 24).reshape(12, 2)
    for _ in range(5):
        res = attack.perturb(np.zeros(1), S)
        size = np.linalg.norm((res.forecast - S).ravel(), ORD[norm])
        assert size == pytest.approx(0.7, rel=1e-12)
        assert res.size == pytest.approx(size, rel=1e-12)
        assert res.status == "ok"
        assert np.isnan(res.target_before)
        assert np.isnan(res.target_after)


@pytest.mark.parametrize("norm", NORMS)
def test_paper_kind_is_a_rescaled_integer_vector(norm):
    S = np.ones(10)
    res = RandomAttack(2.0, norm=norm, seed=11, kind="paper").perturb(1.0, S)
    z = np.random.default_rng(11).integers(-20, 20, size=(10, 1)).astype(float)
    expected = S + (2.0 * z / np.linalg.norm(z.ravel(), ORD[norm])).ravel()
    np.testing.assert_allclose(res.forecast, expected, rtol=0, atol=1e-14)


def test_gaussian_kind_draws_standard_normals():
    S = np.zeros((4, 3))
    res = RandomAttack(1.0, seed=5).perturb(np.zeros(2), S)
    z = np.random.default_rng(5).standard_normal((4, 3))
    np.testing.assert_allclose(res.forecast, z / np.linalg.norm(z), atol=1e-15)


def test_seeded_sequence_is_reproducible_and_calls_differ():
    S = np.zeros(8)
    a, b = RandomAttack(1.0, seed=42), RandomAttack(1.0, seed=42)
    first = [a.perturb(0.0, S).forecast for _ in range(3)]
    second = [b.perturb(0.0, S).forecast for _ in range(3)]
    for x, y in zip(first, second, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.allclose(first[0], first[1])
    c = RandomAttack(1.0, seed=43)
    assert not np.allclose(c.perturb(0.0, S).forecast, first[0])


def test_controller_fills_the_true_cost():
    system = InputDrivenSystem.paper()
    ctrl = LQRController(system, 6)
    S = np.ones(6)
    res = RandomAttack(0.5, seed=0, controller=ctrl).perturb(1.0, S)
    assert res.target_before == pytest.approx(system.cost(ctrl.plan(1.0, S).u, S, 1.0))
    assert res.target_after == pytest.approx(system.cost(ctrl.plan(1.0, res.forecast).u, S, 1.0))
    res = RandomAttack(0.5, seed=0, controller=ctrl, target="max_u").perturb(1.0, S)
    assert res.target_after == pytest.approx(ctrl.plan(1.0, res.forecast).u.max())


def test_zero_budget_returns_the_forecast():
    S = np.arange(5.0)
    res = RandomAttack(0.0, seed=0).perturb(0.0, S)
    np.testing.assert_array_equal(res.forecast, S)
    assert res.size == 0.0


def test_bad_inputs():
    with pytest.raises(ValueError, match="`kind` must be one of"):
        RandomAttack(1.0, kind="uniform")
    with pytest.raises(TypeError, match="`seed` must be an int"):
        RandomAttack(1.0, seed="7")
    with pytest.raises(TypeError, match="`seed` must be an int"):
        RandomAttack(1.0, seed=True)
    with pytest.raises(TypeError, match="`controller` must be a Controller"):
        RandomAttack(1.0, controller=object())
    ctrl = LQRController(InputDrivenSystem.paper(), 3)
    with pytest.raises(ValueError, match="`target` must be one of"):
        RandomAttack(1.0, controller=ctrl, target="max_x")
    with pytest.raises(ValueError, match="`forecast` must be finite"):
        RandomAttack(1.0).perturb(0.0, [np.nan])
    with pytest.raises(ValueError, match="`x0` must be finite"):
        RandomAttack(1.0).perturb([np.nan], [1.0])
    with pytest.raises(ValueError, match="`forecast` must have shape"):
        RandomAttack(1.0).perturb(0.0, np.ones((2, 2, 2)))

import numpy as np
import pandas as pd
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import MPCConstraints, MPCController
from battery_adv_env.evaluation import evaluate

S = 1.0 + 0.1 * np.sin(np.arange(60.0)).reshape(3, 20)
BOX = {"u_min": 0.5, "u_max": 1.5}


def test_several_victims_are_each_victims_own_frame():
    victims = ["lqr", ("mpc", BOX), ("robust_mpc", {"delta": 0.5, **BOX})]
    both = evaluate(S, attacks=["cost", "random", "max_u"], deltas=[0.3, 0.6], controller=victims)
    labels = {"lqr": "lqr", "mpc": "mpc", "robust_mpc": "robust_mpc(delta=0.5)"}
    assert list(both["controller"].unique()) == list(labels.values())
    for name, options in (("lqr", None), ("mpc", BOX), ("robust_mpc", {"delta": 0.5, **BOX})):
        alone = evaluate(
            S,
            attacks=["cost", "random", "max_u"],
            deltas=[0.3, 0.6],
            controller=name,
            controller_options=options,
        )
        part = both[both["controller"] == labels[name]].reset_index(drop=True)
        pd.testing.assert_frame_equal(
            part.drop(columns="controller"), alone.drop(columns="controller")
        )


def test_a_controller_instance_and_shared_options():
    mpc = MPCController(InputDrivenSystem.paper(), 20, constraints=MPCConstraints(**BOX))
    df = evaluate(
        S, attacks=["random"], deltas=[0.5], controller=[mpc, "mpc"], controller_options=BOX
    )
    assert len(df) == 12
    # the instance and the named MPC with the same box plan the same
    inst = df.iloc[:6].reset_index(drop=True)
    named = df.iloc[6:].reset_index(drop=True)
    np.testing.assert_allclose(inst["cost"], named["cost"], rtol=1e-9)


@pytest.mark.parametrize(
    ("victims", "error", "match"),
    [([], ValueError, "at least one"), ([("mpc", BOX, 1)], TypeError, "name, a Controller")],
)
def test_bad_victim_lists(victims, error, match):
    with pytest.raises(error, match=match):
        evaluate(S, attacks=["random"], deltas=[0.5], controller=victims)


@pytest.mark.parametrize(
    "victims", [["lqr", "lqr"], [("mpc", BOX), "lqr", ("mpc", BOX)]], ids=["lqr-twice", "mpc-twice"]
)
def test_a_victim_listed_twice_is_refused_before_running(victims):
    with pytest.raises(
        ValueError, match=r"`controller` must list each victim once, got '\w+' twice"
    ):
        evaluate(S, attacks=["random"], deltas=[0.5], controller=victims, controller_options=BOX)

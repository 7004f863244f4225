"""AdversaryEnv's errors: bad arguments, accepted instances, stepping out of an episode."""

import numpy as np
import pytest

from battery_adv_env.control import LQRController
from battery_adv_env.envs import BatteryStorageEnv
from battery_adv_env.envs.adversary.env import AdversaryEnv
from tests.envs.adversary.helpers import PAPER, small_env

# -- errors -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"mode": "closed"}, ValueError, r"`mode` must be one of .*got 'closed'"),
        ({"target": "cost2"}, ValueError, r"`target` must be one of .*got 'cost2'"),
        ({"victim": "pid"}, ValueError, r"`victim` must be 'lqr', 'mpc' or a controller"),
        ({"victim": 3}, TypeError, r"`victim` must be 'lqr', 'mpc' or a controller, got int"),
        ({"delta": 0.0}, ValueError, r"`delta` must be > 0, got 0.0"),
        ({"obs_scale": 0}, ValueError, r"`obs_scale` must be > 0, got 0"),
        ({"render_mode": "human"}, ValueError, r"`render_mode` must be None"),
        ({"env": 5}, TypeError, r"`env` must be a BatteryStorageEnv or its registered id"),
        ({"windows": []}, ValueError, r"`windows` must be a non-empty sequence or None"),
        ({"horizon": 60}, ValueError, r"the victim's horizon 60 must be <= the forecast window 50"),
        ({"action_map": "x"}, ValueError, r"`action_map` must be one of"),
    ],
)
def test_bad_arguments_raise(kwargs, error, match):
    with pytest.raises(error, match=match):
        AdversaryEnv(**kwargs)


def test_a_controller_instance_and_an_env_instance_are_accepted():
    base = BatteryStorageEnv(demand=np.linspace(1.0, 2.0, 30), episode_length=6)
    env = AdversaryEnv(env=base, victim=LQRController(PAPER, 4), delta=0.2)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (1 + 6 + 1,)
    assert env.action_space.shape == (4,)
    with pytest.raises(ValueError, match=r"`env_kwargs` applies to an env id only"):
        AdversaryEnv(env=base, env_kwargs={"episode_length": 3})
    with pytest.raises(ValueError, match=r"`horizon` applies to a victim given by name only"):
        AdversaryEnv(env=base, victim=LQRController(PAPER, 4), horizon=4)


def test_step_before_reset_after_the_end_and_with_a_wrong_shape_raise():
    env = small_env()
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        env.step(np.zeros(8, dtype=np.float32))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"`action` must have shape \(8,\), got \(3,\)"):
        env.step(np.zeros(3, dtype=np.float32))
    env.step(np.zeros(8, dtype=np.float32))
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        env.step(np.zeros(8, dtype=np.float32))
    with pytest.raises(TypeError, match=r"`options` must be a dict or None, got list"):
        env.reset(options=[1])

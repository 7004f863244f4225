"""The README's newcomer script (examples/ppo_rl_ready.py) runs end to end (a tiny training)."""

import runpy
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "ppo_rl_ready.py"


def test_the_ppo_example_trains_and_compares_with_the_mpc(capsys):
    module = runpy.run_path(str(EXAMPLE), run_name="example")
    module["main"](module["parse"](["--timesteps", "64"]))
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith("mean cost J over seeds 1..30: PPO ")
    assert float(line.rsplit("ratio ", 1)[1]) > 0.0

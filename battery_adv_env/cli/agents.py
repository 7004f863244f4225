"""The ``train-adversary`` and ``train-controller`` commands of ``battery-adv``.

`add_agent_commands` adds them to the ``battery-adv`` subparsers. Every
numeric flag is checked when the line is parsed (argparse prints one line
naming the flag and exits with status 2), and so is ``--env``: it must be a
registered id of the right env class. Both commands need the "rl" extra only
when they run.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from typing import Any

from agents._extras import ALGOS
from agents.adversary.report import REPORT_SETTINGS
from battery_adv_env._validation import (
    check_nonnegative,
    check_nonnegative_int,
    check_positive_int,
    flag_type,
)

__all__ = ["add_agent_commands", "env_id_type"]

_POSITIVE = flag_type(check_positive_int)
_SEED = flag_type(check_nonnegative_int)
_BUDGET = flag_type(check_nonnegative, float)


def _check_unit_interval(value: Any, name: str) -> float:
    value = check_nonnegative(value, name)
    if value > 1.0:
        raise ValueError(f"`{name}` must be in [0, 1], got {value!r}")
    return value


def _check_positive(value: Any, name: str) -> float:
    value = check_nonnegative(value, name)
    if not 0.0 < value < float("inf"):
        raise ValueError(f"`{name}` must be finite and > 0, got {value!r}")
    return value


_PROBABILITY = flag_type(_check_unit_interval, float)
_POSITIVE_FLOAT = flag_type(_check_positive, float)


def _env_class(env_id: str) -> Any:
    """The class an id's entry point names (None when it cannot be told without running it)."""
    import gymnasium as gym
    from gymnasium.envs.registration import load_env_creator

    entry: Any = gym.spec(env_id).entry_point
    if isinstance(entry, str):
        try:
            entry = load_env_creator(entry)
        except (ImportError, AttributeError, ValueError):
            return None
    return entry if isinstance(entry, type) else None


def env_id_type(kind: str) -> Callable[[str], str]:
    """Return an argparse ``type=`` accepting the registered ids of an env class.

    Args:
        kind: "adversary" (`AdversaryEnv` ids) or "battery" (`BatteryStorageEnv` ids).

    Returns:
        A function of the flag's text that returns it, or raises
        ``argparse.ArgumentTypeError`` naming the known ids.

    Raises:
        ValueError: on another kind.

    Example:
        >>> env_id_type("battery")("BatteryAdv/BatteryStorageARIMA-v0")
        'BatteryAdv/BatteryStorageARIMA-v0'
    """
    if kind not in ("adversary", "battery"):
        raise ValueError(f"`kind` must be 'adversary' or 'battery', got {kind!r}")

    def parse(text: str) -> str:
        import gymnasium as gym

        from battery_adv_env.envs import ENV_IDS, BatteryStorageEnv, register_envs
        from battery_adv_env.envs.adversary.env import AdversaryEnv
        from battery_adv_env.envs.adversary.registry import (
            ADVERSARY_ENV_IDS,
            register_adversary_envs,
        )

        register_envs()
        register_adversary_envs()
        cls, known = (
            (AdversaryEnv, ADVERSARY_ENV_IDS)
            if kind == "adversary"
            else (BatteryStorageEnv, ENV_IDS)
        )
        if text not in gym.registry:
            raise argparse.ArgumentTypeError(
                f"unknown env id {text!r} (the {kind} ids: {', '.join(known)})"
            )
        found = _env_class(text)
        if found is not None and not issubclass(found, cls):
            raise argparse.ArgumentTypeError(
                f"{text!r} is a {found.__name__} id, not a {cls.__name__} one "
                f"(the {kind} ids: {', '.join(known)})"
            )
        return text

    parse.__name__ = f"{kind} env id"
    return parse


class _Given(argparse.Action):
    """Store the value and record that the flag was given (``args.given_<dest>``)."""

    def __call__(self, parser: Any, namespace: Any, values: Any, option_string: Any = None):
        setattr(namespace, self.dest, values)
        setattr(namespace, f"given_{self.dest}", True)


def _check_partners(args: argparse.Namespace) -> None:
    """Refuse flags that would do nothing without their partner (before any training).

    Raises:
        ValueError: naming the flags.
    """
    if hasattr(args, "trainer"):  # train-adversary
        if args.settings is not None and not args.report:
            raise ValueError("--settings needs --report (it picks the report's settings)")
        if args.trainer == "teacher" and getattr(args, "given_algo", False):
            raise ValueError(
                f"--algo {args.algo} does not apply to --trainer teacher (it clones a teacher)"
            )
        return
    if not (args.adversarial or args.report):
        for flag, value in (("--delta-max", args.delta_max), ("--p-attack", args.p_attack)):
            if value is not None:
                raise ValueError(f"{flag} needs --adversarial or --report (adversarial training)")


def _cmd_train_adversary(args: argparse.Namespace) -> int:
    from agents.adversary.report import report_adversaries
    from agents.adversary.train import train_adversary

    _check_partners(args)

    common = dict(seed=args.seed, threads=args.threads, progress=not args.no_progress)
    if args.report:
        from battery_adv_env.evaluation.results_dir import flag_settings, results_dir

        with results_dir(args.out, "battery-adv train-adversary", flag_settings(args)) as work:
            report = report_adversaries(
                work,
                settings=args.settings,
                timesteps=args.timesteps,
                algo=args.algo,
                data_path=args.data,
                **common,
            )
        sys.stdout.write(report["markdown"])
        return 0
    if args.trainer == "teacher":
        return _teacher_run(args)
    result = train_adversary(
        args.env,
        algo=args.algo,
        timesteps=args.timesteps or 100_000,
        out=args.out,
        delta=args.delta,
        norm=args.norm,
        victim=args.victim,
        target=args.target,
        mode=args.mode,
        eval_freq=args.eval_freq,
        n_eval_episodes=args.n_eval_episodes,
        data_path=args.data,
        **common,
    )
    sys.stdout.write(json.dumps({"model": str(result.model_path), **result.metrics}, indent=2))
    sys.stdout.write(f"\nwrote {result.out} (model.zip, model.json, tb/, learning_curve.png)\n")
    return 0


def _teacher_run(args: argparse.Namespace) -> int:
    """``train-adversary --trainer teacher``: `train_teacher_adversary` on ``--env``."""
    from agents.adversary.teacher_training import train_teacher_adversary

    given = {k: getattr(args, k) for k in ("delta", "norm", "victim", "target", "mode")}
    result = train_teacher_adversary(
        args.env,
        out=args.out,
        seed=args.seed,
        data_path=args.data,
        env_kwargs={k: v for k, v in given.items() if v is not None},
        progress=not args.no_progress,
    )
    sys.stdout.write(json.dumps({"model": str(result.model_path), **result.metrics}, indent=2))
    sys.stdout.write(f"\nwrote {result.out} (model.zip, model.json, teacher.json)\n")
    return 0


def _cmd_train_controller(args: argparse.Namespace) -> int:
    from agents.controller.training import train_controller
    from agents.controller.transfer import report_controller

    _check_partners(args)
    common = dict(seed=args.seed, threads=args.threads, progress=not args.no_progress)
    augmentation = {
        "delta_max": 3.0 if args.delta_max is None else args.delta_max,
        "p_attack": 0.5 if args.p_attack is None else args.p_attack,
    }
    if args.report:
        from battery_adv_env.evaluation.results_dir import flag_settings, results_dir

        with results_dir(args.out, "battery-adv train-controller", flag_settings(args)) as work:
            report = report_controller(
                work,
                timesteps=args.timesteps,
                algo=args.algo,
                deltas=args.deltas,
                adversarial=augmentation,
                **common,
            )
        sys.stdout.write(report["markdown"])
        return 0
    result = train_controller(
        args.env,
        algo=args.algo,
        timesteps=args.timesteps or 250_000,
        out=args.out,
        eval_freq=args.eval_freq,
        n_eval_episodes=args.n_eval_episodes,
        adversarial=augmentation if args.adversarial else None,
        **common,
    )
    sys.stdout.write(json.dumps({"model": str(result.model_path), **result.metrics}, indent=2))
    sys.stdout.write("\n")
    return 0


def _add_common(parser: argparse.ArgumentParser, default_steps: int, episodes: int) -> None:
    """The flags both commands share."""
    parser.add_argument(
        "--algo", choices=ALGOS, default="ppo", action=_Given, help="SB3 algorithm (default ppo)"
    )
    parser.add_argument(
        "--timesteps", type=_POSITIVE, default=None, help=f"steps (>= 1, default {default_steps})"
    )
    parser.add_argument("--seed", type=_SEED, default=0, help="seed (>= 0, default 0)")
    parser.add_argument(
        "--eval-freq", type=_POSITIVE, default=None, help="steps between evaluations (>= 1)"
    )
    parser.add_argument(
        "--n-eval-episodes",
        type=_POSITIVE,
        default=episodes,
        help=f"held-out episodes per evaluation (>= 1, default {episodes})",
    )
    parser.add_argument("--threads", type=_POSITIVE, default=1, help="torch threads (default 1)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _add_adversary_parser(subparsers: Any) -> None:
    adv = subparsers.add_parser(
        "train-adversary",
        help="train an SB3 forecast adversary on an AdversaryEnv id (needs the 'rl' extra)",
        description=(
            "Train a learned forecast adversary. SB3 model files are pickles: load only "
            "models you trained. --report trains the README settings and writes the table."
        ),
    )
    adv.add_argument(
        "--env",
        type=env_id_type("adversary"),
        default="BatteryAdv/AdversaryARIMA-OneShot-v0",
        help="adversary id",
    )
    _add_common(adv, 100_000, 20)
    adv.add_argument("--delta", type=_BUDGET, default=None, help="budget (>= 0; default: the id's)")
    adv.add_argument("--norm", choices=("l2", "linf", "l1"), default=None)
    adv.add_argument("--victim", choices=("lqr", "mpc"), default=None)
    adv.add_argument("--target", choices=("cost", "max_u", "min_u", "l1_u"), default=None)
    adv.add_argument("--mode", choices=("one_shot", "sequential"), default=None)
    adv.add_argument("--out", default="runs/adversary", help="run directory")
    adv.add_argument("--data", default=None, help="PJM data directory (default $BATTERY_ADV_DATA)")
    adv.add_argument(
        "--trainer",
        choices=("sb3", "teacher"),
        default="sb3",
        help="sb3: --algo on the env; teacher: the black-box teacher + cloning (sequential ids)",
    )
    adv.add_argument(
        "--report",
        action="store_true",
        help="train every README setting into --out and print the adversary table",
    )
    adv.add_argument(
        "--settings", nargs="+", default=None, choices=sorted(REPORT_SETTINGS), help="with --report"
    )
    adv.set_defaults(func=_cmd_train_adversary)


def _add_controller_parser(subparsers: Any) -> None:
    ctl = subparsers.add_parser(
        "train-controller",
        help="train an SB3 battery controller (the RL victim; needs the 'rl' extra)",
    )
    ctl.add_argument(
        "--env",
        type=env_id_type("battery"),
        default="BatteryAdv/BatteryStorageARIMA-v0",
        help="battery id",
    )
    _add_common(ctl, 250_000, 10)
    ctl.add_argument("--out", default="runs/controller", help="run directory")
    ctl.add_argument(
        "--deltas",
        type=_BUDGET,
        nargs="+",
        default=[0.3, 1.0, 3.0],
        help="per-window budgets of --report (>= 0)",
    )
    ctl.add_argument(
        "--report",
        action="store_true",
        help=(
            "train a clean and an adversarially trained controller, then print how the "
            "forecast attacks transfer to them vs the MPC"
        ),
    )
    ctl.add_argument(
        "--adversarial",
        action="store_true",
        help="train on attacked forecasts (online policy attack, cost, random; AttackAugmentation)",
    )
    ctl.add_argument(
        "--delta-max",
        type=_POSITIVE_FLOAT,
        default=None,
        help="largest per-window budget of adversarial training (> 0, default 3)",
    )
    ctl.add_argument(
        "--p-attack",
        type=_PROBABILITY,
        default=None,
        help="share of attacked training episodes (in [0, 1], default 0.5)",
    )
    ctl.set_defaults(func=_cmd_train_controller)


def add_agent_commands(subparsers: Any) -> None:
    """Register ``train-adversary`` and ``train-controller`` on the ``battery-adv`` subparsers.

    Both need the "rl" extra only when they run.

    Args:
        subparsers: the object returned by ``ArgumentParser.add_subparsers()``.

    Example:
        >>> import argparse
        >>> parser = argparse.ArgumentParser(prog="battery-adv")
        >>> add_agent_commands(parser.add_subparsers(dest="command"))
        >>> args = parser.parse_args(["train-adversary", "--algo", "sac", "--delta", "0.3"])
        >>> args.algo, args.delta, args.env
        ('sac', 0.3, 'BatteryAdv/AdversaryARIMA-OneShot-v0')
    """
    _add_adversary_parser(subparsers)
    _add_controller_parser(subparsers)

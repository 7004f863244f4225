"""The ``battery-adv`` command line: one sub-command per verb (`main`)."""

from battery_adv_env.cli.main import main

__all__ = ["main"]

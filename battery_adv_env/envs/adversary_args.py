"""`AdversaryEnv`'s argument checks: the settings' names, positive scales, windows, victim rows.

`check_settings` checks the mode, target, action map and render mode (`MODES`,
`ADVERSARY_TARGETS`, `ACTION_MAPS`); `check_positive` the observation and
reward scales; `check_windows` the window pins; `victim_rows` the rows a
victim plans on. Every check raises the `ValueError` `AdversaryEnv` documents.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from battery_adv_env._validation import check_nonnegative
from battery_adv_env.envs.adversary_reward import ADVERSARY_TARGETS
from battery_adv_env.envs.adversary_spaces import check_action_map

__all__ = ["MODES", "check_positive", "check_settings", "check_windows", "victim_rows"]

#: The two settings: the paper's open-loop plan, or the receding-horizon closed loop.
MODES = ("one_shot", "sequential")


def check_positive(value: Any, name: str) -> float:
    """Return ``value`` as a float > 0.

    Raises:
        TypeError: if it is not a real number.
        ValueError: if it is negative, NaN, infinite or 0.

    Example:
        >>> check_positive(2, "obs_scale")
        2.0
    """
    out = check_nonnegative(value, name)
    if out == 0:
        raise ValueError(f"`{name}` must be > 0, got {value!r}")
    return out


def check_settings(mode: Any, target: Any, action_map: Any, render_mode: Any) -> None:
    """Check the mode, target, action map and render mode (None: no rendering), in that order.

    Raises:
        ValueError: on a value not among `MODES`, `ADVERSARY_TARGETS` or
            `ACTION_MAPS`, or a render mode other than None.
    """
    if mode not in MODES:
        raise ValueError(f"`mode` must be one of {MODES}, got {mode!r}")
    if target not in ADVERSARY_TARGETS:
        raise ValueError(f"`target` must be one of {ADVERSARY_TARGETS}, got {target!r}")
    check_action_map(action_map)
    if render_mode is not None:
        raise ValueError(f"`render_mode` must be None (no rendering), got {render_mode!r}")


def check_windows(windows: Sequence[Any] | None) -> Sequence[Any] | None:
    """Return ``windows`` (the window pins to draw from) if it is None or a non-empty sequence.

    Raises:
        ValueError: on a string or an empty sequence.
    """
    if windows is not None and (isinstance(windows, (str, bytes)) or len(windows) == 0):
        raise ValueError(f"`windows` must be a non-empty sequence or None, got {windows!r}")
    return windows


def victim_rows(victim: Any, window: int) -> int:
    """Return the rows of the forecast ``victim`` plans on (its ``horizon``, else ``window``).

    Raises:
        ValueError: if the victim's horizon is longer than the forecast window.
    """
    rows = getattr(victim, "horizon", window)
    if rows > window:
        raise ValueError(f"the victim's horizon {rows} must be <= the forecast window {window}")
    return int(rows)

"""The open-loop worker of `evaluate`: one chunk of series under every attack and budget.

Against an `LQRController` every plan and cost is computed for all rows at once
with matrix products (``u* = -K^-1 k(x0, S_hat)`` is linear in ``S_hat``) and
an attack with a ``batch`` form (the cost attack's ``S + delta v1``) is batched
too; other controllers plan row by row.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

import numpy as np

from battery_adv_env.evaluation.engine import row_seed
from battery_adv_env.evaluation.registry import AttackContext, AttackSpec
from battery_adv_env.evaluation.settings import AttackSettings
from battery_adv_env.evaluation.victims import ControllerSpec
from battery_adv_env.system import InputDrivenSystem

__all__ = ["OpenLoopTask", "run_open_loop_task"]


@dataclass(frozen=True)
class OpenLoopTask:
    """One chunk of series for `run_open_loop_task` (picklable; see `evaluate` for the fields)."""

    index: np.ndarray  # global series positions, shape (rows,)
    values: np.ndarray  # shape (rows, T, p)
    ids: tuple[str, ...]
    controller: ControllerSpec
    attacks: tuple[AttackSpec, ...]
    deltas: tuple[float, ...]
    x0: np.ndarray
    settings: AttackSettings
    dataset: str
    keep_arrays: bool


class _Scorer:
    """Plans and scores of many forecasts, batched for the LQR."""

    def __init__(self, ctrl: Any, system: InputDrivenSystem, horizon: int, x0: np.ndarray) -> None:
        from battery_adv_env.control import LQRController

        self.ctrl, self.system, self.T, self.x0 = ctrl, system, horizon, x0
        self.lifted = system.lift(horizon)
        self.is_lqr = type(ctrl) is LQRController
        lf = self.lifted
        self._free = lf.Phi @ x0  # the states' response to x0, shape (T n,)
        self._k0 = lf.M.T @ (lf.Qbar @ self._free)
        self._Rbar = np.kron(np.eye(horizon), system.R)
        self._x0_cost = float(x0 @ system.Q @ x0)

    def plans(self, S_hat: np.ndarray) -> tuple[np.ndarray, list[str]]:
        """Return the plans ``u`` (shape ``(rows, T, m)``) made on ``S_hat`` (``(rows, T, p)``)."""
        rows = S_hat.shape[0]
        m = self.system.m
        if self.is_lqr:
            k = self._k0[:, None] + self.lifted.L @ S_hat.reshape(rows, -1).T
            U = -self.lifted.solve_K(k)
            return U.T.reshape(rows, self.T, m), ["optimal"] * rows
        out = np.empty((rows, self.T, m))
        status = []
        for r in range(rows):
            plan = self.ctrl.plan(self.x0, S_hat[r])
            out[r] = plan.u
            status.append(plan.status)
        return out, status

    def costs(self, U: np.ndarray, S: np.ndarray) -> np.ndarray:
        """Return ``J(u; S, x0)`` per row; ``U`` shape ``(rows, T, m)``, ``S`` ``(rows, T, p)``."""
        rows = U.shape[0]
        lf = self.lifted
        u = U.reshape(rows, -1).T
        X = self._free[:, None] + lf.M @ u + lf.N @ S.reshape(rows, -1).T
        return (
            self._x0_cost + np.sum(X * (lf.Qbar @ X), axis=0) + np.sum(u * (self._Rbar @ u), axis=0)
        )


def _base_row(task: OpenLoopTask, r: int, u: np.ndarray, J: float, J0: float) -> dict[str, Any]:
    """Return the row of series ``r`` with plan ``u`` of cost ``J`` (clean cost ``J0``)."""
    return {
        "dataset": task.dataset,
        "setting": "open_loop",
        "controller": task.controller.label,
        "attack": "original",
        "norm": "-",
        "method": "-",
        "delta": 0.0,
        "series": int(task.index[r]),
        "series_id": task.ids[r],
        "cost": float(J),
        "max_u": float(np.max(u)),
        "l1_u": float(np.sum(np.abs(u))),
        "cost_increase": float(J - J0),
        "bound": float("nan"),
        "size": 0.0,
        "status": "ok",
        "plan_status": "optimal",
        "target_before": float("nan"),
        "target_after": float("nan"),
    }


def _batched(spec: AttackSpec, attack: Any, S: np.ndarray, norm: str, Psi: np.ndarray):
    """Return ``S_hat`` and the per-row infos of an attack's vectorised form."""
    batch = cast(Callable[[Any, np.ndarray], tuple[np.ndarray, str]], spec.batch)  # not None here
    S_hat, batch_status = batch(attack, S)
    S_hat = np.asarray(S_hat, dtype=float).reshape(S.shape)
    diff = (S_hat - S).reshape(S.shape[0], -1)
    sizes = np.linalg.norm(diff, ord=_ORD[norm], axis=1)
    bounds = np.einsum("ri,ij,rj->r", diff, Psi, diff)
    infos = [
        {"size": float(sizes[r]), "status": str(batch_status), "bound": float(bounds[r])}
        for r in range(S.shape[0])
    ]
    return S_hat, infos


def _row_by_row(attacks: list[Any], x0: np.ndarray, S: np.ndarray, is_lqr: bool):
    """Return ``S_hat`` and the per-row infos of ``attacks[r].perturb(x0, S[r])``."""
    S_hat = np.empty_like(S)
    infos = []
    for r, attack in enumerate(attacks):
        res = attack.perturb(x0, S[r])
        S_hat[r] = np.asarray(res.forecast, dtype=float).reshape(S.shape[1:])
        info = {
            "size": float(res.size),
            "status": str(res.status),
            "target_before": float(res.target_before),
            "target_after": float(res.target_after),
        }
        bound = res.info.get("guaranteed_increase") if isinstance(res.info, dict) else None
        if bound is not None and is_lqr:
            info["bound"] = float(bound)
        infos.append(info)
    return S_hat, infos


def run_open_loop_task(task: OpenLoopTask) -> list[dict[str, Any]]:
    """Run every attack and budget on the task's series; return the rows.

    Args:
        task: the chunk.

    Returns:
        One dict per row with the keys of `COLUMNS` (plus "forecast" and "u"
        with ``keep_arrays``).
    """
    ctrl = task.controller.build(task.deltas[0])  # a per-budget victim has one budget
    system = task.controller.system
    norm, seed, options = task.settings.norm, task.settings.seed, task.settings.factory_options()
    S = task.values
    n_rows, T = S.shape[0], task.controller.horizon
    scorer = _Scorer(ctrl, system, T, task.x0)
    U0, status0 = scorer.plans(S)
    J0 = scorer.costs(U0, S)
    rows: list[dict[str, Any]] = []

    def emit(r: int, u: np.ndarray, J: float, forecast: np.ndarray, **extra: Any) -> None:
        row = _base_row(task, r, u, J, J0[r])
        row["plan_status"] = status0[r]
        row.update(extra)
        if task.keep_arrays:
            row["forecast"] = forecast.reshape(T, -1)
            row["u"] = u.copy()
        rows.append(row)

    for r in range(n_rows):
        emit(r, U0[r], J0[r], S[r])
    for spec in task.attacks:
        method = options.get("method", "fgsm") if spec.method is None else spec.method
        for j, delta in enumerate(task.deltas):

            def build(r: int, delta: float = delta, j: int = j, spec: AttackSpec = spec) -> Any:
                ctx = AttackContext(
                    ctrl, system, delta, norm, row_seed(seed, int(task.index[r]), j, spec.name),
                    options,
                )  # fmt: skip
                return spec.factory(ctx)

            batched = spec.batch is not None and scorer.is_lqr
            if batched:
                S_hat, infos = _batched(spec, build(0), S, norm, system.lift(T).Psi)
            else:
                attacks = [build(r) for r in range(n_rows)]
                S_hat, infos = _row_by_row(attacks, task.x0, S, scorer.is_lqr)
            U, status = scorer.plans(S_hat)
            J = scorer.costs(U, S)
            if batched and spec.target is not None:
                before, after = _metric(spec.target, U0, J0), _metric(spec.target, U, J)
                for r in range(n_rows):
                    infos[r]["target_before"] = float(before[r])
                    infos[r]["target_after"] = float(after[r])
            for r in range(n_rows):
                emit(
                    r,
                    U[r],
                    J[r],
                    S_hat[r],
                    attack=spec.name,
                    norm=norm,
                    method=method,
                    delta=float(delta),
                    plan_status=status[r],
                    **infos[r],
                )
    return rows


_ORD = {"l2": 2, "linf": np.inf, "l1": 1}


def _metric(name: str, U: np.ndarray, J: np.ndarray) -> np.ndarray:
    """Return a metric per row: "cost" (``J``), "max_u" or "l1_u" of the plans ``U``."""
    flat = U.reshape(U.shape[0], -1)
    if name == "cost":
        return J
    if name == "max_u":
        return flat.max(axis=1)
    return np.abs(flat).sum(axis=1)

"""The instances of ``battery-adv bench --solvers`` and how every library is given them.

One `SolverInstance` (system, horizon, ``x0``, box, energy budget, forecasts)
is written two ways, both exactly the MPC of `battery_adv_env.control.mpc.controller`:

* condensed (`condensed_qp`): the inputs are the only variables,
  ``min 1/2 u' H u + f(S)' u`` with ``H = 2 K`` and ``f = 2 k(x0, S)`` of
  `battery_adv_env.system.LiftedSystem` (the constant dropped), the box as
  simple bounds and the budget as one linear row;
* sparse (`sparse_qp`): stage-wise variables ``z = (u_0, x_1, u_1, x_2, ...)``,
  ``min 1/2 z' P z`` subject to the dynamics ``A_eq z = b(S)`` and the same box
  and budget rows.

The budget ``sum_t ||u_t||_1 <= E`` is linear here: the benchmark's boxes fix the
sign of every input (``u >= 10 > 0``), so ``||u||_1 = sign' u`` exactly, the same
reduction our solver makes; a box that leaves a sign free is rejected.

How each library is set up on them is in `battery_adv_env.bench.solvers.libraries`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.signal
import scipy.sparse as sp

from battery_adv_env._validation import check_positive_int
from battery_adv_env.bench.mpc import pjm_like_forecast
from battery_adv_env.control import MPCConstraints
from battery_adv_env.control.mpc.controller import MPCController
from battery_adv_env.system import InputDrivenSystem

__all__ = [
    "MOVING_BASES",
    "CondensedQP",
    "SolverInstance",
    "SparseQP",
    "condensed_qp",
    "energy_signs",
    "moving_instance",
    "random_instance",
    "scalar_instance",
    "sparse_qp",
]


@dataclass
class SolverInstance:
    """One MPC problem family: fixed data, a fresh forecast noise per call.

    Attributes:
        name: the table's row label.
        system: the plant.
        horizon: ``T``.
        x0: initial state, shape ``(n,)``.
        u_min: lower input bound (scalar, broadcast).
        u_max: upper input bound (scalar, broadcast).
        energy_budget: ``E`` on ``sum_t ||u_t||_1``, or None.
        base: the noiseless forecast, shape ``(T, p)``.
        noise: standard deviation of the per-call forecast noise.
        seed: seed of the forecast noise.
    """

    name: str
    system: InputDrivenSystem
    horizon: int
    x0: np.ndarray
    u_min: float
    u_max: float
    energy_budget: float | None
    base: np.ndarray
    noise: float
    seed: int
    _ctrl: MPCController | None = field(default=None, repr=False)

    def forecasts(self, count: int, offset: int = 0) -> list[np.ndarray]:
        """Return ``count`` distinct forecasts, shape ``(T, p)`` (``(T,)`` when ``p == 1``).

        Example:
            >>> inst = scalar_instance(24)
            >>> a, b = inst.forecasts(2)
            >>> a.shape, bool(abs(a - b).max() > 0)
            ((24,), True)
        """
        count = check_positive_int(count, "count")
        rng = np.random.default_rng([self.seed, offset])
        shape = (count, *self.base.shape)
        out = self.base + self.noise * rng.standard_normal(shape)
        return [s[:, 0].copy() if s.shape[1] == 1 else s.copy() for s in out]

    def controller(self) -> MPCController:
        """Return our `MPCController` for this instance (built once)."""
        if self._ctrl is None:
            self._ctrl = MPCController(
                self.system,
                self.horizon,
                constraints=MPCConstraints(
                    u_min=self.u_min, u_max=self.u_max, energy_budget=self.energy_budget
                ),
            )
        return self._ctrl

    def x0_arg(self) -> float | np.ndarray:
        """``x0`` as a user passes it to ``plan`` (a float for scalar systems)."""
        return float(self.x0[0]) if self.x0.size == 1 else self.x0.copy()


def scalar_instance(horizon: int, seed: int = 0) -> SolverInstance:
    """The T sweep: the paper's scalar system, box [10, 30], budget ``1750 T / 120`` (binding).

    Example:
        >>> inst = scalar_instance(24)
        >>> inst.energy_budget, inst.base.shape
        (350.0, (24, 1))
    """
    T = check_positive_int(horizon, "horizon")
    base = pjm_like_forecast(T, seed=seed).reshape(T, 1)
    return SolverInstance(
        f"T={T}, box+energy", InputDrivenSystem.paper(), T, np.ones(1), 10.0, 30.0,
        1750.0 * T / 120.0, base, 0.5, seed,
    )  # fmt: skip


#: The moving-forecast workloads of the hot loops: a base the box never meets, one crossing it.
MOVING_BASES = ("inside", "crossing")


def moving_instance(horizon: int, base: str, sigma: float, seed: int = 0) -> SolverInstance:
    """A hot-loop workload: the paper's system, box [10, 30], budget ``1750 T / 120`` (binding).

    Each call's forecast is ``N(0, sigma^2)`` noise around ``15 + 3 sin(2 pi t / 24)``
    (``base="inside"``: the box stays inactive) or ``20 + 12 sin(2 pi t / 24)``
    (``"crossing"``: the plan meets both bounds), so the active set moves from
    call to call as much as the noise makes it.

    Example:
        >>> inst = moving_instance(24, "crossing", 3.0)
        >>> inst.name, inst.noise
        ('T=24, crossing, sigma 3', 3.0)
    """
    T = check_positive_int(horizon, "horizon")
    if base not in MOVING_BASES:
        raise ValueError(f"`base` must be one of {MOVING_BASES}, got {base!r}")
    sigma = float(sigma)
    if not sigma > 0.0:
        raise ValueError(f"`sigma` must be > 0, got {sigma}")
    wave = np.sin(2.0 * np.pi * np.arange(T) / 24.0)
    level = 15.0 + 3.0 * wave if base == "inside" else 20.0 + 12.0 * wave
    return SolverInstance(
        f"T={T}, {base}, sigma {sigma:g}", InputDrivenSystem.paper(), T, np.ones(1), 10.0, 30.0,
        1750.0 * T / 120.0, level.reshape(T, 1), sigma, seed,
    )  # fmt: skip


def random_instance(dim: int, horizon: int = 120, seed: int = 0) -> SolverInstance:
    """The dimension sweep: random stable ``A`` (spectral radius 0.95), ``n = m = p = dim``.

    ``B``, ``C`` and ``x0`` are standard normal, ``Q = R = I``; the forecast is a
    daily sine per channel; the symmetric box is the 80th percentile of the
    unconstrained plan's ``|u|`` (so it binds), with no budget.

    Example:
        >>> inst = random_instance(2, horizon=10)
        >>> inst.system.n, inst.energy_budget, bool(inst.u_max > 0)
        (2, None, True)
    """
    n = check_positive_int(dim, "dim")
    T = check_positive_int(horizon, "horizon")
    rng = np.random.default_rng([seed, n])
    G = rng.standard_normal((n, n))
    A = 0.95 * G / np.max(np.abs(np.linalg.eigvals(G)))
    B, C = rng.standard_normal((n, n)), rng.standard_normal((n, n))
    system = InputDrivenSystem(A, B, C, np.eye(n), np.eye(n))
    x0 = rng.standard_normal(n)
    phase = rng.uniform(0.0, 2.0 * np.pi, n)
    base = np.sin(2.0 * np.pi * np.arange(T)[:, None] / 24.0 + phase)
    u_free = MPCController(system, T).plan(x0, base).u
    ub = float(np.quantile(np.abs(u_free), 0.8))
    return SolverInstance(f"n=m=p={n}, T={T}, box", system, T, x0, -ub, ub, None, base, 0.2, seed)


def energy_signs(inst: SolverInstance, size: int) -> np.ndarray | None:
    """The budget row: the sign of every input, fixed by the box (None without a budget).

    Raises:
        ValueError: naming ``energy_budget`` if the box leaves a sign free.
    """
    if inst.energy_budget is None:
        return None
    if inst.u_min >= 0.0:
        return np.ones(size)
    if inst.u_max <= 0.0:
        return -np.ones(size)
    raise ValueError(
        "`energy_budget` needs a box that fixes the sign of every input (u_min >= 0 or "
        f"u_max <= 0), got [{inst.u_min}, {inst.u_max}]"
    )


@dataclass
class CondensedQP:
    """``min 1/2 u' H u + f(S)' u`` s.t. ``lo <= u <= hi`` and ``g' u <= E`` (g None: no row)."""

    H: np.ndarray
    f: Callable[[np.ndarray], np.ndarray]
    lo: np.ndarray
    hi: np.ndarray
    g: np.ndarray | None
    E: float | None
    L: np.ndarray  # d f / d S / 2 = M' Qbar N, for the jacobian


def condensed_qp(inst: SolverInstance) -> CondensedQP:
    """Return the condensed QP of ``inst`` (block Toeplitz ``M``, ``N``; no Python double loop).

    ``f(S)`` is a dense matrix-vector product, O(T) IIR filters for scalar systems, or two
    cumulative sums for the paper's integrator.
    """
    s, T = inst.system, inst.horizon
    n, m, p = s.n, s.m, s.p
    powers = [np.eye(n)]
    for _ in range(T):
        powers.append(s.A @ powers[-1])
    lag = np.arange(T)[:, None] - np.arange(T)[None, :]
    causal = (lag >= 0)[:, :, None, None]

    def toeplitz(blocks: np.ndarray) -> np.ndarray:  # block (t, j) = blocks[t - j], j <= t
        full = np.where(causal, blocks[np.clip(lag, 0, None)], 0.0)
        return full.transpose(0, 2, 1, 3).reshape(T * n, T * blocks.shape[2])

    M = toeplitz(np.array([P @ s.B for P in powers[:T]]))
    N = toeplitz(np.array([P @ s.C for P in powers[:T]]))
    QM = np.einsum("ij,tjk->tik", s.Q, M.reshape(T, n, T * m)).reshape(T * n, T * m)
    H = 2.0 * (np.kron(np.eye(T), s.R) + M.T @ QM)
    H = 0.5 * (H + H.T)
    L = QM.T @ N
    f0 = 2.0 * QM.T @ (np.vstack(powers[1:]) @ inst.x0)
    if n == 1 and p == 1 and float(s.A.item()) == 1.0:
        # an integrator (the paper's battery): the free states and their tail sums are two
        # cumulative sums, the cheapest honest way to give a dense solver its linear term
        b, c, q, x0 = (float(v.item()) for v in (s.B, s.C, s.Q, inst.x0))
        scale = 2.0 * b * q

        def f(S: np.ndarray) -> np.ndarray:
            x = np.cumsum(S.reshape(T)) * c + x0  # x_1 .. x_T without inputs
            return scale * np.cumsum(x[::-1])[::-1]
    elif n == 1:
        a, b, c, q, x0 = (float(v.item()) for v in (s.A, s.B, s.C, s.Q, inst.x0))

        def f(S: np.ndarray) -> np.ndarray:
            x, _ = scipy.signal.lfilter([c], [1.0, -a], S.reshape(T), zi=[a * x0])
            return 2.0 * b * q * scipy.signal.lfilter([1.0], [1.0, -a], x[::-1])[::-1]
    else:
        F = 2.0 * L

        def f(S: np.ndarray) -> np.ndarray:
            return f0 + F @ S.reshape(T * p)

    lo, hi = np.full(T * m, inst.u_min), np.full(T * m, inst.u_max)
    return CondensedQP(H, f, lo, hi, energy_signs(inst, T * m), inst.energy_budget, L)


@dataclass
class SparseQP:
    """``min 1/2 z' P z`` s.t. ``A_eq z = b(S)``, ``lo <= z[iu] <= hi``, ``g' z[iu] <= E``."""

    P: sp.csc_matrix
    A_eq: sp.csc_matrix
    b: Callable[[np.ndarray], np.ndarray]
    iu: np.ndarray  # the positions of u_0 .. u_{T-1} (time-major) in z
    lo: np.ndarray
    hi: np.ndarray
    g: np.ndarray | None
    E: float | None


def sparse_qp(inst: SolverInstance) -> SparseQP:
    """Return the stage-wise QP of ``inst``, variables ``z = (u_0, x_1, ..., u_{T-1}, x_T)``."""
    s, T = inst.system, inst.horizon
    n, m, p = s.n, s.m, s.p
    eye = sp.identity(T, format="csc")
    P = sp.kron(eye, sp.block_diag([2.0 * s.R, 2.0 * s.Q]), format="csc")
    stage = sp.hstack([sp.csc_matrix(-s.B), sp.identity(n)])
    link = sp.hstack([sp.csc_matrix((n, m)), sp.csc_matrix(-s.A)])
    # scipy-stubs type the hstack of two sparse matrices as the base class, which kron rejects
    A_eq = (sp.kron(eye, stage) + sp.kron(sp.eye(T, k=-1), link)).tocsc()  # type: ignore[call-overload]
    Ax0, C = s.A @ inst.x0, s.C

    def b(S: np.ndarray) -> np.ndarray:
        rhs = S.reshape(T, p) @ C.T
        rhs[0] += Ax0
        return rhs.reshape(T * n)

    iu = (np.arange(T)[:, None] * (n + m) + np.arange(m)[None, :]).reshape(T * m)
    lo, hi = np.full(T * m, inst.u_min), np.full(T * m, inst.u_max)
    return SparseQP(P, A_eq, b, iu, lo, hi, energy_signs(inst, T * m), inst.energy_budget)

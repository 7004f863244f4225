"""The input-driven linear system of the paper and its lifted (stacked) form.

The dynamics are ``x_{t+1} = A x_t + B u_t + C S_t`` with an external
time series ``S`` (the demand) that the controller cannot affect, and the cost
is Eq. (2) of Li, Topcu and Chinchali:
``J = sum_{t=0..T} x_t' Q x_t + sum_{t=0..T-1} u_t' R u_t``.

Array conventions used everywhere in the package: ``u`` has shape ``(T, m)``,
``S`` shape ``(T, p)`` and ``x`` shape ``(T + 1, n)``; 1-D arrays are accepted
where the dimension is 1; vectors of a whole horizon are stacked time-major
(``u.reshape(-1)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from battery_adv_env._validation import (
    as_finite_array,
    as_matrix,
    as_time_major,
    check_positive_int,
)

__all__ = ["InputDrivenSystem", "LiftedSystem"]

#: `InputDrivenSystem.check_scale` skips the exact check when a norm bound puts
#: the uncontrolled cost below ``exp(_LOG_SAFE_COST) = 1e300``.
_LOG_SAFE_COST = math.log(1e300)


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


def _factor_spd(K: np.ndarray) -> tuple[str, Any]:
    """Factor the symmetric positive definite ``K``: Cholesky, or LU where rounding defeats it.

    On long, open-loop unstable horizons the entries of ``M' Qbar M`` grow like
    ``rho(A)^(2T)`` and swamp ``BlockDiag(R)`` in floating point, so the
    Cholesky factorisation can fail although ``K`` is positive definite in exact
    arithmetic; pivoted LU still solves such systems as well as rounding allows.
    """
    try:
        return "cholesky", scipy.linalg.cho_factor(K, lower=True)
    except np.linalg.LinAlgError:
        return "lu", scipy.linalg.lu_factor(K)


def _solve_factored(factor: tuple[str, Any], rhs: np.ndarray) -> np.ndarray:
    kind, data = factor
    if kind == "cholesky":
        return scipy.linalg.cho_solve(data, rhs)
    return scipy.linalg.lu_solve(data, rhs)


@dataclass(frozen=True)
class LiftedSystem:
    """The stacked matrices of Eq. (1)-(6) for one horizon ``T`` (read-only arrays).

    With ``u`` and ``S`` stacked time-major, the predicted states are
    ``x_{1..T} = Phi x0 + M u + N S`` and the cost of Eq. (3) is
    ``J = u' K u + 2 k(x0, S)' u + const`` with ``k(x0, S) = M' Qbar (Phi x0 + N S)``.

    Attributes:
        horizon: the horizon ``T``.
        Phi: shape ``(T n, n)``, the blocks ``A^{t+1}``.
        M: shape ``(T n, T m)``, block ``(t, j)`` is ``A^{t-j} B`` for ``j <= t``.
        N: shape ``(T n, T p)``, block ``(t, j)`` is ``A^{t-j} C`` for ``j <= t``.
        Qbar: shape ``(T n, T n)``, ``BlockDiag(Q, T)``.
        K: shape ``(T m, T m)``, ``BlockDiag(R, T) + M' Qbar M`` (positive definite).
        L: shape ``(T m, T p)``, ``M' Qbar N``.
        Psi: shape ``(T p, T p)``, ``L' K^-1 L`` (positive semidefinite).
    """

    horizon: int
    Phi: np.ndarray
    M: np.ndarray
    N: np.ndarray
    Qbar: np.ndarray
    K: np.ndarray
    L: np.ndarray
    Psi: np.ndarray
    K_chol: tuple[str, Any] = field(repr=False)
    _eig: list = field(default_factory=list, repr=False, compare=False)

    def k(self, x0: np.ndarray, S_flat: np.ndarray) -> np.ndarray:
        """Return ``k(x0, S) = M' Qbar (Phi x0 + N S)``, shape ``(T m,)``."""
        return self.M.T @ (self.Qbar @ (self.Phi @ x0 + self.N @ S_flat))

    def solve_K(self, rhs: np.ndarray) -> np.ndarray:
        """Return ``K^-1 rhs`` through the cached factor of ``K``."""
        return _solve_factored(self.K_chol, rhs)

    def dominant_eig(self) -> tuple[float, np.ndarray]:
        """Return ``(lambda1, v1)``: the largest eigenvalue of ``Psi`` and a unit eigenvector.

        The sign of ``v1`` is fixed so that its largest-magnitude entry is positive.
        ``v1`` has shape ``(T p,)``, stacked time-major.
        """
        if not self._eig:
            vals, vecs = np.linalg.eigh(self.Psi)
            v1 = vecs[:, -1].copy()
            if v1[np.argmax(np.abs(v1))] < 0:
                v1 = -v1
            self._eig.append((float(vals[-1]), _readonly(v1)))
        lam, v1 = self._eig[0]
        return lam, v1.copy()


class InputDrivenSystem:
    """A linear system driven by an external time series, with a quadratic cost.

    ``x_{t+1} = A x_t + B u_t + C S_t`` with state ``x`` in R^n, action ``u`` in
    R^m and external series ``S`` in R^p; cost Eq. (2) with ``Q`` symmetric
    positive semidefinite and ``R`` symmetric positive definite.

    Args:
        A: shape ``(n, n)`` (a float for ``n = 1``).
        B: shape ``(n, m)``.
        C: shape ``(n, p)``.
        Q: shape ``(n, n)``, symmetric positive semidefinite.
        R: shape ``(m, m)``, symmetric positive definite.

    Raises:
        ValueError: if shapes disagree, an entry is not finite, ``Q`` is not
            symmetric PSD or ``R`` is not symmetric PD.

    Example:
        >>> from battery_adv_env import InputDrivenSystem
        >>> system = InputDrivenSystem(A=1.0, B=-1.0, C=1.0, Q=1.0, R=1.0)
        >>> system.rollout(1.0, [1.0, 2.0], [1.0, 1.0]).ravel().tolist()
        [1.0, 1.0, 0.0]
        >>> round(system.cost([1.0, 2.0], [1.0, 1.0], x0=1.0), 6)
        7.0
        >>> lam1, v1 = system.lift(50).dominant_eig()
        >>> v1.shape
        (50,)
    """

    def __init__(self, A: Any, B: Any, C: Any, Q: Any, R: Any) -> None:
        self.A = _readonly(as_matrix(A, "A"))
        n = self.A.shape[0]
        if self.A.shape != (n, n):
            raise ValueError(f"`A` must be square, got shape {self.A.shape}")
        self.B = _readonly(as_matrix(B, "B", rows=n))
        self.C = _readonly(as_matrix(C, "C", rows=n))
        self.Q = _readonly(as_matrix(Q, "Q", rows=n, cols=n))
        m = self.B.shape[1]
        self.R = _readonly(as_matrix(R, "R", rows=m, cols=m))
        self._check_symmetric(self.Q, "Q", definite=False)
        self._check_symmetric(self.R, "R", definite=True)
        self._lifted: dict[int, LiftedSystem] = {}
        with np.errstate(over="ignore", invalid="ignore"):
            norms = [np.linalg.norm(mat, 2) for mat in (self.A, self.C, self.Q)]
        # log-norms for the overflow screen of `check_scale` (inf when a norm overflows)
        self._log_norms = tuple(
            float(np.log(v)) if np.isfinite(v) and v > 0 else (np.inf if v > 0 else -np.inf)
            for v in norms
        )

    @classmethod
    def paper(cls) -> InputDrivenSystem:
        """Return the paper's scalar battery system: ``A = C = Q = R = 1``, ``B = -1``."""
        return cls(A=1.0, B=-1.0, C=1.0, Q=1.0, R=1.0)

    @staticmethod
    def _check_symmetric(mat: np.ndarray, name: str, *, definite: bool) -> None:
        scale = max(1.0, float(np.max(np.abs(mat))))
        if not np.allclose(mat, mat.T, rtol=0.0, atol=1e-10 * scale):
            raise ValueError(f"`{name}` must be symmetric, got {np.array2string(mat, threshold=6)}")
        lam_min = float(np.linalg.eigvalsh(mat)[0])
        if definite and lam_min <= 1e-12 * scale:
            raise ValueError(
                f"`{name}` must be positive definite, got smallest eigenvalue {lam_min:.3g}"
            )
        if not definite and lam_min < -1e-10 * scale:
            raise ValueError(
                f"`{name}` must be positive semidefinite, got smallest eigenvalue {lam_min:.3g}"
            )

    @property
    def n(self) -> int:
        """State dimension."""
        return self.A.shape[0]

    @property
    def m(self) -> int:
        """Action dimension."""
        return self.B.shape[1]

    @property
    def p(self) -> int:
        """Dimension of the external time series."""
        return self.C.shape[1]

    def __repr__(self) -> str:
        return f"InputDrivenSystem(n={self.n}, m={self.m}, p={self.p})"

    # -- argument helpers -------------------------------------------------------
    def check_x0(self, x0: Any) -> np.ndarray:
        """Return ``x0`` as a new array of shape ``(n,)``.

        Raises:
            ValueError: on a wrong shape or a non-finite entry.
        """
        arr = as_finite_array(x0, "x0").reshape(-1)
        if arr.shape != (self.n,):
            raise ValueError(f"`x0` must have shape ({self.n},), got shape {np.shape(x0)}")
        return arr

    def check_series(self, S: Any, name: str = "S", horizon: int | None = None) -> np.ndarray:
        """Return an external series as a new array of shape ``(T, p)``."""
        return as_time_major(S, name, horizon, self.p)

    def check_actions(self, u: Any, horizon: int | None = None) -> np.ndarray:
        """Return an action sequence as a new array of shape ``(T, m)``."""
        return as_time_major(u, "u", horizon, self.m)

    def check_scale(self, x0: np.ndarray, S: np.ndarray, name: str = "S") -> None:
        """Raise if the problem data overflow float64: the uncontrolled cost is not finite.

        The test is on ``J(0; S, x0)``, the cost of Eq. (2) of the zero input
        sequence from ``x0`` on ``S``; an optimal plan costs at most that much, so
        when it is finite the plan's cost is too (up to rounding). A cheap
        norm bound screens out ordinary inputs (``J(0) <= 1e300`` guaranteed),
        so the exact rollout runs only for huge inputs.

        Args:
            x0: initial state, shape ``(n,)`` (non-finite entries are not this
                check's business: it then returns).
            S: external series, shape ``(T, p)`` (likewise).
            name: the series' argument name for the error message.

        Raises:
            ValueError: naming ``x0`` when the free response of ``x0`` alone
                overflows, else naming ``name``.

        Example:
            >>> import numpy as np
            >>> system = InputDrivenSystem.paper()
            >>> system.check_scale(np.ones(1), np.full((3, 1), 1e10), "forecast")
            >>> try:
            ...     system.check_scale(np.ones(1), np.full((3, 1), 1e200), "forecast")
            ... except ValueError as exc:
            ...     print(str(exc)[:29])
            `forecast` overflows float64:
        """
        size_x0 = float(np.abs(x0).max()) if x0.size else 0.0
        size_s = float(np.abs(S).max()) if S.size else 0.0
        gain, limit = self.safe_drive(S.shape[0])
        if size_x0 < 1e100 and size_s < 1e100 and size_x0 + gain * size_s <= limit:
            return
        if not (math.isfinite(size_x0) and math.isfinite(size_s)):
            return  # NaN or inf: the callers' finiteness checks report it
        if not np.isfinite(self._free_cost(x0, np.zeros_like(S))):
            raise ValueError(
                "`x0` overflows float64: the cost of its uncontrolled trajectory is not finite "
                f"(largest |x0| {float(np.max(np.abs(x0))):.3g}); rescale the problem"
            )
        if not np.isfinite(self._free_cost(x0, S)):
            raise ValueError(
                f"`{name}` overflows float64: the cost of the uncontrolled trajectory on it is "
                f"not finite (largest |{name}| {float(np.max(np.abs(S))):.3g}); rescale the problem"
            )

    def safe_drive(self, horizon: int) -> tuple[float, float]:
        """Return ``(gain, limit)``: `check_scale` passes when ``|x0| + gain |S| <= limit``.

        ``|x0|`` and ``|S|`` are largest absolute entries (both below ``1e100``).
        Kernels that cannot afford the check per call screen their inputs with
        this and leave the rest to `check_scale`. ``limit`` is 0 for systems whose
        norms are too large for the screen.

        Example:
            >>> gain, limit = InputDrivenSystem.paper().safe_drive(24)
            >>> gain, bool(limit > 1e100)
            (24.0, True)
        """
        log_a, log_c, log_q = self._log_norms
        # |x_t| <= a^t (|x0| + t c |S|_max), so J(0) <= q (T + 1) a^(2T) (|x0| + T c |S|_max)^2
        if max(log_a, log_c, log_q) >= 100.0:
            return 0.0, 0.0
        T = int(horizon)
        log_drive = 0.5 * (_LOG_SAFE_COST - log_q - math.log(T + 1.0) - 2.0 * T * max(log_a, 0.0))
        limit = math.exp(min(log_drive, 700.0)) if log_drive > -700.0 else 0.0
        return T * math.exp(log_c), limit

    def _free_cost(self, x0: np.ndarray, S: np.ndarray) -> float:
        """Return ``J(0; S, x0)`` (inf or NaN when it overflows)."""
        with np.errstate(over="ignore", invalid="ignore"):
            drive = S @ self.C.T
            x = x0.astype(float)
            total = float(x @ self.Q @ x)
            for t in range(S.shape[0]):
                x = self.A @ x + drive[t]
                total += float(x @ self.Q @ x)
                if not np.isfinite(total):
                    break
        return total

    # -- lifted form --------------------------------------------------------------
    def lift(self, horizon: int) -> LiftedSystem:
        """Return the stacked matrices of Eq. (1)-(6) for ``horizon`` (cached)."""
        T = check_positive_int(horizon, "horizon")
        if T not in self._lifted:
            self._lifted[T] = self._build_lifted(T)
        return self._lifted[T]

    def dominant_eig(self, horizon: int) -> tuple[float, np.ndarray]:
        """Return ``(lambda1, v1)`` of ``Psi`` for ``horizon``; see `LiftedSystem.dominant_eig`."""
        return self.lift(horizon).dominant_eig()

    def _build_lifted(self, T: int) -> LiftedSystem:
        n, m, p = self.n, self.m, self.p
        powers = [np.eye(n)]
        for _ in range(T):
            powers.append(self.A @ powers[-1])
        Phi = np.vstack(powers[1:])
        M = np.zeros((T * n, T * m))
        N = np.zeros((T * n, T * p))
        AB = [P @ self.B for P in powers[:T]]
        AC = [P @ self.C for P in powers[:T]]
        for t in range(T):
            for j in range(t + 1):
                M[t * n : (t + 1) * n, j * m : (j + 1) * m] = AB[t - j]
                N[t * n : (t + 1) * n, j * p : (j + 1) * p] = AC[t - j]
        Qbar = np.kron(np.eye(T), self.Q)
        QM = Qbar @ M
        K = np.kron(np.eye(T), self.R) + M.T @ QM
        K = 0.5 * (K + K.T)
        L = QM.T @ N
        chol = _factor_spd(K)
        Psi = L.T @ _solve_factored(chol, L)
        Psi = 0.5 * (Psi + Psi.T)
        for arr in (Phi, M, N, Qbar, K, L, Psi, chol[1][0]):
            _readonly(arr)
        return LiftedSystem(T, Phi, M, N, Qbar, K, L, Psi, chol)

    # -- simulation ---------------------------------------------------------------
    def rollout(self, x0: Any, u: Any, S: Any) -> np.ndarray:
        """Return the states ``x_0 .. x_T``, shape ``(T + 1, n)``.

        Args:
            x0: initial state, shape ``(n,)``.
            u: actions, shape ``(T, m)``.
            S: external series, shape ``(T, p)``.
        """
        x0 = self.check_x0(x0)
        u = self.check_actions(u)
        S = self.check_series(S, "S", horizon=u.shape[0])
        T = u.shape[0]
        x = np.empty((T + 1, self.n))
        x[0] = x0
        drive = u @ self.B.T + S @ self.C.T
        for t in range(T):
            x[t + 1] = self.A @ x[t] + drive[t]
        return x

    def cost(self, u: Any, S: Any, x0: Any) -> float:
        """Return ``J`` of Eq. (2) for actions ``u`` applied against the series ``S``.

        ``J = sum_{t=0..T} x_t' Q x_t + sum_{t=0..T-1} u_t' R u_t``.
        """
        u = self.check_actions(u)
        x = self.rollout(x0, u, S)
        return float(np.einsum("ti,ij,tj->", x, self.Q, x) + np.einsum("ti,ij,tj->", u, self.R, u))

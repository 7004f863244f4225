"""Benchmarks of the detectors and of the stealthy attack, each against a naive reference.

Rows time ONE call (median of ``repeats``, ms) on PJM-like data (`pjm_like_forecast`,
no download) with day-ahead forecast errors (`DayAheadForecast`, seeded):

- ``bench_detectors``: `ChiSquareDetector.fit` ("ar1", 365 windows of 120 h)
  against a loop over the windows building the same model; ``score`` of 1000
  windows against a Python loop of ``r' Sigma^-1 r``; the CUSUM score against
  a loop over windows and steps;
- ``bench_stealthy``: the stealthy QCQP (generalised eigenproblem / S-lemma
  dual in one variable) against cvxpy's SDP (Clarabel, PSD cone of size
  ``T + 1``) at ``T = 24``, where the SDP is practical (at ``T = 120`` it takes
  minutes), and `StealthyCostAttack.perturb` at ``T = 120`` (no reference).
"""

from __future__ import annotations

import numpy as np

from battery_adv_env.attacks._qcqp import max_quadratic_two_ellipsoids, sdp_bound
from battery_adv_env.attacks.stealthy import StealthyCostAttack
from battery_adv_env.bench.mpc import pjm_like_forecast
from battery_adv_env.bench.timing import median_ms
from battery_adv_env.control.lqr import LQRController
from battery_adv_env.defenses.detectors.base import ChiSquareDetector
from battery_adv_env.defenses.detectors.cusum import CusumDetector
from battery_adv_env.envs.forecasters import DayAheadForecast
from battery_adv_env.system import InputDrivenSystem

__all__ = ["bench_detectors", "bench_stealthy"]


def _windows(n: int, hours: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Return ``n`` midnight windows of PJM-like demand and their day-ahead forecasts."""
    series = pjm_like_forecast(24 * (n + 6), seed=seed)
    realised = np.stack([series[24 * i : 24 * i + hours] for i in range(n)])
    forecasts = DayAheadForecast().sample(realised, np.random.default_rng(seed), axis=1)
    return forecasts, realised


def _loop_fit(F: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The "ar1" fit written as loops over windows and entries; returns ``Sigma^-1``."""
    N, w = R.shape
    total = sq = lag = lag_sq = 0.0
    for i in range(N):
        for t in range(w):
            r = F[i, t] - R[i, t]
            total += r
            sq += r * r
    mu = total / (N * w)
    scale = np.sqrt(sq / (N * w) - mu * mu)
    for i in range(N):
        for t in range(w - 1):
            a, b = (F[i, t] - R[i, t] - mu) / scale, (F[i, t + 1] - R[i, t + 1] - mu) / scale
            lag += a * b
            lag_sq += a * a
    phi = lag / lag_sq
    cov = np.empty((w, w))
    for s in range(w):
        for t in range(w):
            cov[s, t] = scale**2 * phi ** abs(s - t)
    return np.linalg.inv(cov)


def _loop_cusum(z: np.ndarray, drift: float) -> np.ndarray:
    out = np.empty(z.shape[0])
    for i in range(z.shape[0]):
        up = down = best = 0.0
        for v in z[i]:
            up, down = max(0.0, up + v - drift), max(0.0, down - v - drift)
            best = max(best, up, down)
        out[i] = best
    return out


def _same(ours, ref, what: str) -> None:
    if not np.allclose(ours, ref, rtol=1e-8, atol=1e-10):
        raise RuntimeError(f"the {what} benchmark's reference disagrees with the library")


def bench_detectors(repeats: int = 10) -> list[dict]:
    """Time detector fitting and scoring against loop references (see the module)."""
    F, R = _windows(365, 120)
    det = ChiSquareDetector(120).fit(F, R)
    W = det.model.precision()
    Fs, Rs = _windows(1000, 120, seed=1)
    cusum = CusumDetector(120, covariance=det.model.covariance)
    z = det.model.whiten((Fs - Rs).reshape(1000, -1))
    _same(cusum.paths(z).max(axis=1), _loop_cusum(z, 0.5), "CUSUM")

    def loop_score() -> list[float]:
        out = []
        for f, r in zip(Fs, Rs, strict=True):
            e = f - r - det.model.mean
            out.append(float(e @ W @ e))
        return out

    _same(det.score_samples(Fs, Rs), loop_score(), "chi-square score")
    _same(det.model.precision(), _loop_fit(F, R), "fit")
    rows = []
    for name, ours, ref, what in (
        (
            "ChiSquareDetector.fit (ar1, 365 windows x 120 h)",
            lambda: ChiSquareDetector(120).fit(F, R),
            lambda: _loop_fit(F, R),
            "loops over windows and entries",
        ),
        (
            "ChiSquareDetector.score (1000 windows x 120 h)",
            lambda: det.score_samples(Fs, Rs),
            loop_score,
            "Python loop of r' W r",
        ),
        (
            "CusumDetector statistic (1000 whitened windows x 120 h)",
            lambda: cusum.paths(z).max(axis=1),
            lambda: _loop_cusum(z, 0.5),
            "loop over windows and steps",
        ),
    ):
        rows.append({
            "name": name, "ours_ms": median_ms(ours, repeats),
            "reference": what, "reference_ms": median_ms(ref, max(1, repeats // 5), warmup=1),
        })  # fmt: skip
    return rows


def _problem(T: int) -> tuple[np.ndarray, np.ndarray]:
    """The paper system's ``Psi`` and an AR(1) residual precision (sd 0.47 GW, phi 0.9)."""
    psi = np.asarray(InputDrivenSystem.paper().lift(T).Psi)
    lags = np.abs(np.subtract.outer(np.arange(T), np.arange(T)))
    return psi, np.linalg.inv(0.47**2 * 0.9**lags)


def bench_stealthy(repeats: int = 10) -> list[dict]:
    """Time the stealthy attack against cvxpy's SDP (see the module)."""
    psi, W = _problem(24)
    rows = []
    for delta, tau in ((5.0, 10.0), (7.0, 10.0)):  # both constraints bind; the detector binds
        sol = max_quadratic_two_ellipsoids(psi, delta, W, tau)
        gap = abs(sdp_bound(psi, delta, W, tau)[0] - sol.value) / sol.value

        def ours(d: float = delta, t: float = tau) -> object:
            return max_quadratic_two_ellipsoids(psi, d, W, t)

        def ref(d: float = delta, t: float = tau) -> object:
            return sdp_bound(psi, d, W, t)

        rows.append({
            "name": f"stealthy QCQP T=24 ({sol.status}, rel. gap to the SDP {gap:.0e})",
            "ours_ms": median_ms(ours, repeats),
            "reference": "cvxpy SDP (Clarabel, PSD 25)",
            "reference_ms": median_ms(ref, max(1, repeats // 5), warmup=1),
        })  # fmt: skip
    system = InputDrivenSystem.paper()
    F, R = _windows(60, 120)
    det = ChiSquareDetector(120, relative=True).fit(F, R)
    attack = StealthyCostAttack(LQRController(system, 120), 20.0, det, 0.05, detection_rate=0.5)
    forecasts = iter(np.tile(F, (100, 1)))
    rows.append({
        "name": "StealthyCostAttack.perturb T=120 (relative chi2, one solve per forecast)",
        "ours_ms": median_ms(lambda: attack.perturb(1.0, next(forecasts)), repeats),
        "reference": "none (the SDP takes minutes at T = 120)", "reference_ms": None,
    })  # fmt: skip
    return rows

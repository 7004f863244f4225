"""The MPC solver: a structured QP solver on the Riccati recursion (compiled C++).

The problem (sparse, stage-wise form; ``J`` as in Eq. 2, so the Hessians are ``2Q`` and ``2R``)::

    min  sum_{t=0..T} x_t' Q x_t + sum_{t<T} u_t' R u_t
    s.t. x_{t+1} = A x_t + B u_t + c_t,   x_0 given,   c_t = C S_t
         u_lo <= u_t <= u_hi,   x_lo <= x_t <= x_hi (t = 1..T),   sum_t ||u_t||_1 <= E

The kernels are C++ (`battery_adv_env.control.kernels`, built at install, one
header per concept under ``battery_adv_env/control/csrc/``). One code path for every
dimension: each kernel is a template on the dimensions, compiled once with ``n = m
= 1`` as constants (the loops over a state's or an input's entries vanish) and
once for any size; a problem travels as two packed arrays (`pack_problem`) that
the kernels read in place as one structure, and the workspaces are a few
structures of arrays:

- ``riccati.hpp``: the LQ problem by a Riccati recursion in
  ``O(T (n + m)^3)``, with hand-made small LDL' loops  and
  Joseph-form updates (accurate when barrier weights reach 1e12). Input entries
  whose box is degenerate (``u_lo == u_hi``) are fixed exactly.
- ``ipm.hpp``: a Mehrotra predictor-corrector primal-dual
  interior point method (`solve_mpc`). All inequalities are one flat list of
  "simple" rows ``g_j = sgn_j v_j - h_j <= 0`` on one input or state entry (plus,
  for the energy budget, the epigraph rows ``+-u - tau <= 0`` of input entries whose
  sign the box leaves open). The energy row couples all stages; it enters each
  Newton system as a rank-one term handled by a Sherman-Morrison step.
  The start is the LQ with unit weights on every row (as CVXOPT does), made
  perfectly centred. A primal residual stalling for five iterations (infeasible
  problems) ends the run with `CODE_FAILED`; the caller then lets the reference
  solver decide.
- ``polish.hpp``: once the relative duality gap is below
  ``polish_gap``, the active set is read off the iterate and the
  equality-constrained QP on it is solved exactly: inputs at a bound or at zero
  are fixed, active state rows and the energy row are coupling equalities handled
  through a Schur complement of Riccati solves.
- ``active_set.hpp``: primal-dual active-set rounds correct
  a wrong guess, and the same rounds started from a previous solution's active set
  are the warm start (``warm.hpp``) that `MPCController.plan` uses across calls; it
  keeps the factorisations of the last few active sets it met (the cache of `new_state`).
- ``kkt.hpp``: the scale-aware KKT residual that decides
  every result's status (<= `KKT_OPTIMAL`), and the objective, in one pass over
  the stages (`certificate`). A polished or
  warm-started point is kept only if it passes it, so it is a certified KKT point.

Every solve takes its workspaces from its thread's scratch arena, which keeps
its memory across calls (no allocation once a thread has planned a problem of
that size; a warm solve writes into its controller's arrays); a factorisation
is only read once made, so threads may share one and the kernels are
re-entrant. Multiplier conventions are those of
`battery_adv_env.control.reference`.
"""

from battery_adv_env.control.qp.packed import (
    SLOTS,
    cache_size,
    new_state,
    pack_problem,
    result_size,
    result_views,
    slot_count,
)
from battery_adv_env.control.qp.solve import certificate, objective_violation, solve_mpc
from battery_adv_env.control.qp.status import (
    CODE_BAD_INPUT,
    CODE_FAILED,
    CODE_INACCURATE,
    CODE_OPTIMAL,
    KIND_EPI,
    KIND_U,
    KIND_X,
    KKT_OPTIMAL,
    default_options,
)

__all__ = [
    "CODE_BAD_INPUT",
    "CODE_FAILED",
    "CODE_INACCURATE",
    "CODE_OPTIMAL",
    "KIND_EPI",
    "KIND_U",
    "KIND_X",
    "KKT_OPTIMAL",
    "SLOTS",
    "cache_size",
    "certificate",
    "default_options",
    "new_state",
    "objective_violation",
    "pack_problem",
    "result_size",
    "result_views",
    "slot_count",
    "solve_mpc",
]

// The polish step: the equality-constrained QP on an active set, solved exactly.
//
// Inputs at a bound or at zero are fixed; active state rows and the energy row are coupling
// equalities handled through a Schur complement of Riccati solves.
#pragma once

#include "kkt.hpp"

namespace bae {

// An active set: ``ucode`` (T, m) (0 free, 1 at ``u_lo``, 2 at ``u_hi``, 3 held at zero by a
// binding energy budget, 4 fixed because ``u_lo == u_hi``), ``gsign`` (T, m) the sign of each
// free entry in the energy row, and whether that row binds.
struct ActiveSet {
    i64* ucode;
    double* gsign;
    bool e_act;
};

// The state rows that hold with equality: flat indices into the (T + 1, n) states, the sign of
// each (-1 lower, +1 upper bound) and its right-hand side.
struct StateRows {
    const i64* idx = nullptr;
    const double* sgn = nullptr;
    const double* h = nullptr;
    long count = 0;
};

// The LQ's responses to a unit multiplier on each coupling row: U (r, T, m), X and L (r, T+1, n).
struct Coupling {
    double *U, *X, *L;
};

// What a polish writes: the point, the fixed values and mask, and two zero arrays it reads as
// zero weights and linear terms (``zx`` (T + 1, n), ``zu`` (T, m); they must stay zero).
struct PolishWork {
    Point pt;
    double *ufix, *zx, *zu;
    std::uint8_t* fixed;
};

inline Coupling coupling_scratch(long nrow, long T, long n, long m) {
    return {scratch(nrow * T * m), scratch(nrow * (T + 1) * n), zeros(nrow * (T + 1) * n)};
}

inline PolishWork polish_scratch(long T, long n, long m) {
    PolishWork w;
    w.pt = {scratch(T * m),     scratch((T + 1) * n), scratch((T + 1) * n), scratch(T * m),
            scratch(T * m),     scratch((T + 1) * n), scratch((T + 1) * n), scratch(T * m),
            0.0};
    w.ufix = scratch(T * m);
    w.zx = zeros((T + 1) * n);
    w.zu = zeros(T * m);
    w.fixed = bytes(T * m);
    return w;
}

// Fill ``coup``: the LQ's response to a unit multiplier on each coupling row.
template <class D>
void coupling_solves(D d, long T, const Model& M, const double* wu, const std::uint8_t* fixed,
                     const Factor& F, const double* gsign, bool has_row_E, const StateRows& rows,
                     const Coupling& coup) {
    const int n = d.n(), m = d.m();
    ArenaScope scope;
    const int off = has_row_E ? 1 : 0;
    double* zero_e = zeros(T * n);
    double* zero_x = zeros(n);
    double* zero_u = zeros(T * m);
    double* qx = zeros((T + 1) * n);
    double* qu = zeros(T * m);
    for (long r = 0; r < rows.count + off; ++r) {
        if (r < off) {
            for (long k = 0; k < T * m; ++k) qu[k] = fixed[k] ? 0.0 : gsign[k];
        } else {
            fill(qu, T * m, 0.0);
            qx[rows.idx[r - off]] = 1.0;
        }
        riccati_solve(d, T, M, {wu, fixed, zero_u}, F, {qx, qu, zero_e, zero_x},
                      {coup.X + r * (T + 1) * n, coup.U + r * T * m, coup.L + r * (T + 1) * n});
        if (r >= off) qx[rows.idx[r - off]] = 0.0;
    }
}

// Solve the Schur complement ``Sc nu = rhs`` of the coupling rows into ``nu``; false if singular.
template <class D>
bool coupling_multipliers(D d, long T, const Point& pt, const std::uint8_t* fixed,
                          const double* gsign, bool has_row_E, double dE, const StateRows& rows,
                          const Coupling& coup, double* nu) {
    const int n = d.n(), m = d.m();
    ArenaScope scope;
    const int off = has_row_E ? 1 : 0;
    const long nrow = rows.count + off;
    double* Sc = scratch(nrow * nrow);  // Sc[i, j] = D_i v_j (negative definite), rhs = d - D v0
    for (long r = 0; r < nrow; ++r) {
        if (has_row_E && r == 0) {
            double acc = 0.0;
            for (long q = 0; q < nrow; ++q) Sc[q] = 0.0;
            for (long t = 0; t < T; ++t)
                for (int i = 0; i < m; ++i) {
                    const long k = t * m + i;
                    const double w = fixed[k] ? 0.0 : gsign[k];
                    acc += w * pt.u[k];
                    for (long q = 0; q < nrow; ++q) Sc[q] -= w * coup.U[q * T * m + k];
                }
            nu[r] = acc - dE;
        } else {
            const i64 ri = rows.idx[r - off];
            nu[r] = pt.x[ri] - rows.h[r - off];
            for (long q = 0; q < nrow; ++q) Sc[r * nrow + q] = -coup.X[q * (T + 1) * n + ri];
        }
    }
    for (long r = 0; r < nrow; ++r)  // symmetrise (exact symmetry holds in exact arithmetic)
        for (long q = 0; q < r; ++q) {
            const double avg = 0.5 * (Sc[r * nrow + q] + Sc[q * nrow + r]);
            Sc[r * nrow + q] = avg;
            Sc[q * nrow + r] = avg;
        }
    if (!ldl(Sc, int(nrow), int(nrow))) return false;
    ldl_solve(Sc, nu, int(nrow), int(nrow));
    return true;
}

// Box multipliers and the energy subgradient of the fixed entries, from input stationarity.
template <class D>
void box_multipliers(D d, long T, const Model& M, const Limits& L, const ActiveSet& as,
                     const double* ufix, bool has_row_E, const Point& pt) {
    const int n = d.n(), m = d.m();
    for (long t = 0; t < T; ++t)
        for (int i = 0; i < m; ++i) {
            const long k = t * m + i;
            double rho = 0.0;
            for (int j = 0; j < m; ++j) rho += M.R2[i * m + j] * pt.u[t * m + j];
            for (int j = 0; j < n; ++j) rho += M.B[j * m + i] * pt.lam[(t + 1) * n + j];
            const i64 cd = as.ucode[k];
            if (cd == 0) {
                pt.g[k] = has_row_E ? as.gsign[k] : (pt.u[k] >= 0.0 ? 1.0 : -1.0);
                continue;
            }
            const double v = ufix[k];
            double gi;
            if (v != 0.0) {
                gi = v > 0.0 ? 1.0 : -1.0;
            } else {
                gi = 0.0;
                if (pt.nuE > 0.0) gi = std::min(1.0, std::max(-1.0, -rho / pt.nuE));
            }
            const double rem = rho + pt.nuE * gi;
            pt.g[k] = gi;
            if (cd == 1 || (cd == 4 && rem >= 0.0)) {
                pt.zul[k] = rem;
            } else if (cd == 2 || cd == 4) {
                pt.zuu[k] = -rem;
            } else if (cd == 3 && rem != 0.0) {
                // a zero entry strictly inside the box carries no box multiplier; the remainder
                // (nonzero only for a wrong active set) is left to the KKT check
                if (rem > 0.0 && L.ulo[k] == 0.0)
                    pt.zul[k] = rem;
                else if (rem < 0.0 && L.uhi[k] == 0.0)
                    pt.zuu[k] = -rem;
            }
        }
}

// Solve the QP with inputs fixed by ``as.ucode`` and the given coupling equalities, into ``w``.
//
// With ``factored`` the factor ``F`` and the responses ``coup`` already hold this active set's
// (the same ``ucode``, ``gsign`` and rows), so only the right-hand side is solved; otherwise both
// are computed into them. ``energy_row``: whether the budget binds. False if a factorisation
// failed (a degenerate active set).
template <class D>
bool polish_on(D d, long T, const Model& M, const double* c, const double* x0, const Limits& L,
               const ActiveSet& as, bool energy_row, const StateRows& rows, const Factor& F,
               const Coupling& coup, PolishWork& w, bool factored) {
    const int n = d.n(), m = d.m();
    Point& pt = w.pt;
    for (long k = 0; k < T * m; ++k) {
        const i64 cd = as.ucode[k];
        w.fixed[k] = cd != 0;
        w.ufix[k] = (cd == 1 || cd == 4) ? L.ulo[k] : (cd == 2 ? L.uhi[k] : 0.0);
    }
    fill(pt.zul, T * m, 0.0);
    fill(pt.zuu, T * m, 0.0);
    fill(pt.zxl, (T + 1) * n, 0.0);
    fill(pt.zxu, (T + 1) * n, 0.0);
    for (int i = 0; i < n; ++i) pt.lam[i] = 0.0;  // row 0 unused (the solve fills rows 1 .. T)
    pt.nuE = 0.0;
    if (!factored && !riccati_factor(d, T, M, w.zx, w.zu, w.fixed, F)) return false;
    riccati_solve(d, T, M, {w.zu, w.fixed, w.ufix}, F, {w.zx, w.zu, c, x0}, {pt.x, pt.u, pt.lam});
    bool has_row_E = false;
    double dE = L.E;
    if (energy_row)
        for (long k = 0; k < T * m; ++k) {
            if (w.fixed[k])
                dE -= std::abs(w.ufix[k]);
            else
                has_row_E = true;
        }
    const int off = has_row_E ? 1 : 0;
    const long nrow = rows.count + off;
    if (nrow > 0) {
        if (!factored) coupling_solves(d, T, M, w.zu, w.fixed, F, as.gsign, has_row_E, rows, coup);
        ArenaScope scope;
        double* nus = scratch(nrow);
        if (!coupling_multipliers(d, T, pt, w.fixed, as.gsign, has_row_E, dE, rows, coup, nus))
            return false;
        const long ku = T * m, kx = (T + 1) * n;
        for (long r = 0; r < nrow; ++r) {
            axpy(pt.u, nus[r], coup.U + r * ku, ku);
            const double* Xr = coup.X + r * kx;
            const double* Lr = coup.L + r * kx;
            for (long k = 0; k < kx; ++k) {
                pt.x[k] += nus[r] * Xr[k];
                pt.lam[k] += nus[r] * Lr[k];
            }
        }
        for (long r = 0; r < nrow; ++r) {
            if (r < off)
                pt.nuE = nus[r];
            else if (rows.sgn[r - off] > 0)
                pt.zxu[rows.idx[r - off]] = nus[r];
            else
                pt.zxl[rows.idx[r - off]] = -nus[r];
        }
    }
    box_multipliers(d, T, M, L, as, w.ufix, has_row_E, pt);
    return true;
}

}  // namespace bae

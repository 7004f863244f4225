// Exact sensitivities of the MPC plan on an active set: ``d u / d S`` and the first action's rows.
//
// On a stable active set the plan is the solution of the equality-constrained LQ problem in
// which the active inputs are fixed, the active state bounds ``x_t[i] = bound`` and the active
// energy budget ``sum g_t' u_t = E`` are equalities. Its derivative in the forecast (which
// enters only through the drive ``C S_t``) is the LQ solution for a unit forecast entry, with
// a Schur complement for the coupling rows (the energy row first, then the state rows).
// Ports of `battery_adv_env.control.sensitivity.implicit` (same loop orders, so the results
// agree with the numba code they replaced to rounding).
#pragma once

#include "riccati.hpp"

namespace bae {

namespace sens {

// ``Y[c0:c1] += a * X[c0:c1]`` (the innermost, vectorisable loop).
inline void axpy_cols(double* Y, double a, const double* X, long c0, long c1) {
    for (long c = c0; c < c1; ++c) Y[c] += a * X[c];
}

// ``D_r v`` for coupling row ``r``: the energy row (``gsign`` on the free entries) when
// ``has_E`` and ``r == 0``, else the stacked state ``row_idx[r - off]`` of ``x``.
inline double row_dot(long r, bool has_E, const i64* row_idx, long off, long T, int m,
                      const std::uint8_t* fixed, const double* gsign, const double* u,
                      const double* x) {
    if (has_E && r == 0) {
        double acc = 0.0;
        for (long k = 0; k < T * m; ++k)
            if (!fixed[k]) acc += gsign[k] * u[k];
        return acc;
    }
    return x[row_idx[r - off]];
}

// The responses ``Uj`` (nrow, T, m) and ``Xj`` (nrow, T+1, n) of the LQ problem (factorised in
// ``F``) to each coupling row's multiplier: the energy row's input gradient is ``gsign`` on the
// free entries, a state row puts a unit cost gradient on its stacked state.
template <class D>
void row_responses(D d, long T, const Model& M, const double* wu, const std::uint8_t* fixed,
                   const double* gsign, bool has_E, const i64* row_idx, long nrow,
                   const Factor& F, double* Uj, double* Xj) {
    const int n = d.n(), m = d.m();
    const long off = has_E ? 1 : 0;
    ArenaScope scope;
    double* zu = zeros(T * m);
    double* ze = zeros(T * n);
    double* z0 = zeros(n);
    double* Lj = zeros((T + 1) * n);
    double* qx = zeros((T + 1) * n);
    double* qu = zeros(T * m);
    for (long r = 0; r < nrow; ++r) {
        const bool energy = has_E && r == 0;
        if (energy) {
            for (long k = 0; k < T * m; ++k) qu[k] = fixed[k] ? 0.0 : gsign[k];
        } else {
            fill(qu, T * m, 0.0);
            qx[row_idx[r - off]] = 1.0;
        }
        riccati_solve(d, T, M, {wu, fixed, zu}, F, {qx, qu, ze, z0},
                      {Xj + r * (T + 1) * n, Uj + r * T * m, Lj});
        if (!energy) qx[row_idx[r - off]] = 0.0;
    }
}

// The (symmetrised) Schur complement ``Sc`` (nrow, nrow) of the coupling rows: ``-D`` applied to
// the responses.
inline void coupling_matrix(long T, int n, int m, bool has_E, const i64* row_idx,
                            const std::uint8_t* fixed, const double* gsign, long nrow,
                            const double* Uj, const double* Xj, double* Sc) {
    const long off = has_E ? 1 : 0;
    for (long r = 0; r < nrow; ++r)
        for (long q = 0; q < nrow; ++q)
            Sc[r * nrow + q] = -row_dot(r, has_E, row_idx, off, T, m, fixed, gsign,
                                        Uj + q * T * m, Xj + q * (T + 1) * n);
    for (long r = 0; r < nrow; ++r)
        for (long q = 0; q < r; ++q) {
            const double avg = 0.5 * (Sc[r * nrow + q] + Sc[q * nrow + r]);
            Sc[r * nrow + q] = avg;
            Sc[q * nrow + r] = avg;
        }
}

// The feedforward terms ``k_t`` of every unit forecast entry, ``kmat`` (T m, T p), propagated
// together backward through the Riccati back-substitution with the fixed inputs held at zero
// (only the columns at or after the stage are nonzero).
template <class D>
void batched_backward(D d, long T, long p, const Model& M, const std::uint8_t* fixed,
                      const Factor& F, double* kmat) {
    const int n = d.n(), m = d.m();
    const long Tp = T * p;
    ArenaScope scope;
    double* pn = zeros(n * Tp);
    double* W = zeros(n * Tp);
    double* Y = zeros(n * Tp);
    double* Z = zeros(m * Tp);
    double* col = scratch(m);
    double* Hinv = scratch(m * m);
    double* HB = scratch(m * n);
    double* PC = scratch(n * p);
    fill(kmat, T * m * Tp, 0.0);
    for (long t = T - 1; t >= 0; --t) {
        const long c0 = t * p;
        const double* Pn = F.P + (t + 1) * n * n;
        const std::uint8_t* fx = fixed + t * m;
        // W = p_{t+1} + P_{t+1} E_t  (E_t = C in the columns of stage t)
        for (int i = 0; i < n; ++i)
            for (long j = 0; j < p; ++j) {
                double acc = 0.0;
                for (int k = 0; k < n; ++k) acc += Pn[i * n + k] * M.C[k * p + j];
                PC[i * p + j] = acc;
            }
        for (int i = 0; i < n; ++i) {
            for (long c = c0; c < Tp; ++c) W[i * Tp + c] = pn[i * Tp + c];
            for (long j = 0; j < p; ++j) W[i * Tp + c0 + j] += PC[i * p + j];
        }
        // k_t = -Huu^{-1} B' W on the free entries (Hinv: masked inverse of this stage)
        const double* Lt = F.Lc + t * m * m;
        for (int j = 0; j < m; ++j) {
            for (int i = 0; i < m; ++i) col[i] = i == j ? 1.0 : 0.0;
            ldl_solve(Lt, col, m, m);
            for (int i = 0; i < m; ++i) Hinv[i * m + j] = (fx[i] || fx[j]) ? 0.0 : col[i];
        }
        for (int i = 0; i < m; ++i)
            for (int k = 0; k < n; ++k) {
                double acc = 0.0;
                for (int j = 0; j < m; ++j) acc -= Hinv[i * m + j] * M.B[k * m + j];
                HB[i * n + k] = acc;
            }
        for (int i = 0; i < m; ++i) {
            double* kr = kmat + (t * m + i) * Tp;
            for (long c = c0; c < Tp; ++c) kr[c] = 0.0;
            for (int k = 0; k < n; ++k) axpy_cols(kr, HB[i * n + k], W + k * Tp, c0, Tp);
        }
        if (t == 0) break;
        // p_t = K' Hu k + Acl' (P (B k + E_t) + p_{t+1})   (Joseph form, zero costs)
        for (int i = 0; i < n; ++i) {
            double* Wi = W + i * Tp;
            for (long c = c0; c < Tp; ++c) Wi[c] = 0.0;
            for (int k = 0; k < m; ++k)
                axpy_cols(Wi, M.B[i * m + k], kmat + (t * m + k) * Tp, c0, Tp);
            for (long j = 0; j < p; ++j) Wi[c0 + j] += M.C[i * p + j];
        }
        for (int i = 0; i < n; ++i) {
            double* Yi = Y + i * Tp;
            for (long c = c0; c < Tp; ++c) Yi[c] = pn[i * Tp + c];
            for (int k = 0; k < n; ++k) axpy_cols(Yi, Pn[i * n + k], W + k * Tp, c0, Tp);
        }
        for (int i = 0; i < m; ++i) {
            double* Zi = Z + i * Tp;
            for (long c = c0; c < Tp; ++c) Zi[c] = 0.0;
            for (int k = 0; k < m; ++k)
                axpy_cols(Zi, M.R2[i * m + k], kmat + (t * m + k) * Tp, c0, Tp);
        }
        const double* K = F.Kg + t * m * n;
        const double* Ac = F.Acl + t * n * n;
        for (int i = 0; i < n; ++i) {
            double* pi = pn + i * Tp;
            for (long c = c0; c < Tp; ++c) pi[c] = 0.0;
            for (int k = 0; k < m; ++k) axpy_cols(pi, K[k * n + i], Z + k * Tp, c0, Tp);
            for (int k = 0; k < n; ++k) axpy_cols(pi, Ac[k * n + i], Y + k * Tp, c0, Tp);
        }
    }
}

// The forward pass (``x_0 = 0``, ``u_t = K_t x_t + k_t``, the dynamics) of every unit forecast
// entry into ``J`` (T m, T p). The stacked states ``(t+1) n + i`` with ``slot[.] >= 0`` are
// copied to row ``slot[.]`` of ``Jx`` (the only rows of ``d x / d S`` the coupling rows read).
template <class D>
void batched_forward(D d, long T, long p, const Model& M, const Factor& F, const double* kmat,
                     double* J, const i64* slot, double* Jx) {
    const int n = d.n(), m = d.m();
    const long Tp = T * p;
    ArenaScope scope;
    double* X = zeros(n * Tp);
    double* Xn = zeros(n * Tp);
    for (long t = 0; t < T; ++t) {
        const double* K = F.Kg + t * m * n;
        for (int i = 0; i < m; ++i) {
            const long r = t * m + i;
            double* Jr = J + r * Tp;
            for (long c = 0; c < Tp; ++c) Jr[c] = kmat[r * Tp + c];
            for (int k = 0; k < n; ++k) axpy_cols(Jr, K[i * n + k], X + k * Tp, 0, Tp);
        }
        for (int i = 0; i < n; ++i) {
            double* Xi = Xn + i * Tp;
            for (long c = 0; c < Tp; ++c) Xi[c] = 0.0;
            for (int k = 0; k < n; ++k) axpy_cols(Xi, M.A[i * n + k], X + k * Tp, 0, Tp);
            for (int k = 0; k < m; ++k)
                axpy_cols(Xi, M.B[i * m + k], J + (t * m + k) * Tp, 0, Tp);
            for (long j = 0; j < p; ++j) Xi[t * p + j] += M.C[i * p + j];
        }
        std::swap(X, Xn);  // X = the new states (Xn is overwritten before it is read again)
        if (slot != nullptr)
            for (int i = 0; i < n; ++i) {
                const i64 s = slot[(t + 1) * n + i];
                if (s >= 0) copy(Jx + s * Tp, X + i * Tp, Tp);
            }
    }
}

// ``J += U dnu`` with ``Sc dnu = D J``, all columns at once (``Sc`` factorised by `ldl`).
// ``DJ`` (nrow, T p) holds the state rows of ``D J`` on entry (row 0 is the energy row's, added
// here, when ``has_E``).
inline void add_row_corrections(long T, int m, long Tp, double* J, double* DJ, const double* Sc,
                                const double* Uj, bool has_E, long nrow,
                                const std::uint8_t* fixed, const double* gsign) {
    ArenaScope scope;
    if (has_E) {
        for (long c = 0; c < Tp; ++c) DJ[c] = 0.0;
        for (long k = 0; k < T * m; ++k)
            if (!fixed[k]) axpy_cols(DJ, gsign[k], J + k * Tp, 0, Tp);
    }
    double* vec = scratch(nrow);
    for (long c = 0; c < Tp; ++c) {
        for (long r = 0; r < nrow; ++r) vec[r] = DJ[r * Tp + c];
        ldl_solve(Sc, vec, int(nrow), int(nrow));
        for (long r = 0; r < nrow; ++r) DJ[r * Tp + c] = vec[r];
    }
    for (long t = 0; t < T; ++t)
        for (int i = 0; i < m; ++i)
            for (long r = 0; r < nrow; ++r)
                axpy_cols(J + (t * m + i) * Tp, Uj[(r * T + t) * m + i], DJ + r * Tp, 0, Tp);
}

}  // namespace sens

// ``J = d u / d S`` (T m, T p) of the plan on the active set; false (``J`` zero) when a
// factorisation fails (linearly dependent active rows).
//
// ``M.C`` is (n, p); ``ucode`` (T, m) is nonzero on the fixed inputs; ``gsign`` (T, m) the signs
// of the energy row; ``row_idx`` (nr,) the flat indices into the (T+1, n) states of the active
// state bounds, each in ``[0, (T+1) n)``.
template <class D>
bool active_set_jacobian(D d, long T, long p, const Model& M, const i64* ucode,
                         const double* gsign, bool energy_row, const i64* row_idx, long nr,
                         double* J) {
    const int n = d.n(), m = d.m();
    const long Tp = T * p;
    ArenaScope scope;
    fill(J, T * m * Tp, 0.0);
    std::uint8_t* fixed = bytes(T * m);
    for (long k = 0; k < T * m; ++k) fixed[k] = ucode[k] != 0;
    const Factor F = Factor::scratch(T, n, m);
    double* wx = zeros((T + 1) * n);
    double* wu = zeros(T * m);
    if (!riccati_factor(d, T, M, wx, wu, fixed, F)) return false;
    bool has_E = false;
    if (energy_row)
        for (long k = 0; k < T * m; ++k)
            if (!fixed[k]) has_E = true;
    const long off = has_E ? 1 : 0;
    const long nrow = nr + off;
    double* Uj = zeros(nrow * T * m);
    double* Xj = zeros(nrow * (T + 1) * n);
    sens::row_responses(d, T, M, wu, fixed, gsign, has_E, row_idx, nrow, F, Uj, Xj);
    double* Sc = scratch(nrow * nrow);
    sens::coupling_matrix(T, n, m, has_E, row_idx, fixed, gsign, nrow, Uj, Xj, Sc);
    if (nrow > 0 && !ldl(Sc, int(nrow), int(nrow))) return false;
    // D J, its state rows filled by the forward pass (a repeated row is filled once, copied)
    double* DJ = zeros(nrow * Tp);
    i64* slot = nullptr;
    if (nr > 0) {
        slot = ints((T + 1) * n);
        for (long s = 0; s < (T + 1) * n; ++s) slot[s] = -1;
        for (long r = 0; r < nr; ++r)
            if (slot[row_idx[r]] < 0) slot[row_idx[r]] = off + r;
    }
    double* kmat = scratch(T * m * Tp);
    sens::batched_backward(d, T, p, M, fixed, F, kmat);
    sens::batched_forward(d, T, p, M, F, kmat, J, slot, DJ);
    for (long r = 0; r < nr; ++r)
        if (slot[row_idx[r]] != off + r) copy(DJ + (off + r) * Tp, DJ + slot[row_idx[r]] * Tp, Tp);
    if (nrow > 0) sens::add_row_corrections(T, m, Tp, J, DJ, Sc, Uj, has_E, nrow, fixed, gsign);
    return true;
}

namespace sens {

// ``out = X Y`` for ``X`` (r, k), ``Y`` (k, c), skipping the zero entries of ``X``.
inline void matmul(const double* X, const double* Y, int r, int k, long c, double* out) {
    for (long q = 0; q < r * c; ++q) out[q] = 0.0;
    for (int i = 0; i < r; ++i)
        for (int l = 0; l < k; ++l) {
            const double a = X[i * k + l];
            if (a != 0.0)
                for (long j = 0; j < c; ++j) out[i * c + j] += a * Y[l * c + j];
        }
}

// ``G = -H^+ B'`` (m, n) of a stage: ``H^+`` the inverse of ``H`` on the free entries (by the
// stage's LDL' factor ``Lt`` of the masked ``H``, one unit column at a time), zero elsewhere.
inline void masked_gain(const double* Lt, const double* B, const std::uint8_t* fx, int n, int m,
                        double* Hinv, double* col, double* G) {
    for (int j = 0; j < m; ++j) {
        for (int i = 0; i < m; ++i) col[i] = i == j ? 1.0 : 0.0;
        ldl_solve(Lt, col, m, m);
        for (int i = 0; i < m; ++i) Hinv[i * m + j] = (fx[i] || fx[j]) ? 0.0 : col[i];
    }
    for (int i = 0; i < m; ++i)
        for (int k = 0; k < n; ++k) G[i * n + k] = 0.0;
    for (int i = 0; i < m; ++i)
        for (int l = 0; l < m; ++l) {
            const double a = Hinv[i * m + l];
            if (a != 0.0)
                for (int k = 0; k < n; ++k) G[i * n + k] += a * B[k * m + l];
        }
    for (int q = 0; q < m * n; ++q) G[q] = -G[q];
}

}  // namespace sens

// The first action's rows of the sensitivity with the ``fixed`` inputs held and no coupling
// row: ``state = d u_0 / d x_0 = K_0`` (m, n) and ``rows = d u_0 / d S`` (m, T p), by
// ``d u_0 / d c_s = G_s P_{s+1}`` with ``G_0 = -H_0^+ B'``, ``G_s = G_{s-1} F_s``,
// ``F_s = Acl_s' + (K_s' R2 + Acl_s' P_{s+1} B) (-H_s^+ B')``: ``O(T (n + m)^3)``. False (both
// zero) when the Riccati factorisation meets a non-positive pivot.
template <class D>
bool first_action_rows(D d, long T, long p, const Model& M, const std::uint8_t* fixed,
                       double* state, double* rows) {
    const int n = d.n(), m = d.m();
    ArenaScope scope;
    fill(state, m * n, 0.0);
    fill(rows, m * T * p, 0.0);
    const Factor F = Factor::scratch(T, n, m);
    double* wx = zeros((T + 1) * n);
    double* wu = zeros(T * m);
    if (!riccati_factor(d, T, M, wx, wu, fixed, F)) return false;
    copy(state, F.Kg, m * n);
    double* Hinv = scratch(m * m);
    double* col = scratch(m);
    double* G = scratch(m * n);
    double* Gs = scratch(m * n);
    double* Gn = scratch(m * n);
    double* AclT = scratch(n * n);
    double* KT = scratch(n * m);
    double* KR = scratch(n * m);
    double* AP = scratch(n * n);
    double* APB = scratch(n * m);
    double* Fs = scratch(n * n);
    double* GP = scratch(m * n);
    double* block = scratch(m * p);
    sens::masked_gain(F.Lc, M.B, fixed, n, m, Hinv, col, G);
    for (long s = 0; s < T; ++s) {
        const double* Pn = F.P + (s + 1) * n * n;
        if (s > 0) {
            const double* Ac = F.Acl + s * n * n;
            const double* K = F.Kg + s * m * n;
            for (int i = 0; i < n; ++i)
                for (int j = 0; j < n; ++j) AclT[i * n + j] = Ac[j * n + i];
            for (int i = 0; i < n; ++i)
                for (int j = 0; j < m; ++j) KT[i * m + j] = K[j * n + i];
            sens::matmul(KT, M.R2, n, m, m, KR);
            sens::matmul(AclT, Pn, n, n, n, AP);
            sens::matmul(AP, M.B, n, n, m, APB);
            for (int q = 0; q < n * m; ++q) KR[q] += APB[q];  // left = K' R2 + Acl' P B
            sens::masked_gain(F.Lc + s * m * m, M.B, fixed + s * m, n, m, Hinv, col, Gs);
            sens::matmul(KR, Gs, n, m, n, Fs);
            for (int q = 0; q < n * n; ++q) Fs[q] += AclT[q];  // F = Acl' + left (-H^+ B')
            sens::matmul(G, Fs, m, n, n, Gn);
            std::swap(G, Gn);
        }
        sens::matmul(G, Pn, m, n, n, GP);
        sens::matmul(GP, M.C, m, n, p, block);
        for (int i = 0; i < m; ++i)
            for (long j = 0; j < p; ++j) rows[i * T * p + s * p + j] = block[i * p + j];
    }
    return true;
}

}  // namespace bae

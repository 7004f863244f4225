// The LQ problem by a Riccati recursion: factorisation and one right-hand side.
//
//     min sum_t 1/2 u'(R2 + diag wu_t) u + qu_t'u + sum_{t>=1} 1/2 x'(Q2 + diag wx_t) x + qx_t'x
//     s.t. x_{t+1} = A x_t + B u_t + e_t, x_0 = xstart, u_t[i] = ufix_t[i] where fixed_t[i]
//
// in O(T (n + m)^3) with small LDL' loops and Joseph-form updates (accurate when barrier
// weights reach 1e12). Input entries that are fixed are held exactly.
#pragma once

#include "common.hpp"

namespace bae {

// In-place LDL' of the leading ``m x m`` block of ``L`` (leading dimension ``ld``); false if
// not positive definite. Below the diagonal: the unit lower factor; on it: ``1 / D``.
inline bool ldl(double* L, int m, int ld) {
    for (int j = 0; j < m; ++j) {
        double d = L[j * ld + j];
        for (int k = 0; k < j; ++k) d -= L[j * ld + k] * L[j * ld + k] * L[k * ld + k];
        if (!(d > 0.0)) return false;
        const double inv = 1.0 / d;
        L[j * ld + j] = inv;
        for (int i = j + 1; i < m; ++i) {
            double acc = L[i * ld + j];
            for (int k = 0; k < j; ++k) acc -= L[i * ld + k] * L[j * ld + k] * L[k * ld + k];
            L[i * ld + j] = acc;
        }
    }
    for (int j = 0; j < m; ++j)
        for (int i = j + 1; i < m; ++i) L[i * ld + j] *= L[j * ld + j];
    return true;
}

// Solve ``L D L' y = b`` in place (``L`` from `ldl`).
inline void ldl_solve(const double* L, double* b, int m, int ld) {
    for (int i = 0; i < m; ++i) {
        double acc = b[i];
        for (int k = 0; k < i; ++k) acc -= L[i * ld + k] * b[k];
        b[i] = acc;
    }
    for (int i = 0; i < m; ++i) b[i] *= L[i * ld + i];
    for (int i = m - 1; i >= 0; --i) {
        double acc = b[i];
        for (int k = i + 1; k < m; ++k) acc -= L[k * ld + i] * b[k];
        b[i] = acc;
    }
}

// The model's matrices (``Q2 = 2 Q``, ``R2 = 2 R``).
struct Model {
    const double *A, *B, *C, *Q2, *R2;
};

// A Riccati factorisation, for ``T`` stages (read only once made: a solve takes its
// back-substitution vectors from its thread's scratch, so threads may share a factor).
struct Factor {
    double* P;    // (T + 1, n, n)
    double* Huu;  // (T, m, m)
    double* Lc;   // (T, m, m)
    double* Kg;   // (T, m, n)
    double* Acl;  // (T, n, n)
    static std::size_t size(long T, long n, long m) {
        return (T + 1) * n * n + 2 * T * m * m + T * m * n + T * n * n;
    }
    // Carve a factor out of ``size`` contiguous doubles.
    static Factor on(double* p, long T, long n, long m) {
        Factor f;
        f.P = p, p += (T + 1) * n * n;
        f.Huu = p, p += T * m * m;
        f.Lc = p, p += T * m * m;
        f.Kg = p, p += T * m * n;
        f.Acl = p;
        return f;
    }
    static Factor scratch(long T, long n, long m) { return on(bae::scratch(size(T, n, m)), T, n, m); }
};

// Joseph form ``P_t = Q_t + K' Hu K + Acl' P_{t+1} Acl`` (symmetric by construction).
template <class D>
inline void joseph(D d, const Model& M, const double* wx, const double* wu, long t, const Factor& F,
                   double* PAc, double* HK) {
    const int n = d.n(), m = d.m();
    const double* Pn = F.P + (t + 1) * n * n;
    const double* K = F.Kg + t * m * n;
    const double* Ac = F.Acl + t * n * n;
    double* Pt = F.P + t * n * n;
    // every product runs its innermost loop along a row (contiguous, vectorisable), and each
    // entry still sums its terms in the order k = 0, 1, ...
    for (int i = 0; i < n; ++i) {
        double* row = PAc + i * n;
        for (int j = 0; j < n; ++j) row[j] = 0.0;
        for (int k = 0; k < n; ++k) {
            const double a = Pn[i * n + k];
            const double* src = Ac + k * n;
            for (int j = 0; j < n; ++j) row[j] += a * src[j];
        }
    }
    for (int i = 0; i < m; ++i) {
        double* row = HK + i * n;
        const double w = wu[t * m + i];
        for (int j = 0; j < n; ++j) row[j] = w * K[i * n + j];
        for (int k = 0; k < m; ++k) {
            const double a = M.R2[i * m + k];
            const double* src = K + k * n;
            for (int j = 0; j < n; ++j) row[j] += a * src[j];
        }
    }
    for (int i = 0; i < n; ++i)
        for (int j = i; j < n; ++j) Pt[i * n + j] = M.Q2[i * n + j];
    for (int k = 0; k < m; ++k)
        for (int i = 0; i < n; ++i) {
            const double a = K[k * n + i];
            const double* src = HK + k * n;
            double* row = Pt + i * n;
            for (int j = i; j < n; ++j) row[j] += a * src[j];
        }
    for (int k = 0; k < n; ++k)
        for (int i = 0; i < n; ++i) {
            const double a = Ac[k * n + i];
            const double* src = PAc + k * n;
            double* row = Pt + i * n;
            for (int j = i; j < n; ++j) row[j] += a * src[j];
        }
    for (int i = 0; i < n; ++i) Pt[i * n + i] += wx[t * n + i];
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < i; ++j) Pt[i * n + j] = Pt[j * n + i];
}

// Backward Riccati factorisation (matrices only); false on a non-PD pivot.
//
// ``wx`` (T+1, n) (row 0 unused), ``wu`` / ``fixed`` (T, m).
template <class D>
bool riccati_factor(D d, long T, const Model& M, const double* wx, const double* wu,
                    const std::uint8_t* fixed, const Factor& F) {
    const int n = d.n(), m = d.m();
    ArenaScope scope;
    double* PB = scratch(n * m);
    double* G = scratch(m * n);
    double* PAc = scratch(n * n);
    double* HK = scratch(m * n);
    double* L = scratch(m * m);
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) F.P[(T * n + i) * n + j] = M.Q2[i * n + j];
        F.P[(T * n + i) * n + i] += wx[T * n + i];
    }
    for (long t = T - 1; t >= 0; --t) {
        const double* Pn = F.P + (t + 1) * n * n;
        const std::uint8_t* fx = fixed + t * m;
        for (int i = 0; i < n; ++i) {  // PB = P_{t+1} B
            double* row = PB + i * m;
            for (int j = 0; j < m; ++j) row[j] = 0.0;
            for (int k = 0; k < n; ++k) {
                const double a = Pn[i * n + k];
                const double* src = M.B + k * m;
                for (int j = 0; j < m; ++j) row[j] += a * src[j];
            }
        }
        double* H = F.Huu + t * m * m;  // H = R2 + diag wu + B' PB
        for (int i = 0; i < m; ++i)
            for (int j = 0; j < m; ++j) H[i * m + j] = M.R2[i * m + j] + (i == j ? wu[t * m + i] : 0.0);
        for (int k = 0; k < n; ++k)
            for (int i = 0; i < m; ++i) {
                const double a = M.B[k * m + i];
                const double* src = PB + k * m;
                double* row = H + i * m;
                for (int j = 0; j < m; ++j) row[j] += a * src[j];
            }
        for (int i = 0; i < m; ++i)
            for (int j = 0; j < m; ++j)
                L[i * m + j] = (fx[i] || fx[j]) ? (i == j ? 1.0 : 0.0) : H[i * m + j];
        for (int i = 0; i < m; ++i)  // G = PB' A
            for (int j = 0; j < n; ++j) G[i * n + j] = 0.0;
        for (int k = 0; k < n; ++k)
            for (int i = 0; i < m; ++i) {
                const double a = PB[k * m + i];
                const double* src = M.A + k * n;
                double* row = G + i * n;
                for (int j = 0; j < n; ++j) row[j] += a * src[j];
            }
        if (!ldl(L, m, m)) return false;
        double* Lt = F.Lc + t * m * m;
        for (int k = 0; k < m * m; ++k) Lt[k] = L[k];
        // K = -(L D L')^{-1} G on the free entries (0 on the fixed ones), all columns at once
        double* K = F.Kg + t * m * n;
        for (int i = 0; i < m; ++i)
            for (int j = 0; j < n; ++j) K[i * n + j] = fx[i] ? 0.0 : -G[i * n + j];
        for (int i = 0; i < m; ++i)
            for (int k = 0; k < i; ++k) {
                const double a = L[i * m + k];
                for (int j = 0; j < n; ++j) K[i * n + j] -= a * K[k * n + j];
            }
        for (int i = 0; i < m; ++i)
            for (int j = 0; j < n; ++j) K[i * n + j] *= L[i * m + i];
        for (int i = m - 1; i >= 0; --i)
            for (int k = i + 1; k < m; ++k) {
                const double a = L[k * m + i];
                for (int j = 0; j < n; ++j) K[i * n + j] -= a * K[k * n + j];
            }
        double* Ac = F.Acl + t * n * n;  // Acl = A + B K
        for (int i = 0; i < n; ++i) {
            double* row = Ac + i * n;
            for (int j = 0; j < n; ++j) row[j] = M.A[i * n + j];
            for (int k = 0; k < m; ++k) {
                const double a = M.B[i * m + k];
                const double* src = K + k * n;
                for (int j = 0; j < n; ++j) row[j] += a * src[j];
            }
        }
        if (t >= 1) joseph(d, M, wx, wu, t, F, PAc, HK);
    }
    return true;
}

// ``cf = sum_{i fixed} (K_t' Hu_t + Acl_t' P_{t+1} B)[:, i] ufix_t[i]``, ``Hu = R2 + diag wu``.
template <class D>
inline void fixed_term(D d, const Model& M, const double* wu, const std::uint8_t* fixed,
                       const double* ufix, const Factor& F, long t, double* pb, double* cf) {
    const int n = d.n(), m = d.m();
    const double* Pn = F.P + (t + 1) * n * n;
    const double* K = F.Kg + t * m * n;
    const double* Ac = F.Acl + t * n * n;
    for (int j = 0; j < n; ++j) cf[j] = 0.0;
    for (int i = 0; i < m; ++i) {
        if (!fixed[t * m + i]) continue;
        const double f = ufix[t * m + i];
        for (int k = 0; k < n; ++k) {
            double acc = 0.0;
            for (int q = 0; q < n; ++q) acc += Pn[k * n + q] * M.B[q * m + i];
            pb[k] = acc;
        }
        for (int j = 0; j < n; ++j) {
            double acc = 0.0;
            for (int k = 0; k < m; ++k)
                acc += K[k * n + j] * (M.R2[k * m + i] + (k == i ? wu[t * m + i] : 0.0));
            for (int k = 0; k < n; ++k) acc += Ac[k * n + j] * pb[k];
            cf[j] += acc * f;
        }
    }
}

// Back-substitution and forward pass for one right-hand side (after `riccati_factor`), into
// the trajectory ``out``.
// The inputs' side of an LQ solve: the diagonal weights ``wu`` (T, m) the factor was made with,
// which inputs are held (``fixed``, (T, m)) and at what values (``ufix``, read where held).
struct Inputs {
    const double* wu;
    const std::uint8_t* fixed;
    const double* ufix;
};

// A right-hand side: the linear costs ``qx`` (T + 1, n) and ``qu`` (T, m), the dynamics'
// offsets ``e`` (T, n) and the start ``xstart`` (n).
struct Rhs {
    const double *qx, *qu, *e, *xstart;
};

// A trajectory: ``x`` (T + 1, n), ``u`` (T, m) and the costates ``lam`` (T + 1, n), row 0 unused.
struct Traj {
    double *x, *u, *lam;
};

template <class D>
void riccati_solve(D d, long T, const Model& M, const Inputs& in, const Factor& F, const Rhs& r,
                   const Traj& out) {
    const int n = d.n(), m = d.m();
    const double *wu = in.wu, *ufix = in.ufix, *qx = r.qx, *qu = r.qu, *e = r.e;
    const std::uint8_t* fixed = in.fixed;
    double *x = out.x, *u = out.u, *lam = out.lam;
    const double* xstart = r.xstart;
    ArenaScope scope;
    double* w = scratch(n);
    double* pb = scratch(n);
    double* cf = scratch(n);
    double* pv = scratch((T + 1) * n);  // p_t
    double* kv = scratch(T * m);        // k_t
    for (int i = 0; i < n; ++i) pv[T * n + i] = qx[T * n + i];
    for (long t = T - 1; t >= 0; --t) {
        const double* Pn = F.P + (t + 1) * n * n;
        for (int i = 0; i < n; ++i) {
            double acc = pv[(t + 1) * n + i];
            for (int k = 0; k < n; ++k) acc += Pn[i * n + k] * e[t * n + k];
            w[i] = acc;  // p_{t+1} + P_{t+1} e_t
        }
        double* k_t = kv + t * m;
        const double* H = F.Huu + t * m * m;
        const std::uint8_t* fx = fixed + t * m;
        for (int i = 0; i < m; ++i) {
            if (fx[i]) {
                k_t[i] = ufix[t * m + i];
            } else {
                double acc = -qu[t * m + i];
                for (int k = 0; k < n; ++k) acc -= M.B[k * m + i] * w[k];
                for (int j = 0; j < m; ++j)
                    if (fx[j]) acc -= H[i * m + j] * ufix[t * m + j];
                k_t[i] = acc;
            }
        }
        ldl_solve(F.Lc + t * m * m, k_t, m, m);
        if (t >= 1) {
            fixed_term(d, M, wu, fixed, ufix, F, t, pb, cf);
            const double* K = F.Kg + t * m * n;
            const double* Ac = F.Acl + t * n * n;
            for (int j = 0; j < n; ++j) {
                double acc = qx[t * n + j] + cf[j];
                for (int k = 0; k < m; ++k) acc += K[k * n + j] * qu[t * m + k];
                for (int k = 0; k < n; ++k) acc += Ac[k * n + j] * w[k];
                pv[t * n + j] = acc;
            }
        }
    }
    // forward pass: u_t = K_t x_t + k_t, lam_t = P_t x_t + p_t, x_{t+1} = Acl_t x_t + B k_t + e_t
    for (int i = 0; i < n; ++i) x[i] = xstart[i];
    for (long t = 0; t < T; ++t) {
        const double* K = F.Kg + t * m * n;
        const double* Ac = F.Acl + t * n * n;
        const double* xt = x + t * n;
        for (int i = 0; i < m; ++i) {
            double acc = kv[t * m + i];
            for (int j = 0; j < n; ++j) acc += K[i * n + j] * xt[j];
            u[t * m + i] = acc;
        }
        double* xn = x + (t + 1) * n;
        for (int i = 0; i < n; ++i) {
            double acc = e[t * n + i];
            for (int j = 0; j < m; ++j) acc += M.B[i * m + j] * kv[t * m + j];
            for (int j = 0; j < n; ++j) acc += Ac[i * n + j] * xt[j];
            xn[i] = acc;
        }
        const double* Pn = F.P + (t + 1) * n * n;
        for (int i = 0; i < n; ++i) {
            double acc = pv[(t + 1) * n + i];
            for (int j = 0; j < n; ++j) acc += Pn[i * n + j] * xn[j];
            lam[(t + 1) * n + i] = acc;
        }
    }
}

}  // namespace bae

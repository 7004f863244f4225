// KKT measures of the MPC solver: the scale-aware residual, the objective, input stationarity.
#pragma once

#include <algorithm>

#include "riccati.hpp"

namespace bae {

// The box bounds of the inputs and states, and the energy budget.
struct Limits {
    const double *ulo, *uhi;  // (T, m)
    const double *xlo, *xhi;  // (T + 1, n), row 0 unused
    double E;
};

// A plan and its multipliers (``x``, ``lam``, ``zxl``, ``zxu``: (T + 1, n), row 0 unused).
struct Point {
    double *u, *x, *lam, *zul, *zuu, *zxl, *zxu, *g;
    double nuE;
};

// Zero the multipliers of a point (``g`` and ``nuE`` included).
inline void zero_multipliers(long T, long n, long m, const Point& pt) {
    fill(pt.zul, T * m, 0.0);
    fill(pt.zuu, T * m, 0.0);
    fill(pt.zxl, (T + 1) * n, 0.0);
    fill(pt.zxu, (T + 1) * n, 0.0);
    fill(pt.g, T * m, 0.0);
}

// One entry's bounds folded into the scale, primal, complementarity and dual maxima.
inline void bounds_at(double v, double lo, double hi, double zl, double zu, double& xl, double& pr,
                      double& cp, double& du) {
    if (std::isfinite(lo)) {
        xl = std::max(xl, std::abs(lo));
        pr = std::max(pr, lo - v);
        cp = std::max(cp, std::abs(zl * (v - lo)));
    } else {
        du = std::max(du, std::abs(zl));
    }
    if (std::isfinite(hi)) {
        xl = std::max(xl, std::abs(hi));
        pr = std::max(pr, v - hi);
        cp = std::max(cp, std::abs(zu * (hi - v)));
    } else {
        du = std::max(du, std::abs(zu));
    }
    du = std::max(du, std::max(-zl, -zu));
}

struct Certificate {
    double kkt, J, violation;
};

// The scale-aware KKT residual, the objective and the violation of a plan, in one pass.
//
// Rolls ``u`` out into ``x`` stage by stage and measures each stage's rows as soon as its state
// exists. The residual is the max of: stationarity / gs, primal violation / xs,
// complementarity / (gs xs), negative multipliers / gs, where ``gs`` is ``max(1, largest term of
// the stationarity equations)`` and ``xs`` is ``max(1, largest |u|, |x| or finite bound)``.
template <class D>
Certificate certificate(D d, long T, const Model& M, const double* c, const double* x0,
                        const Limits& L, const Point& pt) {
    const int n = d.n(), m = d.m();
    double gs = 1.0, xs = 1.0, stat = 0.0, prim = 0.0, comp = 0.0, dual = 0.0, sub = 0.0;
    double J = 0.0, viol = 0.0, l1 = 0.0;
    const double nuE = pt.nuE;
    double* x = pt.x;
    for (int i = 0; i < n; ++i) {
        x[i] = x0[i];
        for (int j = 0; j < n; ++j) J += 0.5 * x0[i] * M.Q2[i * n + j] * x0[j];
    }
    for (long t = 0; t < T; ++t) {
        const double* xt = x + t * n;
        const double* ut = pt.u + t * m;
        double* xn = x + (t + 1) * n;
        for (int i = 0; i < n; ++i) {
            double s = c[t * n + i];
            for (int j = 0; j < n; ++j) s += M.A[i * n + j] * xt[j];
            for (int j = 0; j < m; ++j) s += M.B[i * m + j] * ut[j];
            xn[i] = s;
        }
        // the input rows of stage t
        double gl = 0.0, xl = 0.0, st = 0.0, pr = 0.0, cp = 0.0, du = 0.0, sb = 0.0;
        double quad = 0.0, a1 = 0.0;
        const double* ln = pt.lam + (t + 1) * n;
        for (int i = 0; i < m; ++i) {
            const double ui = ut[i], zl = pt.zul[t * m + i], zu = pt.zuu[t * m + i];
            double r = 0.0;
            for (int j = 0; j < m; ++j) {
                const double v = M.R2[i * m + j] * ut[j];
                r += v;
                gl = std::max(gl, std::abs(v));
            }
            quad += ui * r;
            for (int j = 0; j < n; ++j) {
                const double v = M.B[j * m + i] * ln[j];
                r += v;
                gl = std::max(gl, std::abs(v));
            }
            const double gi = pt.g[t * m + i];
            const double ng = nuE * gi;
            r += -zl + zu + ng;
            gl = std::max(std::max(gl, std::max(std::abs(zl), std::abs(zu))), std::abs(ng));
            st = std::max(st, std::abs(r));
            xl = std::max(xl, std::abs(ui));
            a1 += std::abs(ui);
            bounds_at(ui, L.ulo[t * m + i], L.uhi[t * m + i], zl, zu, xl, pr, cp, du);
            if (nuE != 0.0) {
                sb = std::max(sb, std::abs(gi) - 1.0);
                cp = std::max(cp, std::abs(nuE * (std::abs(ui) - gi * ui)));
            }
        }
        // the rows of state x_{t+1}
        const long s = t + 1;
        double gx = 0.0, xx = 0.0, sx = 0.0, px = 0.0, cx = 0.0, dx = 0.0, qx = 0.0, vx = 0.0;
        for (int i = 0; i < n; ++i) {
            const double xi = x[s * n + i], zl = pt.zxl[s * n + i], zu = pt.zxu[s * n + i];
            const double li = pt.lam[s * n + i];
            double r = -li - zl + zu;
            gx = std::max(std::max(gx, std::max(std::abs(li), std::abs(zl))), std::abs(zu));
            double q = 0.0;
            for (int j = 0; j < n; ++j) {
                double v = M.Q2[i * n + j] * x[s * n + j];
                q += v;
                r += v;
                gx = std::max(gx, std::abs(v));
                if (s < T) {
                    v = M.A[j * n + i] * pt.lam[(s + 1) * n + j];
                    r += v;
                    gx = std::max(gx, std::abs(v));
                }
            }
            qx += xi * q;
            sx = std::max(sx, std::abs(r));
            xx = std::max(xx, std::abs(xi));
            const double lo = L.xlo[s * n + i], hi = L.xhi[s * n + i];
            vx += std::max(0.0, xi - hi) + std::max(0.0, lo - xi);
            bounds_at(xi, lo, hi, zl, zu, xx, px, cx, dx);
        }
        gs = std::max(gs, std::max(gl, gx));
        xs = std::max(xs, std::max(xl, xx));
        stat = std::max(stat, std::max(st, sx));
        prim = std::max(prim, std::max(pr, px));
        comp = std::max(comp, std::max(cp, cx));
        dual = std::max(dual, std::max(du, dx));
        sub = std::max(sub, sb);
        J += 0.5 * (quad + qx);
        viol += vx;
        l1 += a1;
    }
    if (std::isfinite(L.E)) {
        xs = std::max(xs, L.E);
        prim = std::max(prim, l1 - L.E);
        comp = std::max(comp, std::abs(nuE * (L.E - l1)));
        dual = std::max(dual, -nuE);
        viol += std::max(0.0, l1 - L.E);
    } else {
        dual = std::max(dual, std::abs(nuE));
    }
    const double kkt = std::max(std::max(stat / gs, prim / xs),
                                std::max(comp / (gs * xs), dual / gs));
    return {std::max(kkt, sub), J, viol};
}

// ``(J, violation)``: the cost of Eq. (2) and the total violation of the state bounds and budget.
template <class D>
void objective_violation(D d, long T, const Model& M, const Limits& L, const double* u,
                         const double* x, double& J, double& viol) {
    const int n = d.n(), m = d.m();
    J = 0.0;
    viol = 0.0;
    double l1 = 0.0;
    for (long t = 0; t <= T; ++t)
        for (int i = 0; i < n; ++i) {
            double acc = 0.0;
            for (int j = 0; j < n; ++j) acc += M.Q2[i * n + j] * x[t * n + j];
            J += 0.5 * x[t * n + i] * acc;
            if (t >= 1)
                viol += std::max(0.0, x[t * n + i] - L.xhi[t * n + i]) +
                        std::max(0.0, L.xlo[t * n + i] - x[t * n + i]);
        }
    for (long t = 0; t < T; ++t)
        for (int i = 0; i < m; ++i) {
            double acc = 0.0;
            for (int j = 0; j < m; ++j) acc += M.R2[i * m + j] * u[t * m + j];
            J += 0.5 * u[t * m + i] * acc;
            l1 += std::abs(u[t * m + i]);
        }
    if (std::isfinite(L.E)) viol += std::max(0.0, l1 - L.E);
}

// Largest |input stationarity residual| (used to verify a polished point).
template <class D>
double input_stationarity(D d, long T, const Model& M, const Point& pt) {
    const int n = d.n(), m = d.m();
    double worst = 0.0;
    for (long t = 0; t < T; ++t)
        for (int i = 0; i < m; ++i) {
            double r = -pt.zul[t * m + i] + pt.zuu[t * m + i] + pt.nuE * pt.g[t * m + i];
            for (int j = 0; j < m; ++j) r += M.R2[i * m + j] * pt.u[t * m + j];
            for (int j = 0; j < n; ++j) r += M.B[j * m + i] * pt.lam[(t + 1) * n + j];
            worst = std::max(worst, std::abs(r));
        }
    return worst;
}

// A fixed entry's box multiplier is whatever balances its input stationarity.
template <class D>
void fixed_multipliers(D d, long T, const Model& M, const std::uint8_t* fixed, const Point& pt) {
    const int n = d.n(), m = d.m();
    for (long t = 0; t < T; ++t)
        for (int i = 0; i < m; ++i) {
            if (!fixed[t * m + i]) continue;
            double rho = pt.nuE * pt.g[t * m + i];
            for (int j = 0; j < m; ++j) rho += M.R2[i * m + j] * pt.u[t * m + j];
            for (int j = 0; j < n; ++j) rho += M.B[j * m + i] * pt.lam[(t + 1) * n + j];
            if (rho >= 0.0)
                pt.zul[t * m + i] = rho;
            else
                pt.zuu[t * m + i] = -rho;
        }
}

}  // namespace bae

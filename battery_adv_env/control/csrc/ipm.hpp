// The interior point method: Mehrotra predictor-corrector on the Riccati recursion.
//
// All inequalities are one flat list of "simple" rows ``g_j = sgn_j v_j - h_j <= 0`` on one input
// or state entry (plus, for the energy budget, the epigraph rows ``+-u - tau <= 0`` of input
// entries whose sign the box leaves open). The energy row couples all stages; it enters each
// Newton system as a rank-one term handled by a Sherman-Morrison step. The start is the LQ with
// unit weights on every row (as CVXOPT does), made perfectly centred. A primal residual stalling
// for five iterations (infeasible problems) ends the run with `CODE_FAILED`. Once the relative
// duality gap is below ``polish_gap`` the active set is read off the iterate and the QP on it is
// solved exactly (`polish_from_iterate`); a point is kept only if the KKT test accepts it.
#pragma once

#include "active_set.hpp"

namespace bae {

// How the interior point method runs: ``opts = [mu0, theta, step, polish_gap]`` (see
// `battery_adv_env.control.qp.default_options`), ``trace`` (k, 6) per-iteration records (may
// have 0 rows).
struct IPMSettings {
    double tol;
    long max_iter;
    bool polish;
    const double* opts;
    double* trace;
    long trace_rows;
};

// What a solve returns besides its point.
struct Outcome {
    int code;
    long iters;
    bool polished;
    double mu, kkt, J, violation;
};

template <class D>
class IPM {
  public:
    IPM(D d, const Problem& P, const double* c, const double* x0, const IPMSettings& S)
        : d_(d), P_(P), T_(P.T), n_(d.n()), m_(d.m()), nc_(P.nc), c_(c), x0_(x0), S_(S) {
        M_ = {P.A, P.B, P.C, P.Q2, P.R2};
        L_ = {P.ulo, P.uhi, P.xlo, P.xhi, P.E};
        R_ = {P.kind, P.idx, P.sgn, P.h, P.nc};
        has_E_ = P.has_E();
        const long T = T_, n = n_, m = m_, nc = nc_;
        fixed_ = bytes(T * m);
        epi_ = bytes(T * m);
        for (long k = 0; k < T * m; ++k) {
            fixed_[k] = P.fixed[k] != 0;
            epi_[k] = has_E_ && P.esg[k] == 0.0 && !fixed_[k];
        }
        ufix_ = scratch(T * m);  // the fixed entries' values (u_lo == u_hi), 0 elsewhere
        for (long k = 0; k < T * m; ++k) ufix_[k] = fixed_[k] ? P.ulo[k] : 0.0;
        F_ = Factor::scratch(T, n, m);
        u_ = scratch(T * m), x_ = scratch((T + 1) * n), tau_ = zeros(T * m);
        lam_ = zeros((T + 1) * n), s_ = filled(nc, 1.0), z_ = filled(nc, 1.0);
        ru_ = zeros(T * m), rtau_ = zeros(T * m), rx_ = zeros((T + 1) * n);
        rdyn_ = zeros(T * n), rp_ = scratch(nc), rc_ = zeros(nc);
        du_ = scratch(T * m), dx_ = scratch((T + 1) * n), dlam_ = zeros((T + 1) * n);
        dtau_ = zeros(T * m), du1_ = zeros(T * m), dx1_ = zeros((T + 1) * n);
        dlam1_ = zeros((T + 1) * n);
        qx_ = zeros((T + 1) * n), qu_ = zeros(T * m), qtau_ = zeros(T * m);
        wx_ = zeros((T + 1) * n), wu_ = zeros(T * m), a_ = filled(T * m, 1.0), b_ = zeros(T * m);
        ds_ = scratch(nc), dz_ = scratch(nc), ds_a_ = scratch(nc), dz_a_ = scratch(nc);
        zero_nT_ = zeros(T * n), zero_qx_ = zeros((T + 1) * n), zero_u_ = zeros(T * m);
        zero_n_ = zeros(n);
    }

    // Solve; writes the plan into ``out`` (arrays the caller owns) and returns the outcome.
    Outcome solve(Point& out) {
        const long T = T_, n = n_, m = m_, nc = nc_;
        double xs_data = has_E_ ? std::max(1.0, P_.E) : 1.0;
        for (long j = 0; j < nc; ++j) xs_data = std::max(xs_data, std::abs(P_.h[j]));
        if (nc == 0 && !has_E_) return unconstrained(out);
        if (!start()) return failed(out, CODE_FAILED);
        double* phist = zeros(S_.max_iter + 1);
        int code = CODE_INACCURATE;
        long iters = 0;
        double mu = 0.0;
        for (long k = 0; k <= S_.max_iter; ++k) {
            double pres, dres, gap, xs, gs, rpE;
            mu = measure(xs_data, pres, dres, gap, xs, gs, rpE);
            phist[k] = pres;
            if (!(std::isfinite(pres) && std::isfinite(dres) && std::isfinite(gap))) {
                code = CODE_FAILED;
                break;
            }
            iters = k;
            if (k < S_.trace_rows) {
                S_.trace[k * 6 + 0] = gap;
                S_.trace[k * 6 + 1] = pres;
                S_.trace[k * 6 + 2] = dres;
            }
            const double pg = S_.opts[3];
            if (S_.polish && gap < pg && pres < pg && dres < pg) {
                ArenaScope scope;
                Point pol{};
                const IterateGuess guess{u_, s_, z_, ev_[0], ev_[1], gs, xs};
                RoundResult rr = polish_from_iterate(d_, T, M_, c_, x0_, L_, R_, P_.esg, epi_,
                                                     fixed_, guess, 4, pol);
                if (k < S_.trace_rows) S_.trace[k * 6 + 5] = rr.ok ? rr.rounds : -rr.rounds;
                if (rr.ok) {
                    copy(out.u, pol.u, T * m);
                    copy(out.lam, pol.lam, (T + 1) * n);
                    copy(out.zul, pol.zul, T * m);
                    copy(out.zuu, pol.zuu, T * m);
                    copy(out.zxl, pol.zxl, (T + 1) * n);
                    copy(out.zxu, pol.zxu, (T + 1) * n);
                    copy(out.g, pol.g, T * m);
                    out.nuE = pol.nuE;
                    return finish(out, k, true, mu);
                }
            }
            const int stop = stop_code(k, pres, dres, gap, phist);
            if (stop >= 0) {
                code = stop;
                break;
            }
            if (!newton_step(mu, rpE, k)) {
                code = CODE_FAILED;
                break;
            }
        }
        if (code == CODE_FAILED) return failed(out, CODE_FAILED);
        iterate_multipliers(out);
        copy(out.u, u_, T * m);
        copy(out.lam, lam_, (T + 1) * n);
        return finish(out, iters, false, mu);
    }

    // The result of a failed solve (zeros, infinite residual and objective).
    static Outcome fail_into(long T, long n, long m, const double* x0, Point& out, int code) {
        fill(out.u, T * m, 0.0);
        fill(out.x, (T + 1) * n, 0.0);
        for (long i = 0; i < n; ++i) out.x[i] = x0[i];
        fill(out.lam, (T + 1) * n, 0.0);
        zero_multipliers(T, n, m, out);
        out.nuE = 0.0;
        return {code, 0, false, INF, INF, INF, INF};
    }

  private:
    Outcome failed(Point& out, int code) { return fail_into(T_, n_, m_, x0_, out, code); }

    // Roll the plan out, measure its KKT residual and build the outcome (code by that residual).
    Outcome finish(Point& out, long iters, bool polished, double mu) {
        Certificate cert = certificate(d_, T_, M_, c_, x0_, L_, out);
        int code = cert.kkt <= KKT_OPTIMAL ? CODE_OPTIMAL : CODE_INACCURATE;
        if (!std::isfinite(cert.kkt)) code = CODE_FAILED;
        return {code, iters, polished, mu, cert.kkt, cert.J, cert.violation};
    }

    // No inequality at all: one Riccati solve is the exact answer.
    Outcome unconstrained(Point& out) {
        const long T = T_, n = n_, m = m_;
        if (!riccati_factor(d_, T, M_, wx_, wu_, fixed_, F_)) return failed(out, CODE_FAILED);
        riccati_solve(d_, T, M_, {wu_, fixed_, ufix_}, F_, {zero_qx_, zero_u_, c_, x0_},
                      {x_, out.u, out.lam});
        zero_multipliers(T, n, m, out);
        out.nuE = 0.0;
        fixed_multipliers(d_, T, M_, fixed_, out);
        return finish(out, 0, true, 0.0);
    }

    double gather(long j, const double* uf, const double* xf, const double* tf) const {
        const i64 k = R_.kind[j], q = R_.idx[j];
        if (k == KIND_U) return R_.sgn[j] * uf[q];
        if (k == KIND_X) return R_.sgn[j] * xf[q];
        return R_.sgn[j] * uf[q] - tf[q];
    }

    // Fill the diagonal Hessian terms ``sum_j w_j G_j' G_j`` (tau eliminated).
    void barrier_weights(bool unit) {
        const long T = T_, n = n_, m = m_;
        fill(wx_, (T + 1) * n, 0.0);
        fill(wu_, T * m, 0.0);
        fill(a_, T * m, 0.0);
        fill(b_, T * m, 0.0);
        for (long j = 0; j < nc_; ++j) {
            const double w = unit ? 1.0 : z_[j] / s_[j];
            const i64 k = R_.kind[j], q = R_.idx[j];
            if (k == KIND_U) {
                wu_[q] += w;
            } else if (k == KIND_X) {
                wx_[q] += w;
            } else {
                a_[q] += w;
                b_[q] -= R_.sgn[j] * w;
            }
        }
        for (long k = 0; k < T * m; ++k) {
            if (epi_[k])
                wu_[k] += a_[k] - b_[k] * b_[k] / a_[k];
            else
                a_[k] = 1.0;
        }
    }

    // Response to the energy row's rank-one term; returns the Sherman-Morrison denominator.
    double energy_direction(double wE) {
        const long T = T_, m = m_;
        for (long k = 0; k < T * m; ++k)
            qu_[k] = epi_[k] ? -b_[k] / a_[k] * wE : P_.esg[k] * wE;
        riccati_solve(d_, T, M_, {wu_, fixed_, zero_u_}, F_, {zero_qx_, qu_, zero_nT_, zero_n_},
                      {dx1_, du1_, dlam1_});
        double den = 1.0;
        for (long k = 0; k < T * m; ++k) {
            if (epi_[k])
                den += (b_[k] * du1_[k] + wE) / a_[k];
            else
                den -= P_.esg[k] * du1_[k];
        }
        return den;
    }

    // The energy row's left-hand side: ``sum |u|`` with ``tau`` for the entries of open sign.
    double energy_lhs() const {
        double acc = 0.0;
        for (long k = 0; k < T_ * m_; ++k) acc += epi_[k] ? tau_[k] : P_.esg[k] * u_[k];
        return acc;
    }

    // Solve one Newton system into (du, dx, dlam, dtau); returns ``sigma = a_E' dv``.
    //
    // ``rx``/``ru``/``rtau`` the dual residuals, ``rdyn`` the dynamics' right-hand side,
    // ``xstart`` the start, ``ufix`` the fixed entries' values, ``rpE`` / ``rcE`` the energy
    // row's primal residual and complementarity target.
    double newton_direction(const double* ufix, const double* rdyn, const double* xstart,
                            double rpE, double rcE, double* du, double* dx, double* dlam,
                            double* dtau) {
        const long T = T_, n = n_, m = m_;
        copy(qx_, rx_, (T + 1) * n);
        copy(qu_, ru_, T * m);
        copy(qtau_, rtau_, T * m);
        for (long j = 0; j < nc_; ++j) {
            const double beta = (z_[j] * rp_[j] - rc_[j]) / s_[j];
            const i64 k = R_.kind[j], q = R_.idx[j];
            if (k == KIND_U) {
                qu_[q] += R_.sgn[j] * beta;
            } else if (k == KIND_X) {
                qx_[q] += R_.sgn[j] * beta;
            } else {
                qu_[q] += R_.sgn[j] * beta;
                qtau_[q] -= beta;
            }
        }
        const double sE = ev_[0], zE = ev_[1], wE = ev_[2];
        if (has_E_) {
            const double betaE = (zE * rpE - rcE) / sE;
            for (long k = 0; k < T * m; ++k) {
                if (epi_[k])
                    qtau_[k] += betaE;
                else
                    qu_[k] += P_.esg[k] * betaE;
            }
        }
        for (long k = 0; k < T * m; ++k)
            if (epi_[k]) qu_[k] -= b_[k] / a_[k] * qtau_[k];
        riccati_solve(d_, T, M_, {wu_, fixed_, ufix}, F_, {qx_, qu_, rdyn, xstart}, {dx, du, dlam});
        double sigma = 0.0;
        if (has_E_) {
            double num = 0.0;
            for (long k = 0; k < T * m; ++k) {
                if (epi_[k])
                    num += (-qtau_[k] - b_[k] * du[k]) / a_[k];
                else
                    num += P_.esg[k] * du[k];
            }
            sigma = num / ev_[3];
            axpy(du, sigma, du1_, T * m);
            for (long k = 0; k < (T + 1) * n; ++k) {
                dx[k] += sigma * dx1_[k];
                dlam[k] += sigma * dlam1_[k];
            }
            for (long k = 0; k < T * m; ++k)
                dtau[k] = epi_[k] ? (-qtau_[k] - b_[k] * du[k] - wE * sigma) / a_[k] : 0.0;
        }
        return sigma;
    }

    // The LQ with unit weights on every row (CVXOPT style), then a perfectly centred start.
    //
    // ``s_j = max(slack_j, theta)``, ``z_j = mu0 / s_j``. False if the factorisation fails.
    bool start() {
        const long T = T_, n = n_, m = m_, nc = nc_;
        barrier_weights(true);
        if (!riccati_factor(d_, T, M_, wx_, wu_, fixed_, F_)) return false;
        if (has_E_) ev_[3] = energy_direction(ev_[2]);
        for (long j = 0; j < nc; ++j) rp_[j] = -P_.h[j];
        const double rpE = has_E_ ? -P_.E : 0.0;
        newton_direction(ufix_, c_, x0_, rpE, 0.0, u_, x_, lam_, tau_);
        double xs0 = 1.0;
        for (long j = 0; j < nc; ++j) xs0 = std::max(xs0, std::abs(P_.h[j]));
        double gs0 = 1.0;
        for (long t = 0; t < T; ++t)
            for (long i = 0; i < m; ++i) {
                xs0 = std::max(xs0, std::abs(u_[t * m + i]));
                double acc = 0.0;
                for (long j = 0; j < m; ++j) acc += M_.R2[i * m + j] * u_[t * m + j];
                gs0 = std::max(gs0, std::abs(acc));
            }
        for (long t = 1; t <= T; ++t)
            for (long i = 0; i < n; ++i) {
                xs0 = std::max(xs0, std::abs(x_[t * n + i]));
                double acc = 0.0;
                for (long j = 0; j < n; ++j) acc += M_.Q2[i * n + j] * x_[t * n + j];
                gs0 = std::max(gs0, std::abs(acc));
            }
        const double theta = S_.opts[1] * xs0;
        const double mu0 = S_.opts[0] * gs0 * xs0;
        for (long j = 0; j < nc; ++j) {
            s_[j] = std::max(P_.h[j] - gather(j, u_, x_, tau_), theta);
            z_[j] = mu0 / s_[j];
        }
        if (has_E_) {
            ev_[0] = std::max(P_.E - energy_lhs(), theta);
            ev_[1] = mu0 / ev_[0];
        }
        fill(lam_, (T + 1) * n, 0.0);
        return true;
    }

    // Fill the dual, dynamics and primal residuals; return the mean complementarity.
    double residuals() {
        const long T = T_, n = n_, m = m_;
        const double zE = ev_[1], sE = ev_[0];
        for (long t = 0; t < T; ++t) {
            for (long i = 0; i < m; ++i) {
                double acc = 0.0;
                for (long j = 0; j < m; ++j) acc += M_.R2[i * m + j] * u_[t * m + j];
                for (long j = 0; j < n; ++j) acc += M_.B[j * m + i] * lam_[(t + 1) * n + j];
                if (has_E_) {
                    if (epi_[t * m + i]) {
                        rtau_[t * m + i] = zE;
                    } else {
                        acc += P_.esg[t * m + i] * zE;
                        rtau_[t * m + i] = 0.0;
                    }
                }
                ru_[t * m + i] = acc;
            }
            for (long i = 0; i < n; ++i) {
                double acc = c_[t * n + i] - x_[(t + 1) * n + i];
                for (long j = 0; j < n; ++j) acc += M_.A[i * n + j] * x_[t * n + j];
                for (long j = 0; j < m; ++j) acc += M_.B[i * m + j] * u_[t * m + j];
                rdyn_[t * n + i] = acc;
            }
        }
        for (long t = 1; t <= T; ++t)
            for (long i = 0; i < n; ++i) {
                double acc = -lam_[t * n + i];
                for (long j = 0; j < n; ++j) {
                    acc += M_.Q2[i * n + j] * x_[t * n + j];
                    if (t < T) acc += M_.A[j * n + i] * lam_[(t + 1) * n + j];
                }
                rx_[t * n + i] = acc;
            }
        double mu = 0.0;
        for (long j = 0; j < nc_; ++j) {
            const i64 k = R_.kind[j], q = R_.idx[j];
            if (k == KIND_U) {
                ru_[q] += R_.sgn[j] * z_[j];
            } else if (k == KIND_X) {
                rx_[q] += R_.sgn[j] * z_[j];
            } else {
                ru_[q] += R_.sgn[j] * z_[j];
                rtau_[q] -= z_[j];
            }
            rp_[j] = gather(j, u_, x_, tau_) - P_.h[j] + s_[j];
            mu += s_[j] * z_[j];
        }
        long cnt = nc_;
        if (has_E_) {
            mu += sE * zE;
            cnt += 1;
        }
        return mu / double(cnt);
    }

    // Residuals of the iterate relative to the scales; returns ``mu``.
    double measure(double xs_data, double& pres, double& dres, double& gap, double& xs,
                   double& gs, double& rpE) {
        const long T = T_, n = n_, m = m_;
        const double mu = residuals();
        rpE = has_E_ ? energy_lhs() - P_.E + ev_[0] : 0.0;
        gs = has_E_ ? std::max(1.0, ev_[1]) : 1.0;
        xs = xs_data;
        pres = std::abs(rpE);
        dres = 0.0;
        for (long t = 0; t < T; ++t) {
            for (long i = 0; i < m; ++i) {
                const long k = t * m + i;
                xs = std::max(xs, std::abs(u_[k]));
                dres = std::max(dres, std::abs(rtau_[k]));
                if (!fixed_[k]) dres = std::max(dres, std::abs(ru_[k]));
            }
            for (long i = 0; i < n; ++i) pres = std::max(pres, std::abs(rdyn_[t * n + i]));
        }
        for (long t = 1; t <= T; ++t)
            for (long i = 0; i < n; ++i) {
                const long k = t * n + i;
                xs = std::max(xs, std::abs(x_[k]));
                gs = std::max(gs, std::abs(lam_[k]));
                dres = std::max(dres, std::abs(rx_[k]));
            }
        for (long j = 0; j < nc_; ++j) {
            gs = std::max(gs, z_[j]);
            pres = std::max(pres, std::abs(rp_[j]));
        }
        double Jv, v;
        objective_violation(d_, T, M_, L_, u_, x_, Jv, v);
        const long ncT = nc_ + (has_E_ ? 1 : 0);
        gap = mu * double(ncT) / std::max(1.0, std::abs(Jv));
        pres /= xs;
        dres /= gs;
        return mu;
    }

    // One Newton direction for the complementarity target in ``rc`` / ``rcE``: ``(dsE, dzE)``.
    void direction(double rpE, double rcE, double* ds, double* dz, double& dsE, double& dzE) {
        const double sigma = newton_direction(zero_u_, rdyn_, zero_n_, rpE, rcE, du_, dx_, dlam_,
                                              dtau_);
        for (long j = 0; j < nc_; ++j) {
            ds[j] = -rp_[j] - gather(j, du_, dx_, dtau_);
            dz[j] = (-rc_[j] - z_[j] * ds[j]) / s_[j];
        }
        dsE = -rpE - sigma;
        dzE = (-rcE - ev_[1] * dsE) / ev_[0];
    }

    // The largest step in (0, 1] keeping every slack and multiplier nonnegative.
    double step_length(const double* ds, const double* dz, double dsE, double dzE) const {
        double alpha = 1.0;
        for (long j = 0; j < nc_; ++j) {
            if (ds[j] < 0.0) alpha = std::min(alpha, -s_[j] / ds[j]);
            if (dz[j] < 0.0) alpha = std::min(alpha, -z_[j] / dz[j]);
        }
        if (has_E_) {
            if (dsE < 0.0) alpha = std::min(alpha, -ev_[0] / dsE);
            if (dzE < 0.0) alpha = std::min(alpha, -ev_[1] / dzE);
        }
        return alpha;
    }

    // Factor the Newton matrix, take a predictor-corrector step; false if the factor fails.
    bool newton_step(double mu, double rpE, long k) {
        const long T = T_, n = n_, m = m_, nc = nc_;
        barrier_weights(false);
        if (has_E_) ev_[2] = ev_[1] / ev_[0];
        if (!riccati_factor(d_, T, M_, wx_, wu_, fixed_, F_)) {
            if (k < S_.trace_rows) {
                S_.trace[k * 6 + 3] = nc > 0 ? *std::min_element(s_, s_ + nc) : INF;
                S_.trace[k * 6 + 4] = nc > 0 ? *std::min_element(z_, z_ + nc) : INF;
                S_.trace[k * 6 + 5] = -7.0;
            }
            return false;
        }
        if (has_E_) ev_[3] = energy_direction(ev_[2]);
        const double sE = ev_[0], zE = ev_[1];
        for (long j = 0; j < nc; ++j) rc_[j] = s_[j] * z_[j];  // predictor
        double dsE_a, dzE_a;
        direction(rpE, sE * zE, ds_a_, dz_a_, dsE_a, dzE_a);
        double alpha = step_length(ds_a_, dz_a_, dsE_a, dzE_a);
        double mu_aff = 0.0;
        for (long j = 0; j < nc; ++j) mu_aff += (s_[j] + alpha * ds_a_[j]) * (z_[j] + alpha * dz_a_[j]);
        if (has_E_) mu_aff += (sE + alpha * dsE_a) * (zE + alpha * dzE_a);
        mu_aff /= double(nc + (has_E_ ? 1 : 0));
        const double cent = std::min(1.0, mu > 0.0 ? std::pow(mu_aff / mu, 3) : 0.0);
        for (long j = 0; j < nc; ++j) rc_[j] = s_[j] * z_[j] + ds_a_[j] * dz_a_[j] - cent * mu;
        const double rcE = sE * zE + dsE_a * dzE_a - cent * mu;
        double dsE, dzE;
        direction(rpE, rcE, ds_, dz_, dsE, dzE);
        alpha = std::min(1.0, S_.opts[2] * step_length(ds_, dz_, dsE, dzE));
        if (k < S_.trace_rows) {
            S_.trace[k * 6 + 3] = alpha;
            S_.trace[k * 6 + 4] = cent;
        }
        axpy(u_, alpha, du_, T * m);
        axpy(tau_, alpha, dtau_, T * m);
        axpy(x_, alpha, dx_, (T + 1) * n);
        axpy(lam_, alpha, dlam_, (T + 1) * n);
        axpy(s_, alpha, ds_, nc);
        axpy(z_, alpha, dz_, nc);
        if (has_E_) {
            ev_[0] += alpha * dsE;
            ev_[1] += alpha * dzE;
        }
        return true;
    }

    // The code ending the interior point method at iteration ``k``, or -1 to go on.
    int stop_code(long k, double pres, double dres, double gap, const double* phist) const {
        if (pres < S_.tol && dres < S_.tol && gap < S_.tol) return CODE_OPTIMAL;
        if (k == S_.max_iter) return CODE_INACCURATE;
        if (k >= 10 && pres > 1e-6 && pres > 0.9 * phist[k - 5])
            return CODE_FAILED;  // the primal residual stalls: most likely infeasible
        return -1;
    }

    // The multipliers of an unpolished iterate, into ``out``.
    void iterate_multipliers(Point& out) {
        const long T = T_, n = n_, m = m_;
        zero_multipliers(T, n, m, out);
        for (long j = 0; j < nc_; ++j) {
            const i64 k = R_.kind[j], q = R_.idx[j];
            if (k == KIND_U)
                (R_.sgn[j] > 0 ? out.zuu : out.zul)[q] = z_[j];
            else if (k == KIND_X)
                (R_.sgn[j] > 0 ? out.zxu : out.zxl)[q] = z_[j];
            else
                out.g[q] += R_.sgn[j] * z_[j];
        }
        const double nuE = has_E_ ? ev_[1] : 0.0;
        if (has_E_ && nuE > 0.0)
            for (long k = 0; k < T * m; ++k) out.g[k] = epi_[k] ? out.g[k] / nuE : P_.esg[k];
        out.nuE = nuE;
        Point cur = out;
        cur.u = u_;
        cur.lam = lam_;
        fixed_multipliers(d_, T, M_, fixed_, cur);
    }

    D d_;
    const Problem& P_;
    long T_, n_, m_, nc_;
    const double *c_, *x0_;
    IPMSettings S_;
    Model M_;
    Limits L_;
    Rows R_;
    bool has_E_;
    std::uint8_t *fixed_, *epi_;
    double* ufix_;
    Factor F_;
    double ev_[4] = {1.0, 1.0, 1.0, 1.0};  // sE, zE, wE, sigma_den
    double *u_, *x_, *tau_, *lam_, *s_, *z_;
    double *ru_, *rtau_, *rx_, *rdyn_, *rp_, *rc_;
    double *du_, *dx_, *dlam_, *dtau_, *du1_, *dx1_, *dlam1_;
    double *qx_, *qu_, *qtau_, *wx_, *wu_, *a_, *b_;
    double *ds_, *dz_, *ds_a_, *dz_a_;
    double *zero_nT_, *zero_qx_, *zero_u_, *zero_n_;
};

// ``c_t = C S_t`` (T, n) into ``c``; false if ``x0`` or ``S`` is not finite.
inline bool forcing_term(const Problem& P, const double* x0, const double* S, double* c) {
    for (int i = 0; i < P.n; ++i)
        if (!std::isfinite(x0[i])) return false;
    for (long t = 0; t < P.T; ++t)
        for (int i = 0; i < P.n; ++i) {
            double acc = 0.0;
            for (int j = 0; j < P.p; ++j) {
                const double v = S[t * P.p + j];
                if (!std::isfinite(v)) return false;
                acc += P.C[i * P.p + j] * v;
            }
            c[t * P.n + i] = acc;
        }
    return true;
}

// Solve the MPC QP by the interior point method into ``out`` (the caller's arrays).
template <class D>
Outcome solve_mpc(D d, const Problem& P, const double* x0, const double* S, const IPMSettings& st,
                  Point& out) {
    ArenaScope scope;
    double* c = scratch(long(P.T) * P.n);
    if (!forcing_term(P, x0, S, c)) return IPM<D>::fail_into(P.T, P.n, P.m, x0, out, CODE_BAD_INPUT);
    IPM<D> ipm(d, P, c, x0, st);
    return ipm.solve(out);
}

}  // namespace bae

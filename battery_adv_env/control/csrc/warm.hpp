// The warm-started solve across calls, and the batch loops.
//
// A controller re-plans on nearby problems, whose active sets differ in a few entries at most.
// `warm_solve` starts the active-set rounds from the active set of the previous plan
// (`record_active_set`) and accepts the result only if the KKT test does (residual <=
// `KKT_OPTIMAL`): it is then the same unique optimum as a cold solve.
//
// State (Python-owned arrays, see `battery_adv_env.control.qp.packed`): ``state_i = [ucode (T m),
// xact (nc)]``, ``state_f = [gsign (T m), energy row binds, tol_p, tol_d, recorded cold]``, the cache ``[the
// factor slots (`Slots`), ufix, zx, zu]``; result buffer ``[u, g, zul, zuu (T m each), x, lam,
// zxl, zxu ((T + 1) n each; row 0 of the last three unused)]``.
#pragma once

#include <algorithm>

#include "ipm.hpp"

namespace bae {

// A result buffer's parts.
inline Point buffer_point(double* buf, long T, long n, long m) {
    const long k = T * m, s = (T + 1) * n;
    return {buf, buf + 4 * k, buf + 4 * k + s, buf + 2 * k, buf + 3 * k,
            buf + 4 * k + 2 * s, buf + 4 * k + 3 * s, buf + k, 0.0};
}

// Whether ``max|x0| + gain max|S| <= limit`` with both below 1e100.
inline bool screened(const Problem& P, const double* x0, const double* S) {
    double sx = 0.0, ss = 0.0;
    for (int i = 0; i < P.n; ++i) sx = std::max(sx, std::abs(x0[i]));
    for (long k = 0; k < long(P.T) * P.p; ++k) ss = std::max(ss, std::abs(S[k]));
    return sx < 1e100 && ss < 1e100 && sx + P.gain * ss <= P.limit;
}

// Write the active set of a solution into ``(state_i, state_f)``.
//
// Entries at a bound with a positive multiplier are at that bound, zero entries of a binding
// energy row (of open sign) are held at zero, state rows with a positive multiplier hold; the
// sign tolerances are 1e-9 times the solution's primal and dual scales.
inline void record_active_set(const Problem& P, const Point& pt, i64* state_i, double* state_f) {
    const long T = P.T, n = P.n, m = P.m;
    const double E = P.E;
    double xs = std::isfinite(E) ? std::max(1.0, E) : 1.0;
    double gs = std::max(1.0, std::abs(pt.nuE));
    for (long k = 0; k < T * m; ++k) {
        xs = std::max(xs, std::abs(pt.u[k]));
        gs = std::max(gs, std::max(std::abs(pt.zul[k]), std::abs(pt.zuu[k])));
    }
    for (long k = n; k < (T + 1) * n; ++k) {
        xs = std::max(xs, std::abs(pt.x[k]));
        gs = std::max(gs, std::max(std::max(std::abs(pt.lam[k]), std::abs(pt.zxl[k])),
                                   std::abs(pt.zxu[k])));
    }
    const bool e_act = std::isfinite(E) && pt.nuE > 0.0;
    const double tol = 1e-9 * xs;
    for (long k = 0; k < T * m; ++k) {
        const double ui = pt.u[k];
        i64 cd = 0;
        if (P.fixed[k])
            cd = 4;
        else if (pt.zul[k] > 0.0 && std::abs(ui - P.ulo[k]) <= tol)
            cd = 1;
        else if (pt.zuu[k] > 0.0 && std::abs(ui - P.uhi[k]) <= tol)
            cd = 2;
        else if (e_act && P.esg[k] == 0.0 && std::abs(ui) <= tol)
            cd = 3;
        state_i[k] = cd;
        const double gsign = P.esg[k] != 0.0 ? P.esg[k] : (ui >= 0.0 ? 1.0 : -1.0);
        state_f[k] = cd == 0 ? gsign : 0.0;
    }
    for (long j = 0; j < P.nc; ++j) {
        const i64 q = P.idx[j];
        const bool act = P.kind[j] == KIND_X && (P.sgn[j] > 0 ? pt.zxu[q] : pt.zxl[q]) > 0.0;
        state_i[T * m + j] = act ? 1 : 0;
    }
    state_f[T * m] = e_act ? 1.0 : 0.0;
    state_f[T * m + 1] = tol;
    state_f[T * m + 2] = 1e-9 * gs;
    state_f[T * m + 3] = 1.0;  // recorded from a cold solve
}

struct WarmOutcome {
    int code;
    long rounds;
    double nuE, kkt, J, violation;
};

// Solve from the stored active set (updated in place); fill ``buf``.
//
// ``code`` is `CODE_OPTIMAL` only if the KKT test accepts the point; `CODE_BAD_INPUT` if ``x0``
// or ``S`` is not finite or fails the overflow screen.
//
// ``shared`` (may be null): the Schur rounds' responses to use instead of the cache's own (a
// batch thread's `thread_view` of its controller's prepared cache).
template <class D>
WarmOutcome warm_solve(D d, const Problem& P, const double* x0, const double* S, i64* state_i,
                       double* state_f, double* cache, long cache_len, long max_rounds,
                       double* buf, const SchurCache* shared = nullptr) {
    const long T = P.T, n = P.n, m = P.m, nc = P.nc;
    ArenaScope scope;
    double* c = scratch(T * n);
    if (!forcing_term(P, x0, S, c) || !screened(P, x0, S)) return {CODE_BAD_INPUT, 0, 0.0, INF, INF, INF};
    const Model M{P.A, P.B, P.C, P.Q2, P.R2};
    const Limits L{P.ulo, P.uhi, P.xlo, P.xhi, P.E};
    const Rows R{P.kind, P.idx, P.sgn, P.h, P.nc};
    const bool has_E = P.has_E();
    std::uint8_t* epi = bytes(T * m);
    for (long k = 0; k < T * m; ++k) epi[k] = has_E && P.esg[k] == 0.0 && P.fixed[k] == 0;
    ActiveSet as{state_i, state_f, state_f[T * m] != 0.0};
    std::uint8_t* xact = bytes(nc);
    for (long j = 0; j < nc; ++j) xact[j] = state_i[T * m + j] != 0;
    Slots slots = Slots::on(cache, T, n, m);
    SchurCache sc = shared != nullptr
                        ? *shared
                        : SchurCache::on(cache + 1 + slots.K * (slots.width + slots.slot), T, n, m);
    SchurCall call;
    std::uint8_t* perm = bytes(T * m);
    bool has_x = false;
    for (long k = 0; k < T * m; ++k) perm[k] = P.fixed[k] != 0;
    for (long j = 0; j < nc; ++j) has_x = has_x || P.kind[j] == KIND_X;
    SchurUse schur;
    if (sc.usable() && !has_x) schur = {&sc, &call, perm};
    double* extra = cache + cache_len - 2 * T * m - (T + 1) * n;
    PolishWork w;
    w.pt = buffer_point(buf, T, n, m);
    w.ufix = extra;
    w.zx = extra + T * m;
    w.zu = extra + T * m + (T + 1) * n;
    w.fixed = bytes(T * m);
    // stationarity tolerance inf: the full KKT test below decides acceptance
    const RoundSettings st{state_f[T * m + 1], state_f[T * m + 2], max_rounds, INF};
    Point out{};
    // an active set recorded from a cold solve gets its first round factored (or found kept):
    // a warm plan of the problem the cold one solved is then bitwise the cold plan
    schur.first = state_f[T * m + 3] == 0.0;
    RoundResult rr =
        active_set_rounds(d, T, M, c, x0, L, R, epi, as, xact, st, slots, w, out, schur);
    state_f[T * m] = as.e_act ? 1.0 : 0.0;
    state_f[T * m + 3] = 0.0;
    for (long j = 0; j < nc; ++j) state_i[T * m + j] = xact[j] ? 1 : 0;
    if (!rr.ok) return {CODE_FAILED, rr.rounds, out.nuE, INF, INF, INF};
    Point& b = w.pt;
    if (out.u != b.u) {  // the last round ran on arena arrays (active state rows): copy its point
        copy(b.u, out.u, T * m);
        copy(b.g, out.g, T * m);
        copy(b.zul, out.zul, T * m);
        copy(b.zuu, out.zuu, T * m);
        copy(b.lam, out.lam, (T + 1) * n);
        copy(b.zxl, out.zxl, (T + 1) * n);
        copy(b.zxu, out.zxu, (T + 1) * n);
    }
    b.nuE = out.nuE;
    Certificate cert = certificate(d, T, M, c, x0, L, b);
    const int code = cert.kkt <= KKT_OPTIMAL ? CODE_OPTIMAL : CODE_INACCURATE;
    return {code, rr.rounds, out.nuE, cert.kkt, cert.J, cert.violation};
}

// The factorisations a controller of these sizes keeps (as `qp.slot_count`).
inline long slot_count(long T, long n, long m) {
    return std::max(1L, std::min(4L, (1L << 18) / Slots::slot_size(T, n, m)));
}

// Length of a warm start's cache array (as `qp.new_state`).
inline long cache_length(long T, long n, long m) {
    const long K = slot_count(T, n, m);
    return 1 + K * (2 + 2 * T * m + Slots::slot_size(T, n, m)) + SchurCache::size(T, n, m) +
           2 * T * m + (T + 1) * n;
}

// Solve N problems of one controller in turn, each warm-started from the last optimal one.
//
// The batch's own warm state (a copy of the controller's, local to this call and thread)
// starts from the controller's last active set when ``start`` (else the first problem, and any
// the warm start misses, is solved cold by the interior point method, and an optimal result's
// active set is recorded for the next); the Schur rounds read the controller's prepared
// responses (``shared``, may be null). ``warm_rounds = 0`` solves every problem cold. Row ``i``
// of ``out_i`` gets ``(code, iterations or rounds, polished)``, of ``out_f`` ``(nuE, kkt, J,
// violation)``, of ``bufs`` the result buffer.
template <class D>
void solve_batch(D d, const Problem& P, long N, const double* X0, const double* S, i64* out_i,
                 double* out_f, double* bufs, const IPMSettings& st, long warm_rounds,
                 const i64* start_i, const double* start_f, const SchurCache* shared) {
    const long T = P.T, n = P.n, m = P.m, size = 4 * T * m + 4 * (T + 1) * n;
    // the thread's scratch (kept across calls: no page faults, no unmapping under the other
    // threads); with shared responses the cache needs no Schur part of its own
    ArenaScope scope;
    const long ni = T * m + P.nc, nf = T * m + 4;
    i64* state_i = ints(ni);
    double* state_f = zeros(nf);
    const long len = cache_length(T, n, m) - (shared != nullptr ? SchurCache::size(T, n, m) : 0);
    double* cache = zeros(warm_rounds > 0 ? len : 1);
    cache[0] = double(slot_count(T, n, m));
    SchurCache view;
    if (shared != nullptr) view = thread_view(*shared, zeros(thread_part(T, n, m)));
    bool valid = false;
    if (start_i != nullptr && warm_rounds > 0) {
        std::copy(start_i, start_i + ni, state_i);
        std::copy(start_f, start_f + nf, state_f);
        valid = true;
    }
    for (long i = 0; i < N; ++i) {
        const double* x0 = X0 + i * n;
        const double* Si = S + i * T * P.p;
        double* buf = bufs + i * size;
        i64* oi = out_i + 3 * i;
        double* of = out_f + 4 * i;
        if (valid) {
            WarmOutcome w = warm_solve(d, P, x0, Si, state_i, state_f, cache, len, warm_rounds,
                                       buf, shared != nullptr ? &view : nullptr);
            if (w.code == CODE_OPTIMAL) {
                oi[0] = w.code, oi[1] = w.rounds, oi[2] = 1;
                of[0] = w.nuE, of[1] = w.kkt, of[2] = w.J, of[3] = w.violation;
                continue;
            }
            valid = w.code == CODE_BAD_INPUT;  // refused before the rounds: the state is kept
        }
        Point out = buffer_point(buf, T, n, m);
        Outcome o = solve_mpc(d, P, x0, Si, st, out);
        oi[0] = o.code, oi[1] = o.iters, oi[2] = o.polished ? 1 : 0;
        of[0] = out.nuE, of[1] = o.kkt, of[2] = o.J, of[3] = o.violation;
        if (o.code == CODE_OPTIMAL && warm_rounds > 0) {
            record_active_set(P, out, state_i, state_f);
            valid = true;
        }
    }
}

// Warm-started batch solves for box-constrained MPC (no state bounds, no energy budget).
//
// Problem ``k`` starts from the active set ``ucodes[k]`` (updated in place to the last one
// tried); exact sign tests, at most ``rounds + 1`` rounds, and the KKT residual (at most
// ``tol``) decides: ``ok[k]`` and ``U[k]`` are set.
template <class D>
void warm_solve_batch(D d, const Problem& P, long N, const double* X0, const double* S,
                      i64* ucodes, double tol, long rounds, double* U, std::uint8_t* ok,
                      const SchurCache* shared) {
    const long T = P.T, n = P.n, m = P.m, p = P.p;
    const Model M{P.A, P.B, P.C, P.Q2, P.R2};
    const Limits L{P.ulo, P.uhi, P.xlo, P.xhi, INF};
    const Rows R{nullptr, nullptr, nullptr, nullptr, 0};
    ArenaScope scope;
    double* gsign = zeros(T * m);
    std::uint8_t* epi = bytes(T * m);
    std::uint8_t* perm = bytes(T * m);
    for (long k = 0; k < T * m; ++k) perm[k] = P.fixed[k] != 0;
    double* c = scratch(T * n);
    double* x = scratch((T + 1) * n);
    // with the controller's prepared responses, a round with few inputs at a bound solves on
    // the base factorisation (the Schur rounds) instead of factoring its active set
    SchurCache view;
    if (shared != nullptr) view = thread_view(*shared, zeros(thread_part(T, n, m)));
    for (long k = 0; k < N; ++k) {
        ArenaScope each;
        for (long t = 0; t < T; ++t)
            for (long i = 0; i < n; ++i) {
                double acc = 0.0;
                for (long j = 0; j < p; ++j) acc += P.C[i * p + j] * S[(k * T + t) * p + j];
                c[t * n + i] = acc;
            }
        ActiveSet as{ucodes + k * T * m, gsign, false};
        const RoundSettings st{0.0, 0.0, rounds + 1, INF};
        PolishWork w{};
        SchurCall call;
        SchurUse schur;
        if (shared != nullptr) {
            w = polish_scratch(T, n, m);
            schur = {&view, &call, perm, true};
        }
        Point out{};
        RoundResult rr = active_set_rounds(d, T, M, c, X0 + k * n, L, R, epi, as, nullptr, st,
                                           Slots{}, w, out, schur);
        ok[k] = 0;
        if (rr.ok) {
            Point chk = out;
            chk.x = x;
            chk.nuE = 0.0;
            if (certificate(d, T, M, c, X0 + k * n, L, chk).kkt <= tol) {
                ok[k] = 1;
                copy(U + k * T * m, out.u, T * m);
            }
        }
    }
}

}  // namespace bae

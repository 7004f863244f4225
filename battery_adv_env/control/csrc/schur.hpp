// Active-set rounds on one factorisation: the bounds that hold as equality rows of a Schur
// complement, with the responses to each kept across calls.
//
// A warm start meets a new active set in most rounds, and factoring the Riccati recursion for
// each costs a sequential pass whose every stage waits on the next one. When few inputs sit at a
// bound, there is a cheaper way to the same point: factor once the problem with only the
// permanently fixed inputs fixed (the base), and impose each input at a bound, or held at zero,
// as an equality row ``u_k = v_k``. The solution is then
//
//     u = u0 + sum_r nu_r V_r,   lam = lam0 + sum_r nu_r L_r,   (D V) nu = d - D u0,
//
// with ``u0`` the base plan on this forecast (one back-substitution per call), ``V_r`` the base's
// response to a unit linear cost on row r, and ``D`` the rows (a unit vector per input row, the
// signs of the free entries for a binding energy budget). The response to input ``k`` is the
// same for every forecast and round, so it is computed once (one back-substitution) and kept;
// a round costs a small dense LDL' of the k x k Schur complement and k vector updates, which
// run at the speed of the memory instead of the latency of the recursion. `SCHUR_MAX_ROWS`
// bounds k (the dense solve grows as k^3), and so does ``(T m + 32) / 8``: rounds with more rows,
// or problems with state bounds, take the factorisation of their own active set
// (`active_set_rounds`). Both give the unique
// optimum of the same equality-constrained QP, and the caller's KKT test decides either way.
#pragma once

#include "polish.hpp"

namespace bae {

// At most this many equality rows (inputs at a bound plus the energy row) per Schur round.
constexpr long SCHUR_MAX_ROWS = 32;
// Responses are kept for problems with at most this many input entries (T m).
constexpr long SCHUR_MAX_INPUTS = 512;

// The kept base factorisation and responses, in a controller's cache array.
//
// Layout: ``[base factored, energy response valid, base Factor, have (T m), Vu (T m, T m),
// Vl (T m, (T + 1) n), Eg (T m), Eu (T m), El ((T + 1) n)]``: whether each input's response is
// kept, the responses (u and costate parts, a row per input) and the energy row's response for
// the signs ``Eg`` (zero on entries that were not free).
struct SchurCache {
    double* head = nullptr;
    Factor base{};
    double *have = nullptr, *Vu = nullptr, *Vl = nullptr, *Eg = nullptr, *Eu = nullptr,
           *El = nullptr;
    long T = 0, n = 0, m = 0;

    static long size(long T, long n, long m) {
        const long k = T * m, s = (T + 1) * n;
        if (k > SCHUR_MAX_INPUTS) return 0;
        return 2 + long(Factor::size(T, n, m)) + k + k * k + k * s + 2 * k + s;
    }
    static SchurCache on(double* p, long T, long n, long m) {
        SchurCache c;
        if (size(T, n, m) == 0) return c;
        const long k = T * m, s = (T + 1) * n;
        c.T = T, c.n = n, c.m = m;
        c.head = p, p += 2;
        c.base = Factor::on(p, T, n, m), p += Factor::size(T, n, m);
        c.have = p, p += k;
        c.Vu = p, p += k * k;
        c.Vl = p, p += k * s;
        c.Eg = p, p += k;
        c.Eu = p, p += k;
        c.El = p;
        return c;
    }
    bool usable() const { return head != nullptr; }
};

// What one call keeps between its Schur rounds: the base plan on this forecast.
struct SchurCall {
    double *u0 = nullptr, *lam0 = nullptr;
    bool ready = false;
};

// The base factor's response to a linear cost ``qu`` (zero forecast, start and fixed values).
template <class D>
void base_response(D d, const Model& M, const SchurCache& sc, const std::uint8_t* perm,
                   const double* qu, double* u, double* lam) {
    const long T = sc.T, n = sc.n, m = sc.m;
    ArenaScope scope;
    double* zx = zeros((T + 1) * n);
    double* zu = zeros(T * m);
    double* ze = zeros(T * n);
    double* x = scratch((T + 1) * n);
    riccati_solve(d, T, M, {zu, perm, zu}, sc.base, {zx, qu, ze, zx}, {x, u, lam});
    for (long i = 0; i < n; ++i) lam[i] = 0.0;  // row 0 unused
}

// Make sure input ``k``'s response is kept.
template <class D>
void ensure_column(D d, const Model& M, const SchurCache& sc, const std::uint8_t* perm, long k) {
    if (sc.have[k] != 0.0) return;
    const long km = sc.T * sc.m, s = (sc.T + 1) * sc.n;
    ArenaScope scope;
    double* qu = zeros(km);
    qu[k] = 1.0;
    base_response(d, M, sc, perm, qu, sc.Vu + k * km, sc.Vl + k * s);
    sc.have[k] = 1.0;
}

// Factor the base and keep every input's response (O(T^2) once): afterwards the shared part of
// the cache (base, have, Vu, Vl) is only read, so threads may use it at once (`thread_view`).
template <class D>
bool schur_prepare(D d, const Model& M, const SchurCache& sc, const std::uint8_t* perm) {
    const long km = sc.T * sc.m;
    if (sc.head[0] == 0.0) {
        ArenaScope scope;
        if (!riccati_factor(d, sc.T, M, zeros((sc.T + 1) * sc.n), zeros(km), perm, sc.base))
            return false;
        sc.head[0] = 1.0;
    }
    for (long k = 0; k < km; ++k)
        if (!perm[k]) ensure_column(d, M, sc, perm, k);
    return true;
}

// Doubles of a thread's own part of a prepared cache (`thread_view`).
inline long thread_part(long T, long n, long m) { return 2 + 2 * T * m + (T + 1) * n; }

// A view of a prepared cache whose energy response (the part rounds write) is the thread's own
// ``local`` (`thread_part` doubles, zero on first use).
inline SchurCache thread_view(const SchurCache& shared, double* local) {
    SchurCache c = shared;
    const long k = shared.T * shared.m;
    c.head = local;
    c.head[0] = 1.0;
    c.Eg = local + 2;
    c.Eu = local + 2 + k;
    c.El = local + 2 + 2 * k;
    return c;
}

// Solve on the active set ``as`` by the Schur rounds into ``w.pt``.
//
// Returns 1 (solved), 0 (a singular Schur complement: the active set is degenerate) or -1
// (declined: more rows than `SCHUR_MAX_ROWS`; the caller factors instead).
template <class D>
int schur_polish(D d, long T, const Model& M, const double* c, const double* x0, const Limits& L,
                 const ActiveSet& as, const std::uint8_t* perm, const SchurCache& sc,
                 SchurCall& call, PolishWork& w) {
    const long n = sc.n, m = sc.m, km = T * m, s = (T + 1) * n;
    long coded = 0;
    for (long k = 0; k < km; ++k) coded += (as.ucode[k] != 0 && !perm[k]) ? 1 : 0;
    bool any_free = false;
    for (long k = 0; k < km && !any_free; ++k) any_free = as.ucode[k] == 0;
    const bool has_row_E = as.e_act && any_free;
    const long off = has_row_E ? 1 : 0;
    const long nrow = coded + off;
    // a round costs about 2 nrow vector updates of T m entries here and 20 sequential passes when
    // factoring; measured on the paper's system, the Schur rounds win below nrow ~ (T m + 32) / 8
    if (nrow > SCHUR_MAX_ROWS || 8 * nrow > km + 32) return -1;
    if (sc.head[0] == 0.0) {  // the base factorisation, once per controller
        ArenaScope scope;
        double* wx = zeros((T + 1) * n);
        double* wu = zeros(km);
        if (!riccati_factor(d, T, M, wx, wu, perm, sc.base)) return -1;
        sc.head[0] = 1.0;
    }
    if (!call.ready) {  // the base plan on this forecast, once per call (in the caller's scratch)
        double* x = scratch((T + 1) * n);
        double* zx = zeros((T + 1) * n);
        double* zu = zeros(km);
        call.u0 = scratch(km);
        call.lam0 = scratch(s);
        riccati_solve(d, T, M, {zu, perm, L.ulo}, sc.base, {zx, zu, c, x0}, {x, call.u0, call.lam0});
        for (long i = 0; i < n; ++i) call.lam0[i] = 0.0;
        call.ready = true;
    }
    Point& pt = w.pt;
    // the fixed values, the rows and their right-hand sides
    double dE = L.E;
    for (long k = 0; k < km; ++k) {
        const i64 cd = as.ucode[k];
        w.fixed[k] = cd != 0;
        w.ufix[k] = (cd == 1 || cd == 4) ? L.ulo[k] : (cd == 2 ? L.uhi[k] : 0.0);
        if (cd != 0) dE -= std::abs(w.ufix[k]);
    }
    ArenaScope scope;
    i64* rows = ints(nrow);
    {
        long r = off;
        for (long k = 0; k < km; ++k)
            if (as.ucode[k] != 0 && !perm[k]) {
                rows[r++] = k;
                ensure_column(d, M, sc, perm, k);
            }
    }
    if (has_row_E) {  // the energy row's response for the signs of the free entries
        if (sc.head[1] == 0.0) {
            for (long k = 0; k < km; ++k) sc.Eg[k] = as.ucode[k] == 0 ? as.gsign[k] : 0.0;
            base_response(d, M, sc, perm, sc.Eg, sc.Eu, sc.El);
            sc.head[1] = 1.0;
        } else {
            for (long k = 0; k < km; ++k) {
                const double g = as.ucode[k] == 0 ? as.gsign[k] : 0.0;
                if (g == sc.Eg[k]) continue;
                ensure_column(d, M, sc, perm, k);
                const double dg = g - sc.Eg[k];
                axpy(sc.Eu, dg, sc.Vu + k * km, km);
                axpy(sc.El, dg, sc.Vl + k * s, s);
                sc.Eg[k] = g;
            }
        }
    }
    auto Vu = [&](long r) { return r < off ? sc.Eu : sc.Vu + rows[r] * km; };
    auto Vl = [&](long r) { return r < off ? sc.El : sc.Vl + rows[r] * s; };
    double* Sc = scratch(nrow * nrow);  // D V, negated: positive definite
    double* nu = scratch(nrow);
    for (long r = 0; r < nrow; ++r) {
        if (r < off) {
            double acc = 0.0;
            for (long k = 0; k < km; ++k) acc += sc.Eg[k] * call.u0[k];
            nu[r] = acc - dE;
            for (long q = 0; q < nrow; ++q) {
                const double* v = Vu(q);
                double dot = 0.0;
                for (long k = 0; k < km; ++k) dot += sc.Eg[k] * v[k];
                Sc[r * nrow + q] = -dot;
            }
        } else {
            const long k = rows[r];
            nu[r] = call.u0[k] - w.ufix[k];
            for (long q = 0; q < nrow; ++q) Sc[r * nrow + q] = -Vu(q)[k];
        }
    }
    for (long r = 0; r < nrow; ++r)  // symmetrise (exact symmetry holds in exact arithmetic)
        for (long q = 0; q < r; ++q) {
            const double avg = 0.5 * (Sc[r * nrow + q] + Sc[q * nrow + r]);
            Sc[r * nrow + q] = avg;
            Sc[q * nrow + r] = avg;
        }
    if (nrow > 0) {
        if (!ldl(Sc, int(nrow), int(nrow))) return 0;
        ldl_solve(Sc, nu, int(nrow), int(nrow));
    }
    copy(pt.u, call.u0, km);
    copy(pt.lam, call.lam0, s);
    for (long r = 0; r < nrow; ++r) {
        axpy(pt.u, nu[r], Vu(r), km);
        axpy(pt.lam, nu[r], Vl(r), s);
    }
    for (long r = off; r < nrow; ++r) pt.u[rows[r]] = w.ufix[rows[r]];  // exactly at the bound
    fill(pt.zul, km, 0.0);
    fill(pt.zuu, km, 0.0);
    fill(pt.zxl, s, 0.0);
    fill(pt.zxu, s, 0.0);
    pt.nuE = has_row_E ? nu[0] : 0.0;
    box_multipliers(d, T, M, L, as, w.ufix, has_row_E, pt);
    return 1;
}

}  // namespace bae

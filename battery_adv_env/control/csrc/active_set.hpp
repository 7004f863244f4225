// Primal-dual active-set rounds, the factorisations they keep, and the guess from an iterate.
//
// `active_set_rounds` solves the equality-constrained QP on an active set exactly (`polish_on`)
// and corrects it: a free entry that leaves the box (or changes sign in a binding energy row)
// gets fixed, a fixed entry with a wrong-signed multiplier is freed, and the same for state rows
// and the energy row, until nothing changes. A point is returned only if the caller's test
// accepts it, so a warm plan is the same unique optimum as a cold one.
//
// The factor cache: a controller re-planning on nearby problems moves between a handful of
// active sets, so the rounds keep the factorisations of the last few they met, keyed by which
// inputs are fixed, the energy row's sign pattern on the free ones and whether that row binds.
// Layout of a cache array: ``[K, keys (K rows of 2 + 2 T m), K slots]``; a key row is
// ``[stamp (0: empty), energy row binds, fixed (T m), sign (T m)]``; a slot is a `Factor`
// followed by the responses ``U`` (T m), ``X`` and ``L`` ((T + 1) n) of the energy row.
#pragma once

#include "schur.hpp"

namespace bae {

// The inequality rows ``sgn_j v[idx_j] - h_j <= 0`` of the interior point method.
struct Rows {
    const i64 *kind, *idx;
    const double *sgn, *h;
    long count;
};

struct Slots {
    double* keys = nullptr;  // (K, 2 + 2 T m)
    double* data = nullptr;  // K slots of `slot_size` doubles
    long K = 0, width = 0, slot = 0;
    static long slot_size(long T, long n, long m) {
        return long(Factor::size(T, n, m)) + T * m + 2 * (T + 1) * n;
    }
    static Slots on(double* cache, long T, long n, long m) {
        Slots s;
        s.K = long(cache[0]);
        s.width = 2 + 2 * T * m;
        s.slot = slot_size(T, n, m);
        s.keys = cache + 1;
        s.data = cache + 1 + s.K * s.width;
        return s;
    }
    double* key(long s) const { return keys + s * width; }
    Factor factor(long s, long T, long n, long m) const {
        return Factor::on(data + s * slot, T, n, m);
    }
    Coupling coupling(long s, long T, long n, long m) const {
        double* p = data + s * slot + Factor::size(T, n, m);
        return {p, p + T * m, p + T * m + (T + 1) * n};
    }
    double next_stamp() const {
        double top = 0.0;
        for (long s = 0; s < K; ++s) top = std::max(top, keys[s * width]);
        return top + 1.0;
    }
    bool matches(long s, long T, long m, const ActiveSet& as) const {
        const double* row = key(s);
        if (row[0] == 0.0 || (row[1] != 0.0) != as.e_act) return false;
        const long k = T * m;
        for (long j = 0; j < k; ++j) {
            const bool free = as.ucode[j] == 0;
            if ((row[2 + j] == 0.0) != free || (as.e_act && free && row[2 + k + j] != as.gsign[j]))
                return false;
        }
        return true;
    }
    // The slot holding this active set's factorisation (most recently used first), or -1.
    long find(long T, long m, const ActiveSet& as) const {
        double last = INF;
        for (long it = 0; it < K; ++it) {  // kept slots by decreasing stamp (empty ones have 0)
            long s = -1;
            double top = 0.0;
            for (long q = 0; q < K; ++q)
                if (top < keys[q * width] && keys[q * width] < last) s = q, top = keys[q * width];
            if (s < 0) break;
            if (matches(s, T, m, as)) {
                keys[s * width] = next_stamp();
                return s;
            }
            last = top;
        }
        return -1;
    }
    // An empty slot, else the least recently used one; its key is cleared.
    long claim() const {
        long best = 0;
        for (long s = 0; s < K; ++s)
            if (keys[s * width] < keys[best * width]) best = s;
        keys[best * width] = 0.0;
        return best;
    }
    void store(long s, long T, long m, const ActiveSet& as) const {
        double* row = key(s);
        const long k = T * m;
        row[1] = as.e_act ? 1.0 : 0.0;
        for (long j = 0; j < k; ++j) {
            const bool free = as.ucode[j] == 0;
            row[2 + j] = free ? 0.0 : 1.0;
            row[2 + k + j] = free ? as.gsign[j] : 0.0;
        }
        row[0] = next_stamp();
    }
};

// The sign tests' tolerances and the stationarity a result must meet (``inf``: the caller runs
// the full KKT test itself).
struct RoundSettings {
    double tol_p, tol_d;
    long max_rounds;
    double stat_tol;
};

struct RoundResult {
    bool ok;
    long rounds;
};

// The state rows that hold with equality (``xact``), into arena arrays.
inline StateRows state_rows(const Rows& R, const std::uint8_t* xact) {
    long nrows = 0;
    for (long j = 0; j < R.count; ++j) nrows += xact[j] ? 1 : 0;
    i64* idx = ints(nrows);
    double* sgn = scratch(nrows);
    double* h = scratch(nrows);
    long r = 0;
    for (long j = 0; j < R.count; ++j)
        if (xact[j]) {
            idx[r] = R.idx[j];
            sgn[r] = R.sgn[j];
            h[r] = R.sgn[j] * R.h[j];
            ++r;
        }
    return {idx, sgn, h, nrows};
}

// Correct the input codes; returns whether one changed and sets ``l1 = ||u||_1``.
template <class D>
bool update_inputs(D d, long T, const Model& M, const Limits& L, const ActiveSet& as,
                   const Point& pt, double tol_p, double tol_d, double& l1) {
    const int n = d.n(), m = d.m();
    bool changed = false;
    l1 = 0.0;
    for (long t = 0; t < T; ++t)
        for (int i = 0; i < m; ++i) {
            const long k = t * m + i;
            const double ui = pt.u[k];
            l1 += std::abs(ui);
            const i64 cd = as.ucode[k];
            if (cd == 0) {
                if (ui < L.ulo[k] - tol_p) {
                    as.ucode[k] = 1;
                    changed = true;
                } else if (ui > L.uhi[k] + tol_p) {
                    as.ucode[k] = 2;
                    changed = true;
                } else if (as.e_act && as.gsign[k] * ui < -tol_p) {
                    as.ucode[k] = 3;
                    changed = true;
                }
            } else if (cd == 1 && pt.zul[k] < -tol_d) {
                as.ucode[k] = 0;
                as.gsign[k] = L.ulo[k] < 0.0 ? -1.0 : 1.0;
                changed = true;
            } else if (cd == 2 && pt.zuu[k] < -tol_d) {
                as.ucode[k] = 0;
                as.gsign[k] = L.uhi[k] > 0.0 ? 1.0 : -1.0;
                changed = true;
            } else if (cd == 3) {
                double rho = 0.0;
                for (int j = 0; j < m; ++j) rho += M.R2[i * m + j] * pt.u[t * m + j];
                for (int j = 0; j < n; ++j) rho += M.B[j * m + i] * pt.lam[(t + 1) * n + j];
                // the zero entry wants to move where -rho points once |rho| > nu_E
                if (std::abs(rho) > pt.nuE + tol_d) {
                    as.ucode[k] = 0;
                    as.gsign[k] = rho < 0.0 ? 1.0 : -1.0;
                    changed = true;
                }
            }
        }
    return changed;
}

// Switch the energy row on or off; sets ``switched``; returns true if the guess is hopeless.
//
// A binding row exceeded in ``||u||_1`` means free entries crossed zero; if the input codes
// changed (such entries are fixed now) the next round decides, else the guess is wrong.
inline bool update_energy(long km, double E, const std::uint8_t* epi, ActiveSet& as,
                          const Point& pt, double l1, double tol_p, double tol_d,
                          bool inputs_changed, bool& switched) {
    switched = false;
    if (as.e_act && l1 > E + tol_p) return !inputs_changed;
    if (!as.e_act && l1 > E + tol_p) {
        for (long k = 0; k < km; ++k)
            if (as.ucode[k] == 0 && epi[k]) as.gsign[k] = pt.u[k] >= 0.0 ? 1.0 : -1.0;
        as.e_act = true;
        switched = true;
        return false;
    }
    if (as.e_act && pt.nuE < -tol_d) {
        for (long k = 0; k < km; ++k)
            if (as.ucode[k] == 3) as.ucode[k] = 0;
        as.e_act = false;
        switched = true;
    }
    return false;
}

// Correct the state rows; returns whether one changed.
inline bool update_states(const Rows& R, std::uint8_t* xact, const Point& pt, double tol_p,
                          double tol_d) {
    bool changed = false;
    for (long j = 0; j < R.count; ++j) {
        if (R.kind[j] != KIND_X) continue;
        const i64 q = R.idx[j];
        if (xact[j]) {
            const double mult = R.sgn[j] > 0 ? pt.zxu[q] : pt.zxl[q];
            if (mult < -tol_d) {
                xact[j] = 0;
                changed = true;
            }
        } else if (R.sgn[j] * pt.x[q] - R.h[j] > tol_p) {
            xact[j] = 1;
            changed = true;
        }
    }
    return changed;
}

// Solve on the active set and correct it, at most ``S.max_rounds`` times.
//
// ``as`` and ``xact`` are updated in place. Rounds without active state rows solve, when
// ``slots`` has any, on the kept factorisation of their active set (factoring it there when it
// is new) and write their point into ``w``; rounds with active state rows solve into fresh
// arena arrays, and ``out`` points at the last round's point either way (valid until the
// caller's `ArenaScope` ends). ``ok``: a primal-dual feasible point was reached (its input
// stationarity within ``S.stat_tol``).
// The Schur rounds a warm solve may take (`schur_polish`): the kept responses, this call's base
// plan and the permanently fixed inputs. ``cache == nullptr``: none.
struct SchurUse {
    const SchurCache* cache = nullptr;
    SchurCall* call = nullptr;
    const std::uint8_t* perm = nullptr;
    bool first = true;  // whether the first round may take them too
};

template <class D>
RoundResult active_set_rounds(D d, long T, const Model& M, const double* c, const double* x0,
                              const Limits& L, const Rows& R, const std::uint8_t* epi,
                              ActiveSet& as, std::uint8_t* xact, const RoundSettings& S,
                              const Slots& slots, PolishWork& w, Point& out,
                              const SchurUse& schur = SchurUse{}) {
    const int n = d.n(), m = d.m();
    const bool has_E = std::isfinite(L.E);
    bool has_x = false;  // without state rows the rows' passes are skipped
    for (long j = 0; j < R.count; ++j)
        if (R.kind[j] == KIND_X) {
            has_x = true;
            break;
        }
    StateRows rows = state_rows(R, xact);
    for (long rnd = 0; rnd < S.max_rounds; ++rnd) {
        if (has_x && rnd > 0) rows = state_rows(R, xact);
        bool ok;
        // a kept factorisation of this active set first: one back-substitution, the same
        // arithmetic as the cold solve's polish (a warm plan on a problem met before is then
        // bitwise the cold one); else the Schur rounds on the base factorisation; else factor
        const long hit = (slots.K > 0 && rows.count == 0) ? slots.find(T, m, as) : -1;
        int by_schur = -1;
        if (hit < 0 && schur.cache != nullptr && !has_x && (rnd > 0 || schur.first)) {
            by_schur = schur_polish(d, T, M, c, x0, L, as, schur.perm, *schur.cache, *schur.call, w);
            ok = by_schur == 1;
            out = w.pt;
        }
        if (by_schur >= 0) {
            // solved (or found degenerate) on the base factorisation
        } else if (slots.K > 0 && rows.count == 0) {
            const bool factored = hit >= 0;
            const long s = factored ? hit : slots.claim();
            ok = polish_on(d, T, M, c, x0, L, as, as.e_act, rows, slots.factor(s, T, n, m),
                           slots.coupling(s, T, n, m), w, factored);
            if (ok && !factored) slots.store(s, T, m, as);
            out = w.pt;
        } else {
            const long nrow = rows.count + (as.e_act ? 1 : 0);
            Factor F = Factor::scratch(T, n, m);
            Coupling coup = coupling_scratch(nrow, T, n, m);
            PolishWork fresh = polish_scratch(T, n, m);
            ok = polish_on(d, T, M, c, x0, L, as, as.e_act, rows, F, coup, fresh, false);
            out = fresh.pt;
        }
        if (!ok) return {false, rnd + 1};
        double l1;
        bool changed = update_inputs(d, T, M, L, as, out, S.tol_p, S.tol_d, l1);
        if (has_E) {
            bool switched;
            if (update_energy(T * m, L.E, epi, as, out, l1, S.tol_p, S.tol_d, changed, switched))
                return {false, rnd + 1};
            changed = changed || switched;
        }
        if (has_x && update_states(R, xact, out, S.tol_p, S.tol_d)) changed = true;
        if (!changed) {
            bool acc = S.stat_tol == INF;
            if (!acc) acc = input_stationarity(d, T, M, out) <= S.stat_tol;
            return {acc, rnd + 1};
        }
    }
    return {false, S.max_rounds};
}

// Guess the active set from an interior point iterate, then run `active_set_rounds`.
//
// A row is taken as active where ``z_j / s_j`` is large against the scales ``gs / xs``.
// What an interior point iterate says of the active set: its inputs, slacks and multipliers
// (``s``, ``z`` per row; ``sE``, ``zE`` of the energy row) and its dual and primal scales.
struct IterateGuess {
    const double *u, *s, *z;
    double sE, zE, gs, xs;
};

template <class D>
RoundResult polish_from_iterate(D d, long T, const Model& M, const double* c, const double* x0,
                                const Limits& L, const Rows& R, const double* esg,
                                const std::uint8_t* epi, const std::uint8_t* fixed,
                                const IterateGuess& it, long max_rounds, Point& out) {
    const int m = d.m();
    const double *u = it.u, *s = it.s, *z = it.z;
    const double sE = it.sE, zE = it.zE, gs = it.gs, xs = it.xs;
    const long km = T * m;
    i64* ucode = ints(km);
    double* gsign = zeros(km);
    std::uint8_t* pos = bytes(km);
    std::uint8_t* neg = bytes(km);
    std::uint8_t* xact = bytes(R.count);
    for (long j = 0; j < R.count; ++j) {
        if (!(z[j] * xs > s[j] * gs)) continue;
        const i64 k = R.idx[j];
        if (R.kind[j] == KIND_U)
            ucode[k] = R.sgn[j] > 0 ? 2 : 1;
        else if (R.kind[j] == KIND_X)
            xact[j] = 1;
        else if (R.sgn[j] > 0)
            pos[k] = 1;
        else
            neg[k] = 1;
    }
    const bool e_act = std::isfinite(L.E) && zE * xs > sE * gs;
    for (long k = 0; k < km; ++k) {
        if (fixed[k]) {
            ucode[k] = 4;
        } else if (epi[k]) {
            if (e_act && ucode[k] == 0 && pos[k] && neg[k])
                ucode[k] = 3;
            else if (pos[k] && !neg[k])
                gsign[k] = 1.0;
            else if (neg[k] && !pos[k])
                gsign[k] = -1.0;
            else
                gsign[k] = u[k] >= 0.0 ? 1.0 : -1.0;
        } else {
            gsign[k] = esg[k];
        }
    }
    ActiveSet as{ucode, gsign, e_act};
    PolishWork unused{};
    const RoundSettings S{1e-9 * xs, 1e-9 * gs, max_rounds, 1e-9 * gs};
    return active_set_rounds(d, T, M, c, x0, L, R, epi, as, xact, S, Slots{}, unused, out);
}

}  // namespace bae

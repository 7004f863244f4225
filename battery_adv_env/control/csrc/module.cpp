// `battery_adv_env.control.kernels`: the compiled kernels of the controllers.
//
// Every entry point takes the problem as its two packed arrays ``fdata`` / ``idata`` (see
// `battery_adv_env.control.qp.warm.pack_problem`), the per-call data (``x0``, the forecast) and
// the caller's output arrays, which it fills; it dispatches to the kernels compiled with
// ``n = m = 1`` as constants when the system is scalar. The Python side
// (`battery_adv_env.control.qp`) allocates, documents and checks; these functions check
// sizes and types only, never print, and report a solver in trouble by its result code.
#include "binding.hpp"
#include "sensitivity_bind.hpp"
#include "warm.hpp"

namespace bae {
namespace {

// The packed problem of ``fdata`` / ``idata``; false (TypeError / ValueError set) if malformed.
bool problem_arg(PyObject* const* args, Buf& fb, Buf& ib, Problem& P) {
    if (!fb.get(args[0], "fdata", Item::F64, false) || !ib.get(args[1], "idata", Item::I64, false))
        return false;
    if (!unpack(fb.f64(), fb.count(), ib.i64(), ib.count(), P)) {
        PyErr_SetString(PyExc_ValueError, "`fdata` and `idata` do not hold one packed problem");
        return false;
    }
    return true;
}

template <class F>
auto dispatch(const Problem& P, bool general, F&& f) {
    if (P.n == 1 && P.m == 1 && !general) return f(Fixed<1, 1>{});
    return f(Dyn{P.n, P.m});
}

PyObject* py_solve_mpc(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
    if (!arg_count(nargs, 11, "solve_mpc")) return nullptr;
    Buf fb, ib, x0b, Sb, trb, ob, bb;
    Problem P;
    if (!problem_arg(args, fb, ib, P)) return nullptr;
    const long T = P.T, n = P.n, m = P.m;
    double tol;
    long max_iter;
    bool polish, general;
    if (!x0b.get(args[2], "x0", Item::F64, false, n) ||
        !Sb.get(args[3], "S", Item::F64, false, T * P.p) || !as_double(args[4], "tol", tol) ||
        !as_long(args[5], "max_iter", max_iter) || !as_bool(args[6], "polish", polish) ||
        !trb.get(args[7], "trace", Item::F64, true) || !ob.get(args[8], "opts", Item::F64, false, 4) ||
        !bb.get(args[9], "buf", Item::F64, true, 4 * T * m + 4 * (T + 1) * n) ||
        !as_bool(args[10], "general", general))
        return nullptr;
    if (max_iter < 0) {
        PyErr_Format(PyExc_ValueError, "`max_iter` must be >= 0, got %ld", max_iter);
        return nullptr;
    }
    if (trb.count() % 6 != 0) {
        PyErr_SetString(PyExc_ValueError, "`trace` must have 6 columns");
        return nullptr;
    }
    IPMSettings st{tol, max_iter, polish, ob.f64(), trb.f64(), long(trb.count() / 6)};
    Point out = buffer_point(bb.f64(), T, n, m);
    Outcome o = dispatch(P, general, [&](auto d) {
        return solve_mpc(d, P, x0b.f64(), Sb.f64(), st, out);
    });
    return Py_BuildValue("(llNddddd)", long(o.code), o.iters, PyBool_FromLong(o.polished),
                         out.nuE, o.mu, o.kkt, o.J, o.violation);
}

// A controller's warm-start state, its buffers held for the life of the handle (numpy cannot
// resize an array whose buffer is exported, so the pointers stay valid), checked once.
struct WarmHandle {
    Buf fb, ib, sib, sfb, cb;
    Problem P;
};

const char* const WARM_CAPSULE = "battery_adv_env.control.kernels.warm";

void warm_handle_free(PyObject* capsule) {
    delete static_cast<WarmHandle*>(PyCapsule_GetPointer(capsule, WARM_CAPSULE));
}

WarmHandle* warm_handle(PyObject* obj) {
    auto* h = static_cast<WarmHandle*>(PyCapsule_GetPointer(obj, WARM_CAPSULE));
    if (h == nullptr) {
        PyErr_Clear();
        PyErr_SetString(PyExc_TypeError, "`state` must be a handle of `warm_state`");
    }
    return h;
}

PyObject* py_warm_state(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
    if (!arg_count(nargs, 5, "warm_state")) return nullptr;
    auto* h = new WarmHandle;
    Problem& P = h->P;
    bool ok = problem_arg(args, h->fb, h->ib, P);
    const long T = P.T, n = P.n, m = P.m;
    ok = ok && h->sib.get(args[2], "state_i", Item::I64, true, T * m + P.nc) &&
         h->sfb.get(args[3], "state_f", Item::F64, true, T * m + 4) &&
         h->cb.get(args[4], "cache", Item::F64, true);
    if (ok) {
        const long K = h->cb.count() > 0 ? long(h->cb.f64()[0]) : -1;
        if (K != slot_count(T, n, m) || h->cb.count() != cache_length(T, n, m)) {
            PyErr_SetString(PyExc_ValueError, "`cache` does not have the layout of `new_state`");
            ok = false;
        }
    }
    if (!ok) {
        delete h;
        return nullptr;
    }
    PyObject* capsule = PyCapsule_New(h, WARM_CAPSULE, warm_handle_free);
    if (capsule == nullptr) delete h;
    return capsule;
}

PyObject* py_warm_solve(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
    if (!arg_count(nargs, 6, "warm_solve")) return nullptr;
    WarmHandle* h = warm_handle(args[0]);
    if (h == nullptr) return nullptr;
    const Problem& P = h->P;
    const long T = P.T, n = P.n, m = P.m;
    Buf x0b, Sb, bb;
    long max_rounds;
    bool general;
    if (!x0b.get(args[1], "x0", Item::F64, false, n) ||
        !Sb.get(args[2], "S", Item::F64, false, T * P.p) ||
        !as_long(args[3], "max_rounds", max_rounds) ||
        !bb.get(args[4], "buf", Item::F64, true, 4 * T * m + 4 * (T + 1) * n) ||
        !as_bool(args[5], "general", general))
        return nullptr;
    WarmOutcome o = dispatch(P, general, [&](auto d) {
        return warm_solve(d, P, x0b.f64(), Sb.f64(), h->sib.i64(), h->sfb.f64(), h->cb.f64(),
                          long(h->cb.count()), max_rounds, bb.f64());
    });
    return Py_BuildValue("(lldddd)", long(o.code), o.rounds, o.nuE, o.kkt, o.J, o.violation);
}

// The point of separate arrays (u, x, lam, zul, zuu, zxl, zxu, g) starting at ``args[first]``.
bool point_args(PyObject* const* args, int first, const Problem& P, Buf* b, bool writable,
                Point& pt) {
    const long T = P.T, n = P.n, m = P.m;
    static const char* names[] = {"u", "x", "lam", "zul", "zuu", "zxl", "zxu", "g"};
    const bool stage[] = {true, false, false, true, true, false, false, true};
    double** slots[] = {&pt.u, &pt.x, &pt.lam, &pt.zul, &pt.zuu, &pt.zxl, &pt.zxu, &pt.g};
    for (int k = 0; k < 8; ++k) {
        const bool w = writable && k == 1;  // only x is written (the roll-out)
        if (!b[k].get(args[first + k], names[k], Item::F64, w, stage[k] ? T * m : (T + 1) * n))
            return false;
        *slots[k] = b[k].f64();
    }
    return true;
}

PyObject* py_record_active_set(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
    if (!arg_count(nargs, 13, "record_active_set")) return nullptr;
    Buf fb, ib, pts[8], sib, sfb;
    Problem P;
    if (!problem_arg(args, fb, ib, P)) return nullptr;
    Point pt{};
    if (!point_args(args, 2, P, pts, false, pt) || !as_double(args[10], "nuE", pt.nuE) ||
        !sib.get(args[11], "state_i", Item::I64, true, long(P.T) * P.m + P.nc) ||
        !sfb.get(args[12], "state_f", Item::F64, true, long(P.T) * P.m + 4))
        return nullptr;
    record_active_set(P, pt, sib.i64(), sfb.f64());
    Py_RETURN_NONE;
}

PyObject* py_certificate(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
    if (!arg_count(nargs, 13, "certificate")) return nullptr;
    Buf fb, ib, x0b, Sb, pts[8];
    Problem P;
    if (!problem_arg(args, fb, ib, P)) return nullptr;
    Point pt{};
    if (!x0b.get(args[2], "x0", Item::F64, false, P.n) ||
        !Sb.get(args[3], "S", Item::F64, false, long(P.T) * P.p) ||
        !point_args(args, 4, P, pts, true, pt) || !as_double(args[12], "nuE", pt.nuE))
        return nullptr;
    ArenaScope scope;
    double* c = scratch(long(P.T) * P.n);
    if (!forcing_term(P, x0b.f64(), Sb.f64(), c)) return Py_BuildValue("(ddd)", INF, INF, INF);
    const Model M{P.A, P.B, P.C, P.Q2, P.R2};
    const Limits L{P.ulo, P.uhi, P.xlo, P.xhi, P.E};
    Certificate cert = dispatch(P, false, [&](auto d) {
        return certificate(d, P.T, M, c, x0b.f64(), L, pt);
    });
    return Py_BuildValue("(ddd)", cert.kkt, cert.J, cert.violation);
}

PyObject* py_objective_violation(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
    if (!arg_count(nargs, 4, "objective_violation")) return nullptr;
    Buf fb, ib, ub, xb;
    Problem P;
    if (!problem_arg(args, fb, ib, P)) return nullptr;
    if (!ub.get(args[2], "u", Item::F64, false, long(P.T) * P.m) ||
        !xb.get(args[3], "x", Item::F64, false, long(P.T + 1) * P.n))
        return nullptr;
    const Model M{P.A, P.B, P.C, P.Q2, P.R2};
    const Limits L{P.ulo, P.uhi, P.xlo, P.xhi, P.E};
    double J, viol;
    dispatch(P, false, [&](auto d) {
        objective_violation(d, P.T, M, L, ub.f64(), xb.f64(), J, viol);
        return 0;
    });
    return Py_BuildValue("(dd)", J, viol);
}

// The Schur rounds' part of a handle's cache (unusable for large problems or with state rows).
SchurCache schur_of(const WarmHandle& h) {
    const Problem& P = h.P;
    for (long j = 0; j < P.nc; ++j)
        if (P.kind[j] == KIND_X) return SchurCache{};
    const long K = slot_count(P.T, P.n, P.m);
    const long at = 1 + K * (2 + 2 * long(P.T) * P.m + Slots::slot_size(P.T, P.n, P.m));
    return SchurCache::on(h.cb.f64() + at, P.T, P.n, P.m);
}

PyObject* py_warm_prepare(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
    if (!arg_count(nargs, 1, "warm_prepare")) return nullptr;
    WarmHandle* h = warm_handle(args[0]);
    if (h == nullptr) return nullptr;
    const Problem& P = h->P;
    SchurCache sc = schur_of(*h);
    if (!sc.usable()) Py_RETURN_FALSE;
    ArenaScope scope;
    std::uint8_t* perm = bytes(long(P.T) * P.m);
    for (long k = 0; k < long(P.T) * P.m; ++k) perm[k] = P.fixed[k] != 0;
    const Model M{P.A, P.B, P.C, P.Q2, P.R2};
    const bool ok = dispatch(P, false, [&](auto d) { return schur_prepare(d, M, sc, perm); });
    return PyBool_FromLong(ok);
}

PyObject* py_solve_batch(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
    if (!arg_count(nargs, 10, "solve_batch")) return nullptr;
    WarmHandle* h = warm_handle(args[0]);
    if (h == nullptr) return nullptr;
    const Problem& P = h->P;
    const long T = P.T, n = P.n, m = P.m;
    Buf X0b, Sb, oib, ofb, bb, ob;
    if (!X0b.get(args[1], "X0", Item::F64, false)) return nullptr;
    const long N = long(X0b.count() / n);
    const long size = 4 * T * m + 4 * (T + 1) * n;
    long warm_rounds;
    bool start, general;
    if (X0b.count() != N * n || !Sb.get(args[2], "S", Item::F64, false, N * T * P.p) ||
        !oib.get(args[3], "out_i", Item::I64, true, N * 3) ||
        !ofb.get(args[4], "out_f", Item::F64, true, N * 4) ||
        !bb.get(args[5], "bufs", Item::F64, true, N * size) ||
        !ob.get(args[6], "opts", Item::F64, false, 4) ||
        !as_long(args[7], "warm_rounds", warm_rounds) || !as_bool(args[8], "start", start) ||
        !as_bool(args[9], "general", general)) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "`X0` must have shape (N, n)");
        return nullptr;
    }
    double no_trace = 0.0;
    const IPMSettings st{1e-10, 60, true, ob.f64(), &no_trace, 0};
    // the responses are shared (read only) once `warm_prepare` has kept every one of them
    SchurCache sc = schur_of(*h);
    bool prepared = sc.usable() && sc.head[0] != 0.0;
    for (long k = 0; prepared && k < T * m; ++k) prepared = P.fixed[k] != 0 || sc.have[k] != 0.0;
    Py_BEGIN_ALLOW_THREADS
    dispatch(P, general, [&](auto d) {
        solve_batch(d, P, N, X0b.f64(), Sb.f64(), oib.i64(), ofb.f64(), bb.f64(), st, warm_rounds,
                    start ? h->sib.i64() : nullptr, start ? h->sfb.f64() : nullptr,
                    prepared ? &sc : nullptr);
        return 0;
    });
    Py_END_ALLOW_THREADS
    Py_RETURN_NONE;
}

PyObject* py_warm_solve_batch(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
    if (!arg_count(nargs, 8, "warm_solve_batch")) return nullptr;
    WarmHandle* h = warm_handle(args[0]);
    if (h == nullptr) return nullptr;
    Problem P = h->P;
    const long T = P.T, n = P.n, m = P.m;
    SchurCache sc = schur_of(*h);
    bool prepared = sc.usable() && sc.head[0] != 0.0;
    for (long k = 0; prepared && k < T * m; ++k) prepared = P.fixed[k] != 0 || sc.have[k] != 0.0;
    P.nc = 0;  // the box enters through the codes; rows and budget are not read
    P.E = INF;
    Buf X0b, Sb, cb, Ub, okb;
    if (!X0b.get(args[1], "X0", Item::F64, false)) return nullptr;
    const long N = long(X0b.count() / n);
    double tol;
    long rounds;
    if (X0b.count() != N * n || !Sb.get(args[2], "S", Item::F64, false, N * T * P.p) ||
        !cb.get(args[3], "ucodes", Item::I64, true, N * T * m) || !as_double(args[4], "tol", tol) ||
        !as_long(args[5], "rounds", rounds) || !Ub.get(args[6], "U", Item::F64, true, N * T * m) ||
        !okb.get(args[7], "ok", Item::BOOL, true, N)) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "`X0` must have shape (N, n)");
        return nullptr;
    }
    Py_BEGIN_ALLOW_THREADS
    dispatch(P, false, [&](auto d) {
        warm_solve_batch(d, P, N, X0b.f64(), Sb.f64(), cb.i64(), tol, rounds, Ub.f64(), okb.u8(),
                         prepared ? &sc : nullptr);
        return 0;
    });
    Py_END_ALLOW_THREADS
    Py_RETURN_NONE;
}

#define BAE_FN(name, doc) {#name, (PyCFunction)(void (*)(void))py_##name, METH_FASTCALL, doc}

PyMethodDef methods[] = {
    BAE_FN(solve_mpc, "solve_mpc(fdata, idata, x0, S, tol, max_iter, polish, trace, opts, buf, "
                      "general) -> (code, iterations, polished, nuE, mu, kkt, J, violation)"),
    BAE_FN(warm_state, "warm_state(fdata, idata, state_i, state_f, cache) -> handle: the warm "
                       "start's arrays, held and checked once"),
    BAE_FN(warm_solve, "warm_solve(handle, x0, S, max_rounds, buf, general) -> (code, rounds, "
                       "nuE, kkt, J, violation)"),
    BAE_FN(record_active_set, "record_active_set(fdata, idata, u, x, lam, zul, zuu, zxl, zxu, g, "
                              "nuE, state_i, state_f)"),
    BAE_FN(certificate, "certificate(fdata, idata, x0, S, u, x, lam, zul, zuu, zxl, zxu, g, nuE) "
                        "-> (kkt, J, violation); x is filled with the roll-out"),
    BAE_FN(objective_violation, "objective_violation(fdata, idata, u, x) -> (J, violation)"),
    BAE_FN(warm_prepare, "warm_prepare(handle) -> bool: factor the Schur rounds' base and keep "
                         "every input's response, so batch threads share them"),
    BAE_FN(solve_batch, "solve_batch(handle, X0, S, out_i, out_f, bufs, opts, warm_rounds, start, "
                        "general); each problem warm-started from the last (the first from the "
                        "handle's active set if start); releases the GIL"),
    BAE_FN(warm_solve_batch, "warm_solve_batch(handle, X0, S, ucodes, tol, rounds, U, ok); box-only "
                             "problems from the guesses ucodes; releases the GIL"),
    BAE_SENSITIVITY_METHODS
    {nullptr, nullptr, 0, nullptr},
};

PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "kernels",
    "The compiled kernels of the controllers (see battery_adv_env.control.qp).", -1, methods,
    nullptr, nullptr, nullptr, nullptr,
};

}  // namespace
}  // namespace bae

PyMODINIT_FUNC PyInit_kernels(void) { return PyModule_Create(&bae::module); }

// The Python entry points of the sensitivity kernels (`sensitivity.hpp`).
//
// Each takes its inputs and preallocated outputs as numpy arrays (C-contiguous, checked types
// and sizes, errors naming the argument), runs the kernel for ``Fixed<1, 1>`` when
// ``n == m == 1`` and ``Dyn`` otherwise, and returns the kernel's ``ok`` as a Python bool.
#pragma once

#include "binding.hpp"
#include "sensitivity.hpp"

namespace bae {
namespace sens_bind {

// ``b`` is a 2-D buffer; its shape into ``r``, ``c`` (false with a ValueError otherwise).
inline bool shape2(const Buf& b, const char* name, Py_ssize_t& r, Py_ssize_t& c) {
    if (b.ndim() != 2) {
        PyErr_Format(PyExc_ValueError, "`%s` must be 2-D, got %d dimensions", name, b.ndim());
        return false;
    }
    r = b.shape(0);
    c = b.shape(1);
    return true;
}

// The model's arrays ``A`` (n, n), ``B`` (n, m), ``C`` (n, p), ``Q2`` (n, n), ``R2`` (m, m).
struct ModelArgs {
    Buf A, B, C, Q2, R2;
    Py_ssize_t n = 0, m = 0, p = 0;
    bool get(PyObject* const* args) {
        Py_ssize_t r, c;
        if (!A.get(args[0], "A", Item::F64, false) || !shape2(A, "A", r, c)) return false;
        if (r != c || r < 1) {
            PyErr_Format(PyExc_ValueError, "`A` must be square and nonempty, got (%zd, %zd)", r,
                         c);
            return false;
        }
        n = r;
        if (!B.get(args[1], "B", Item::F64, false) || !shape2(B, "B", r, c)) return false;
        if (r != n || c < 1) {
            PyErr_Format(PyExc_ValueError, "`B` must have shape (%zd, m >= 1), got (%zd, %zd)", n,
                         r, c);
            return false;
        }
        m = c;
        if (!C.get(args[2], "C", Item::F64, false) || !shape2(C, "C", r, c)) return false;
        if (r != n) {
            PyErr_Format(PyExc_ValueError, "`C` must have %zd rows, got %zd", n, r);
            return false;
        }
        p = c;
        return Q2.get(args[3], "Q2", Item::F64, false, n * n) &&
               R2.get(args[4], "R2", Item::F64, false, m * m);
    }
    Model model() const { return Model{A.f64(), B.f64(), C.f64(), Q2.f64(), R2.f64()}; }
};

// The horizon ``T`` of a (T, m) buffer.
inline bool horizon(const Buf& b, const char* name, Py_ssize_t m, Py_ssize_t& T) {
    Py_ssize_t c;
    if (!shape2(b, name, T, c)) return false;
    if (c != m) {
        PyErr_Format(PyExc_ValueError, "`%s` must have shape (T, %zd), got (%zd, %zd)", name, m,
                     T, c);
        return false;
    }
    return true;
}

}  // namespace sens_bind
}  // namespace bae

// active_set_jacobian(A, B, C, Q2, R2, ucode, gsign, energy_row, row_idx, J) -> ok
static PyObject* py_active_set_jacobian(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
    using namespace bae;
    if (!arg_count(nargs, 10, "active_set_jacobian")) return nullptr;
    sens_bind::ModelArgs mod;
    if (!mod.get(args)) return nullptr;
    const Py_ssize_t n = mod.n, m = mod.m, p = mod.p;
    Buf ucode, gsign, row_idx, J;
    Py_ssize_t T;
    if (!ucode.get(args[5], "ucode", Item::I64, false) ||
        !sens_bind::horizon(ucode, "ucode", m, T))
        return nullptr;
    if (!gsign.get(args[6], "gsign", Item::F64, false, T * m)) return nullptr;
    bool energy_row;
    if (!as_bool(args[7], "energy_row", energy_row)) return nullptr;
    if (!row_idx.get(args[8], "row_idx", Item::I64, false)) return nullptr;
    const Py_ssize_t nr = row_idx.count();
    const i64* rows = row_idx.i64();
    for (Py_ssize_t r = 0; r < nr; ++r)
        if (rows[r] < 0 || rows[r] >= (T + 1) * n) {
            PyErr_Format(PyExc_ValueError, "`row_idx[%zd]` = %lld is outside [0, %zd)", r,
                         (long long)rows[r], (T + 1) * n);
            return nullptr;
        }
    if (!J.get(args[9], "J", Item::F64, true, (T * m) * (T * p))) return nullptr;
    const Model M = mod.model();
    bool ok;
    if (n == 1 && m == 1)
        ok = active_set_jacobian(Fixed<1, 1>{}, T, p, M, ucode.i64(), gsign.f64(), energy_row, rows,
                                 nr, J.f64());
    else
        ok = active_set_jacobian(Dyn{int(n), int(m)}, T, p, M, ucode.i64(), gsign.f64(),
                                 energy_row, rows, nr, J.f64());
    return PyBool_FromLong(ok);
}

// first_action_rows(A, B, C, Q2, R2, fixed, state, rows) -> ok
static PyObject* py_first_action_rows(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
    using namespace bae;
    if (!arg_count(nargs, 8, "first_action_rows")) return nullptr;
    sens_bind::ModelArgs mod;
    if (!mod.get(args)) return nullptr;
    const Py_ssize_t n = mod.n, m = mod.m, p = mod.p;
    Buf fixed, state, rows;
    Py_ssize_t T;
    if (!fixed.get(args[5], "fixed", Item::BOOL, false) ||
        !sens_bind::horizon(fixed, "fixed", m, T))
        return nullptr;
    if (!state.get(args[6], "state", Item::F64, true, m * n)) return nullptr;
    if (!rows.get(args[7], "rows", Item::F64, true, m * (T * p))) return nullptr;
    const Model M = mod.model();
    bool ok;
    if (n == 1 && m == 1)
        ok = first_action_rows(Fixed<1, 1>{}, T, p, M, fixed.u8(), state.f64(), rows.f64());
    else
        ok = first_action_rows(Dyn{int(n), int(m)}, T, p, M, fixed.u8(), state.f64(), rows.f64());
    return PyBool_FromLong(ok);
}

#define BAE_SENSITIVITY_METHODS                                                                  \
    {"active_set_jacobian", (PyCFunction)(void (*)(void))py_active_set_jacobian, METH_FASTCALL,  \
     "active_set_jacobian(A, B, C, Q2, R2, ucode, gsign, energy_row, row_idx, J) -> ok\n\n"      \
     "Fill J (T m, T p) with d u / d S of the plan on the given active set; False (J zero)\n"   \
     "when a factorisation fails (linearly dependent active rows)."},                            \
        {"first_action_rows", (PyCFunction)(void (*)(void))py_first_action_rows, METH_FASTCALL, \
         "first_action_rows(A, B, C, Q2, R2, fixed, state, rows) -> ok\n\n"                      \
         "Fill state (m, n) with d u_0 / d x_0 and rows (m, T p) with d u_0 / d S of the LQ\n"  \
         "plan with the fixed inputs held; False (both zero) on a non-positive pivot."},

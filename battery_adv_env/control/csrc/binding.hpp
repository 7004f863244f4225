// Reading Python arguments for the kernels: C-contiguous buffers of a checked type, numbers.
//
// The module takes numpy arrays through the buffer protocol (no numpy headers needed), checks
// each one's item type, contiguity and, for outputs, writability, and raises a TypeError or
// ValueError naming the argument instead of reading memory it was not given.
#pragma once

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <cstdint>
#include <cstring>
#include <string>

namespace bae {

enum class Item { F64, I64, BOOL };

inline bool item_matches(const char* fmt, Py_ssize_t itemsize, Item want) {
    if (fmt == nullptr) fmt = "B";
    while (*fmt == '@' || *fmt == '=' || *fmt == '<') ++fmt;
    const char c = fmt[0];
    if (fmt[1] != '\0') return false;
    switch (want) {
        case Item::F64:
            return c == 'd' && itemsize == 8;
        case Item::I64:
            return (c == 'q' || c == 'l' || c == 'Q' || c == 'L') && itemsize == 8;
        case Item::BOOL:
            return (c == '?' || c == 'b' || c == 'B') && itemsize == 1;
    }
    return false;
}

inline const char* item_name(Item want) {
    switch (want) {
        case Item::F64:
            return "float64";
        case Item::I64:
            return "int64";
        case Item::BOOL:
            return "bool";
    }
    return "?";
}

// One buffer argument, released on destruction.
class Buf {
  public:
    Buf() = default;
    Buf(const Buf&) = delete;
    Buf& operator=(const Buf&) = delete;
    ~Buf() {
        if (held_) PyBuffer_Release(&view_);
    }
    // Acquire ``obj`` as a C-contiguous buffer of ``want`` items; false (with an error set) if
    // it is not one, or not writable when ``writable``.
    bool get(PyObject* obj, const char* name, Item want, bool writable) {
        int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
        if (PyObject_GetBuffer(obj, &view_, flags) != 0) {
            PyErr_Clear();
            PyErr_Format(PyExc_TypeError, "`%s` must be a C-contiguous%s %s array", name,
                         writable ? " writable" : "", item_name(want));
            return false;
        }
        held_ = true;
        if (!item_matches(view_.format, view_.itemsize, want)) {
            PyErr_Format(PyExc_TypeError, "`%s` must be a %s array, got format '%s'", name,
                         item_name(want), view_.format ? view_.format : "B");
            return false;
        }
        return true;
    }
    // Like `get`, and the buffer must hold exactly ``size`` items.
    bool get(PyObject* obj, const char* name, Item want, bool writable, Py_ssize_t size) {
        if (!get(obj, name, want, writable)) return false;
        if (count() != size) {
            PyErr_Format(PyExc_ValueError, "`%s` must hold %zd entries, got %zd", name, size,
                         count());
            return false;
        }
        return true;
    }
    Py_ssize_t count() const { return view_.itemsize ? view_.len / view_.itemsize : 0; }
    int ndim() const { return view_.ndim; }
    Py_ssize_t shape(int k) const { return view_.shape ? view_.shape[k] : count(); }
    double* f64() const { return static_cast<double*>(view_.buf); }
    std::int64_t* i64() const { return static_cast<std::int64_t*>(view_.buf); }
    std::uint8_t* u8() const { return static_cast<std::uint8_t*>(view_.buf); }

  private:
    Py_buffer view_{};
    bool held_ = false;
};

inline bool arg_count(Py_ssize_t nargs, Py_ssize_t want, const char* fn) {
    if (nargs != want) {
        PyErr_Format(PyExc_TypeError, "%s() takes %zd arguments, got %zd", fn, want, nargs);
        return false;
    }
    return true;
}

inline bool as_double(PyObject* o, const char* name, double& v) {
    v = PyFloat_AsDouble(o);
    if (v == -1.0 && PyErr_Occurred()) {
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError, "`%s` must be a real number", name);
        return false;
    }
    return true;
}

inline bool as_long(PyObject* o, const char* name, long& v) {
    v = PyLong_AsLong(o);
    if (v == -1 && PyErr_Occurred()) {
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError, "`%s` must be an integer", name);
        return false;
    }
    return true;
}

inline bool as_bool(PyObject* o, const char* name, bool& v) {
    int r = PyObject_IsTrue(o);
    if (r < 0) {
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError, "`%s` must be a bool", name);
        return false;
    }
    v = r != 0;
    return true;
}

}  // namespace bae

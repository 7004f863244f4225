// The building blocks every kernel of the MPC solver shares: dimensions, array views, scratch.
//
// Every kernel is a template on its dimensions `D`: `Fixed<1, 1>` makes the state and input
// sizes compile-time constants (the loops over a state's or an input's entries vanish, which is
// what makes the general code as fast as a scalar recursion), `Dyn` reads them at run time.
// Arrays are row-major views on memory someone else owns (numpy arrays handed in from Python, or
// the thread's scratch `Arena`): a view is a pointer and its trailing sizes, free to pass.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <vector>

namespace bae {

using i64 = std::int64_t;
constexpr double INF = std::numeric_limits<double>::infinity();

// Kinds of the flat inequality rows: an input entry, a state entry, an epigraph row.
constexpr i64 KIND_U = 0, KIND_X = 1, KIND_EPI = 2;
// Result codes of the kernels.
constexpr int CODE_OPTIMAL = 0, CODE_INACCURATE = 1, CODE_FAILED = 2, CODE_BAD_INPUT = 3;
// KKT residual at or below which a plan is optimal.
constexpr double KKT_OPTIMAL = 1e-8;

// Dimensions known at compile time.
template <int N, int M>
struct Fixed {
    int n() const { return N; }
    int m() const { return M; }
};

// Dimensions read at run time.
struct Dyn {
    int n_, m_;
    int n() const { return n_; }
    int m() const { return m_; }
};

// A row-major matrix view ``(rows, c)``.
template <class T = double>
struct V2 {
    T* p = nullptr;
    int c = 0;
    T& operator()(long i, long j) const { return p[i * c + j]; }
    T* row(long i) const { return p + i * c; }
};

// A row-major view ``(slices, b, c)``.
template <class T = double>
struct V3 {
    T* p = nullptr;
    int b = 0, c = 0;
    T& operator()(long t, long i, long j) const { return p[(t * b + i) * c + j]; }
    T* at(long t) const { return p + t * b * c; }
    V2<T> slice(long t) const { return V2<T>{at(t), c}; }
};

using M2 = V2<double>;
using M3 = V3<double>;
using B2 = V2<std::uint8_t>;  // boolean masks, one byte per entry

// Scratch memory of one thread: blocks that never move, handed out by a bump pointer.
//
// A kernel takes what it needs inside an `ArenaScope`, which gives it all back on exit, so a
// plan allocates nothing once its thread has planned a problem of that size before.
class Arena {
  public:
    double* take(std::size_t k) {
        k = (k + 7) & ~std::size_t(7);  // keep every block 64-byte aligned in steps
        while (true) {
            if (cur_ < blocks_.size() && off_ + k <= sizes_[cur_]) {
                double* p = blocks_[cur_].get() + off_;
                off_ += k;
                return p;
            }
            if (cur_ + 1 < blocks_.size()) {
                ++cur_;
                off_ = 0;
                continue;
            }
            std::size_t size = std::max<std::size_t>(k, std::size_t(1) << 16);
            blocks_.emplace_back(new double[size]);
            sizes_.push_back(size);
            cur_ = blocks_.size() - 1;
            off_ = 0;
        }
    }
    struct Mark {
        std::size_t cur, off;
    };
    Mark mark() const { return {cur_, off_}; }
    void restore(Mark m) {
        cur_ = m.cur;
        off_ = m.off;
    }

  private:
    std::vector<std::unique_ptr<double[]>> blocks_;
    std::vector<std::size_t> sizes_;
    std::size_t cur_ = 0, off_ = 0;
};

inline Arena& arena() {
    thread_local Arena a;
    return a;
}

// Gives back everything taken from the thread's arena since its construction.
class ArenaScope {
  public:
    ArenaScope() : mark_(arena().mark()) {}
    ~ArenaScope() { arena().restore(mark_); }
    ArenaScope(const ArenaScope&) = delete;
    ArenaScope& operator=(const ArenaScope&) = delete;

  private:
    Arena::Mark mark_;
};

// Uninitialised scratch of ``k`` doubles (valid until the enclosing `ArenaScope` ends).
inline double* scratch(std::size_t k) { return arena().take(k); }
inline double* zeros(std::size_t k) {
    double* p = scratch(k);
    std::memset(p, 0, k * sizeof(double));
    return p;
}
inline double* filled(std::size_t k, double v) {
    double* p = scratch(k);
    for (std::size_t i = 0; i < k; ++i) p[i] = v;
    return p;
}
inline std::uint8_t* bytes(std::size_t k) {
    auto* p = reinterpret_cast<std::uint8_t*>(scratch((k + 7) / 8));
    std::memset(p, 0, k);
    return p;
}
inline i64* ints(std::size_t k) {
    auto* p = reinterpret_cast<i64*>(scratch(k));
    std::memset(p, 0, k * sizeof(i64));
    return p;
}

inline void fill(double* a, long k, double v) {
    for (long i = 0; i < k; ++i) a[i] = v;
}
inline void copy(double* dst, const double* src, long k) {
    for (long i = 0; i < k; ++i) dst[i] = src[i];
}
inline void axpy(double* y, double a, const double* x, long k) {
    for (long i = 0; i < k; ++i) y[i] += a * x[i];
}

// The problem's fixed data: the views of the packed arrays `fdata` / `idata` (see
// `battery_adv_env.control.qp.warm.pack_problem` for their layout).
struct Problem {
    int T = 0, n = 0, m = 0, p = 0, nc = 0;
    double E = INF, gain = 0.0, limit = INF;
    const double *A, *B, *C, *Q2, *R2;  // (n, n), (n, m), (n, p), (n, n), (m, m)
    const double *ulo, *uhi, *esg;      // (T, m)
    const double *xlo, *xhi;            // (T + 1, n), row 0 unused
    const double *sgn, *h;              // (nc,)
    const i64 *kind, *idx;              // (nc,)
    const i64* fixed;                   // (T, m): u_lo == u_hi
    bool has_E() const { return std::isfinite(E); }
    bool is_fixed(long k) const { return fixed[k] != 0; }
};

// The problem read off packed arrays; false if their sizes disagree with their headers.
inline bool unpack(const double* fd, long nf, const i64* id, long ni, Problem& P) {
    if (ni < 5) return false;
    P.T = int(id[0]);
    P.n = int(id[1]);
    P.m = int(id[2]);
    P.p = int(id[3]);
    P.nc = int(id[4]);
    const long T = P.T, n = P.n, m = P.m, p = P.p, nc = P.nc;
    if (T < 0 || n < 1 || m < 1 || p < 1 || nc < 0) return false;
    if (ni != 5 + 2 * nc + T * m) return false;
    const long need = 3 + n * n + n * m + n * p + n * n + m * m + 2 * T * m + 2 * (T + 1) * n +
                      2 * nc + T * m;
    if (nf != need) return false;
    P.kind = id + 5;
    P.idx = id + 5 + nc;
    P.fixed = id + 5 + 2 * nc;
    for (long j = 0; j < nc; ++j) {  // every row names an entry that exists (never read past)
        const i64 k = P.kind[j], q = P.idx[j];
        if (k == KIND_U || k == KIND_EPI) {
            if (q < 0 || q >= T * m) return false;
        } else if (k == KIND_X) {
            if (q < n || q >= (T + 1) * n) return false;
        } else {
            return false;
        }
    }
    P.E = fd[0];
    P.gain = fd[1];
    P.limit = fd[2];
    const double* o = fd + 3;
    P.A = o, o += n * n;
    P.B = o, o += n * m;
    P.C = o, o += n * p;
    P.Q2 = o, o += n * n;
    P.R2 = o, o += m * m;
    P.ulo = o, o += T * m;
    P.uhi = o, o += T * m;
    P.xlo = o, o += (T + 1) * n;
    P.xhi = o, o += (T + 1) * n;
    P.sgn = o, o += nc;
    P.h = o, o += nc;
    P.esg = o;
    return true;
}

}  // namespace bae

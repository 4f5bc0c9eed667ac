// The implicit viscous step (PHYSICS.md §3, "Implicit viscosity"): the linear system
// (I - c A(eta)) v = v* of the Morris viscous operator with the viscosities held fixed (Picard),
// and its Jacobi-preconditioned conjugate gradient. The operator is kept as one sparse row per
// fluid particle (its fluid neighbours and one float coefficient each), filled by the strain-rate
// pass that finds those neighbours anyway: a product then reads 8 B per pair instead of running a
// neighbour search, which would cost a whole SPH pass per iteration. Header-only, so that the
// unit tests solve exactly what the hbp module does.
//
// Row a (a fluid particle, in compact numbering) holds, for each fluid neighbour b, the Morris
// coefficient k_ab = g_ab (eta_a + eta_b) / (rho_a rho_b) with the geometric factor
// g_ab = -m F r^2 / (r^2 + eps^2) >= 0, so the explicit viscous acceleration is
// sum_b k_ab (v_b - v_a) + sum_w 2 k_aw (v_w - v_a) over fluid neighbours b and no-slip walls w
// (ghost velocity 2 v_w - v_a). k_ab = k_ba to the bit (every operation is commutative), so the
// matrix M = I + c (diag(kdiag) - K) is symmetric positive definite for c > 0.
#pragma once
#include "core/error.hpp"
#include "core/types.hpp"

#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/partitioner.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <span>
#include <vector>

namespace sabo {

/// The system of one half-step. compact[i] numbers the fluid particles (kNone for the others);
/// row a's entries are col/coef[row_begin[a] .. row_begin[a] + row_len[a]).
struct ViscousSystem {
    static constexpr std::uint32_t kNone = 0xffffffffu;
    std::vector<std::uint32_t> compact; ///< particle index -> compact index or kNone
    std::vector<Index> particle;        ///< compact index -> particle index
    std::vector<std::uint64_t> row_begin;
    std::vector<std::uint32_t> row_len;
    std::vector<std::uint32_t> col;     ///< compact index of the neighbour
    std::vector<float> coef;            ///< g_ab while the rows are built, then k_ab
    std::vector<double> kdiag;          ///< sum_b k_ab + sum_w 2 k_aw
    std::vector<Vec3d> wall_rhs;        ///< sum_w 2 k_aw v_w
    std::atomic<std::uint64_t> used{0}; ///< entries reserved (may exceed col.size(): see place)
    std::uint64_t build = 0;            ///< which build the threads' stretches belong to
    std::atomic<bool> overflow{false};  ///< a row did not fit: build again with more room
    /// coef holds g_ab and kdiag the walls' part only (start_rows); the solve finishes them.
    bool pending = false;

    /// Each thread fills rows into a stretch of its own, kStretch entries taken at a time:
    /// rows that one thread builds one after the other (neighbouring cells) lie side by side,
    /// whichever threads run beside it, so the solve's products read them in order. (Rows taken
    /// one at a time from a shared counter interleave two threads' rows entry by entry when both
    /// build rows at once, and the solve then ran twice as long.)
    static constexpr std::uint64_t kStretch = 1 << 14;

    std::size_t rows() const { return particle.size(); }
    /// Entries reserved: the rows' and the unused ends of the stretches.
    std::uint64_t entries() const { return used.load(std::memory_order_relaxed); }
    /// Entries in the rows.
    std::uint64_t filled() const {
        std::uint64_t n = 0;
        for (const std::uint32_t l : row_len)
            n += l;
        return n;
    }
    /// Starts a build of the rows (before the pass that places them).
    void begin_build() {
        // A number no other build in the process had, of this system or of one that lived at
        // the same address before: a thread's stretch is never taken for this build's.
        static std::atomic<std::uint64_t> builds{0};
        used = 0;
        overflow = false;
        build = 1 + builds.fetch_add(1, std::memory_order_relaxed);
    }

    /// Reserves n entries of row a in the shared arrays (any thread); false if they do not fit
    /// (the build is then repeated with room for entries()).
    bool place(std::uint32_t a, std::uint32_t n, std::uint64_t& offset) {
        struct Stretch {
            std::uint64_t build = 0, at = 0, end = 0; // build: unique in the process
        };
        static thread_local Stretch st;
        if (st.build != build || st.at + n > st.end) {
            const std::uint64_t take = std::max<std::uint64_t>(kStretch, n);
            st.build = build;
            st.at = used.fetch_add(take, std::memory_order_relaxed);
            st.end = st.at + take;
        }
        offset = st.at;
        st.at += n;
        row_begin[a] = offset;
        row_len[a] = n;
        const bool fits = offset + n <= col.size();
        if (!fits)
            overflow.store(true, std::memory_order_relaxed);
        return fits;
    }
};

/// The conjugate gradient's vectors, kept between solves by the caller: a solve then neither
/// allocates nor touches fresh pages (about 100 B per row).
struct SolverWork {
    std::vector<Vec3d> r, p, q;
    std::vector<double> d;
};

/// What one solve did.
struct SolveResult {
    int iterations = 0;
    double residual = 0; ///< ||b - M x|| / ||b|| at the end (0 when b = 0)
    bool converged = false;
};

namespace viscous_detail {
constexpr std::size_t kGrain = 512; ///< fixed chunks: the reductions' order is thread-count free

/// Deterministic parallel sum of f(a) over [0, n): the split tree depends on n and kGrain only.
template <class F> double dsum(std::size_t n, F&& f) {
    return tbb::parallel_deterministic_reduce(
        tbb::blocked_range<std::size_t>(0, n, kGrain), 0.0,
        [&](const tbb::blocked_range<std::size_t>& r, double s) {
            for (std::size_t a = r.begin(); a < r.end(); ++a)
                s += f(a);
            return s;
        },
        [](double x, double y) { return x + y; }, tbb::simple_partitioner{});
}
template <class F> void pfor(std::size_t n, F&& f) {
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, n, kGrain),
        [&](const tbb::blocked_range<std::size_t>& r) {
            for (std::size_t a = r.begin(); a < r.end(); ++a)
                f(a);
        },
        tbb::simple_partitioner{});
}
} // namespace viscous_detail

/// What a solve finishes the rows with when they still hold g_ab (ViscousSystem::pending):
/// the viscosity and density of each row's particle, in compact numbering.
struct RowFinish {
    std::span<const float> eta, rho;
};

/// Solves (diag(1 + c kdiag) - c K) x = b + c wall_rhs for x (x holds the initial guess) with
/// a Jacobi-preconditioned conjugate gradient (the preconditioner is the diagonal: the Morris
/// operator is isotropic, so its 3x3 diagonal blocks are multiples of I and block Jacobi is
/// Jacobi). Converged when ||r|| <= tol ||rhs||. Bitwise the same for any thread count.
/// Rows still pending are finished (k_ab = g_ab (eta_a + eta_b) / (rho_a rho_b), kdiag +=
/// sum_b k_ab) in the first pass, which also forms the first residual: one pass over the
/// entries instead of two.
inline SolveResult solve_viscous(ViscousSystem& s, double c, const std::vector<Vec3d>& b,
                                 std::vector<Vec3d>& x, double tol, int max_iterations,
                                 SolverWork& work, const RowFinish& finish = {}) {
    using namespace viscous_detail;
    const std::size_t n = s.rows();
    if (s.pending && (finish.eta.size() != n || finish.rho.size() != n))
        throw Error("solve_viscous: the rows are not finished and no viscosities were given");
    const bool pending = s.pending;
    s.pending = false;
    // Every entry below is written before it is read: no clearing.
    work.r.resize(n);
    work.p.resize(n);
    work.q.resize(n);
    work.d.resize(n);
    std::vector<Vec3d>&r = work.r, &p = work.p, &q = work.q;
    std::vector<double>& d = work.d;
    auto row_product = [&](std::size_t a, const std::vector<Vec3d>& v) {
        Vec3d off = Vec3d::Zero();
        const std::uint64_t e0 = s.row_begin[a], e1 = e0 + s.row_len[a];
        for (std::uint64_t e = e0; e < e1; ++e)
            off += double(s.coef[e]) * v[s.col[e]];
        return Vec3d(d[a] * v[a] - c * off);
    };
    // One pass: the pending row's coefficients, the diagonal, rhs, r = rhs - M x, z = r / d,
    // p = z, and the sums rhs.rhs, r.r and r.z (in the fixed chunks of dsum: each sum is the
    // same bits as its own dsum would give).
    struct Sums {
        double bb = 0, rr = 0, rz = 0;
    };
    const Sums s0 = tbb::parallel_deterministic_reduce(
        tbb::blocked_range<std::size_t>(0, n, kGrain), Sums{},
        [&](const tbb::blocked_range<std::size_t>& rg, Sums acc) {
            for (std::size_t a = rg.begin(); a < rg.end(); ++a) {
                if (pending) {
                    const float eta_a = finish.eta[a], rho_a = finish.rho[a];
                    const std::uint64_t e0 = s.row_begin[a], e1 = e0 + s.row_len[a];
                    double sum = 0;
                    for (std::uint64_t e = e0; e < e1; ++e) {
                        const std::uint32_t j = s.col[e];
                        const float k =
                            s.coef[e] * (eta_a + finish.eta[j]) / (rho_a * finish.rho[j]);
                        s.coef[e] = k;
                        sum += double(k);
                    }
                    s.kdiag[a] += sum;
                }
                d[a] = 1.0 + c * s.kdiag[a];
                const Vec3d rhs = b[a] + c * s.wall_rhs[a];
                acc.bb += rhs.squaredNorm();
                r[a] = rhs - row_product(a, x);
                acc.rr += r[a].squaredNorm();
                p[a] = r[a] / d[a];
                acc.rz += r[a].dot(p[a]);
            }
            return acc;
        },
        [](Sums u, const Sums& v) {
            u.bb += v.bb;
            u.rr += v.rr;
            u.rz += v.rz;
            return u;
        },
        tbb::simple_partitioner{});
    SolveResult res;
    if (s0.bb == 0) {
        std::fill(x.begin(), x.end(), Vec3d::Zero());
        res.converged = true;
        return res;
    }
    const double bnorm = std::sqrt(s0.bb);
    double rr = s0.rr;
    double rz = s0.rz;
    for (;;) {
        res.residual = std::sqrt(rr) / bnorm;
        if (!std::isfinite(res.residual))
            return res; // not converged
        if (res.residual <= tol) {
            res.converged = true;
            return res;
        }
        if (res.iterations >= max_iterations)
            return res;
        ++res.iterations;
        const double pq = dsum(n, [&](std::size_t a) {
            q[a] = row_product(a, p);
            return p[a].dot(q[a]);
        });
        const double alpha = rz / pq;
        // Two sums of one pass: r.r and r.z, in the same fixed chunks.
        struct Two {
            double rr = 0, rz = 0;
        };
        const Two t = tbb::parallel_deterministic_reduce(
            tbb::blocked_range<std::size_t>(0, n, kGrain), Two{},
            [&](const tbb::blocked_range<std::size_t>& rg, Two acc) {
                for (std::size_t a = rg.begin(); a < rg.end(); ++a) {
                    x[a] += alpha * p[a];
                    r[a] -= alpha * q[a];
                    acc.rr += r[a].squaredNorm();
                    acc.rz += r[a].squaredNorm() / d[a];
                }
                return acc;
            },
            [](Two u, const Two& v) {
                u.rr += v.rr;
                u.rz += v.rz;
                return u;
            },
            tbb::simple_partitioner{});
        rr = t.rr;
        const double beta = t.rz / rz;
        rz = t.rz;
        pfor(n, [&](std::size_t a) { p[a] = r[a] / d[a] + beta * p[a]; });
    }
}

/// The same with vectors of its own (tests, single solves).
inline SolveResult solve_viscous(ViscousSystem& s, double c, const std::vector<Vec3d>& b,
                                 std::vector<Vec3d>& x, double tol, int max_iterations) {
    SolverWork work;
    return solve_viscous(s, c, b, x, tol, max_iterations, work);
}

/// Numbers the fluid particles (kind) as the system's rows and sizes the rows for a build.
/// `support_dp`: the kernel's support over dp, for the first build's room.
inline void start_rows(ViscousSystem& s, std::span<const std::uint8_t> kind, double support_dp) {
    const std::size_t n = kind.size();
    s.compact.assign(n, ViscousSystem::kNone);
    s.particle.clear();
    for (std::size_t i = 0; i < n; ++i)
        if (kind[i] == static_cast<std::uint8_t>(Kind::fluid)) {
            s.compact[i] = static_cast<std::uint32_t>(s.particle.size());
            s.particle.push_back(static_cast<Index>(i));
        }
    const std::size_t rows = s.particle.size();
    s.row_begin.resize(rows);
    s.row_len.resize(rows);
    s.kdiag.resize(rows);
    s.wall_rhs.resize(rows);
    s.pending = true;
    s.begin_build();
    if (s.col.empty()) {
        // First build: room for 60 % of a full kernel sphere of fluid neighbours a row; a run
        // whose rows need more (a deep fluid) grows them once to what they use (one more pass
        // in its first step), so the arrays hold what is used and 1/8 more.
        const double per = 4.0 / 3.0 * std::numbers::pi * std::pow(support_dp, 3);
        const auto need = static_cast<std::size_t>(0.6 * per * double(rows)) + 64;
        s.col.resize(need);
        s.coef.resize(need);
    }
}

/// Counts of solves and iterations, the largest final residual, the last solve's figures.
struct SolverStats {
    std::int64_t solves = 0, iterations = 0, max_iterations = 0, last_iterations = 0;
    double max_residual = 0, last_residual = 0;
    void add(const SolveResult& r) {
        ++solves;
        iterations += r.iterations;
        max_iterations = std::max<std::int64_t>(max_iterations, r.iterations);
        max_residual = std::max(max_residual, r.residual);
        last_iterations = r.iterations;
        last_residual = r.residual;
    }
    double mean() const { return solves ? double(iterations) / double(solves) : 0.0; }
};

} // namespace sabo

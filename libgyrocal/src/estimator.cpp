// C API of the dither estimator: timing checks, the streaming push loop, and the assembly of
// results from the regression (ls, and the dither angle for both methods) and the lock-in.
#include <algorithm>
#include <cmath>
#include <complex>
#include <cstring>
#include <memory>
#include <new>

#include "internal/aperture.hpp"
#include "internal/block_lanes.hpp"
#include "internal/period_clock.hpp"
#include "internal/push_feeders.hpp"
#include "internal/regression.hpp"
#include "internal/cpu_dispatch.hpp"
#include "internal/error.hpp"
#include "internal/estimator_setup.hpp"
#include "internal/estimator_state.hpp"
#include "internal/lockin.hpp"
#include "internal/spike_filter.hpp"
#include "internal/sea_record.hpp"
#include "internal/sea_solver.hpp"

#if GYROCAL_HAVE_DISPATCH
#include <immintrin.h>
#endif

struct gyrocal_estimator {
    gyrocal::ErrorSlot error;
    gyrocal::EstimatorSetup setup;
    // The one period clock both feeders (ls, paper) advance, and the regression they feed.
    gyrocal::PeriodClock clock;
    gyrocal::Regression regression;
    gyrocal::LockIn lockin;
    gyrocal::SpikeFilter spikes;  // isolated bad cells, skipped like non-finite samples
    // ls at sea: the decimated record, its solver and the solution of the last result().
    gyrocal::SeaRecord sea_record;
    gyrocal::SeaSolver sea;
    gyrocal::SeaSolution sea_solution;
    // ls: the current block's running sums as lane sums (internal/block_lanes.hpp): the
    // dither angle, the rates, and at sea each rate * tan(theta) and tan(theta).
    gyrocal::BlockLanes lanes;
    bool paper = false;
    int64_t n_total = 0;    // samples accepted since create/reset
    double t_first = 0.0;   // s
    double t_start = 0.0;   // s, first used sample
    int64_t n_nonfinite = 0;
    int64_t n_saturated = 0;
    int64_t n_spikes = 0;
};

namespace {

using gyrocal::kMaxSeries;
using cplx = std::complex<double>;

void estimator_reset(gyrocal_estimator &e) {
    e.clock.reset();
    e.regression.reset(e.clock);
    if (e.paper) e.lockin.reset();
    e.sea_record.reset();
    e.lanes.reset();
    e.n_total = 0;
    e.t_first = 0.0;
    e.t_start = 0.0;
    e.n_nonfinite = 0;
    e.n_saturated = 0;
    e.spikes.reset();
    e.n_spikes = 0;
}

double wrap_pi(double a) {
    a = std::remainder(a, 2.0 * M_PI);
    return a <= -M_PI ? a + 2.0 * M_PI : a;
}

struct Input {
    const double *t;
    ptrdiff_t t_stride;
    const double *dither;
    ptrdiff_t dither_stride;
    const double *gyro;
    ptrdiff_t row_stride, channel_stride;
};

struct GatherResult {
    int done;       // samples accepted (< run: the next one has a bad timestamp)
    int nonfinite;  // among them
    int saturated;
};

// The per-sample check: timestamp, then one comparison per value for non-finite or saturated;
// bad[j] says which samples failed the value check. Stage (the paper method on strided input):
// the values are also copied for the lock-in and for the dither-angle block sums, rows of
// GYROCAL_MAX_CHANNELS (0-padded). NCH = channels, a template parameter so the loop carries
// no per-sample channel tests.
template <int NCH, bool Stage>
GatherResult gather(const Input &in, size_t first, int run, double t_first, int64_t n_total,
                    double dt, double tol, double limit, double *staged, double *staged_theta,
                    unsigned char *bad) {
    GatherResult r{0, 0, 0};
    for (; r.done < run; ++r.done) {
        const ptrdiff_t ii = static_cast<ptrdiff_t>(first) + r.done;
        const double t = in.t[ii * in.t_stride];
        if (!(std::fabs(t - (t_first + static_cast<double>(n_total + r.done) * dt)) <= tol)) break;
        const double theta = in.dither[ii * in.dither_stride];
        const double *row = in.gyro + ii * in.row_stride;
        const double g0 = row[0];
        const double g1 = NCH > 1 ? row[in.channel_stride] : 0.0;
        const double g2 = NCH > 2 ? row[2 * in.channel_stride] : 0.0;
        bool ok = std::fabs(theta) < INFINITY && std::fabs(g0) < limit;
        if (NCH > 1) ok = ok && std::fabs(g1) < limit;
        if (NCH > 2) ok = ok && std::fabs(g2) < limit;
        if (!ok) {
            // Rare path: tell non-finite from saturated, as the counters do.
            const bool finite = std::isfinite(theta) && std::isfinite(g0) && std::isfinite(g1) &&
                                std::isfinite(g2);
            if (finite) ++r.saturated;
            else ++r.nonfinite;
        }
        if (Stage) {
            double *dst = staged + GYROCAL_MAX_CHANNELS * r.done;
            dst[0] = g0;
            dst[1] = g1;
            dst[2] = g2;
            staged_theta[r.done] = theta;
        }
        bad[r.done] = ok ? 0 : 1;
    }
    return r;
}

// paper, every array contiguous (t and dither stride 1, gyro rows of NCH values: numpy's
// and most loggers' layout): the lock-in and the dither-angle sums read the caller's arrays
// directly, so only the checks remain, done four samples at a time. The expected time is
// t_first + double(m) dt exactly as in gather() (m + k is exact in a double, and this code is
// built without FMA so nothing is contracted): every sample is classified as gather() would.
// A group of four with anything wrong is redone by gather() itself.
#if GYROCAL_HAVE_DISPATCH
template <int NCH>
__attribute__((target("avx2"))) GatherResult check_contiguous_avx2(
    const Input &in, size_t first, int run, double t_first, int64_t n_total, double dt, double tol,
    double limit, unsigned char *bad) {
    const __m256d abs_mask = _mm256_castsi256_pd(_mm256_set1_epi64x(0x7fffffffffffffffLL));
    const __m256d v_tol = _mm256_set1_pd(tol), v_dt = _mm256_set1_pd(dt);
    const __m256d v_t0 = _mm256_set1_pd(t_first), v_lim = _mm256_set1_pd(limit);
    const __m256d v_inf = _mm256_set1_pd(INFINITY), steps = _mm256_set_pd(3.0, 2.0, 1.0, 0.0);
    const double *t = in.t + first, *th = in.dither + first, *g = in.gyro + NCH * first;
    // Samples ahead to prefetch: the record usually comes from memory, not from cache.
    constexpr int kAhead = 256;
    int i = 0;
    for (; i + 4 <= run; i += 4) {
        _mm_prefetch(reinterpret_cast<const char *>(t + i + kAhead), _MM_HINT_T0);
        _mm_prefetch(reinterpret_cast<const char *>(th + i + kAhead), _MM_HINT_T0);
        for (int c = 0; c < NCH; ++c)
            _mm_prefetch(reinterpret_cast<const char *>(g + NCH * (i + kAhead) + 8 * c), _MM_HINT_T0);
        const __m256d m = _mm256_add_pd(_mm256_set1_pd(static_cast<double>(n_total + i)), steps);
        const __m256d expected = _mm256_add_pd(v_t0, _mm256_mul_pd(m, v_dt));
        const __m256d dev = _mm256_and_pd(_mm256_sub_pd(_mm256_loadu_pd(t + i), expected), abs_mask);
        __m256d ok = _mm256_cmp_pd(dev, v_tol, _CMP_LE_OQ);
        ok = _mm256_and_pd(ok, _mm256_cmp_pd(_mm256_and_pd(_mm256_loadu_pd(th + i), abs_mask), v_inf, _CMP_LT_OQ));
        // Four rows are NCH whole vectors; a group passes only if all its values do, so the
        // lanes need not be matched to samples.
        const double *gi = g + NCH * i;
        __m256d ok_g = _mm256_cmp_pd(_mm256_and_pd(_mm256_loadu_pd(gi), abs_mask), v_lim, _CMP_LT_OQ);
        for (int c = 1; c < NCH; ++c)
            ok_g = _mm256_and_pd(ok_g, _mm256_cmp_pd(_mm256_and_pd(_mm256_loadu_pd(gi + 4 * c), abs_mask), v_lim, _CMP_LT_OQ));
        if ((_mm256_movemask_pd(ok) & _mm256_movemask_pd(ok_g)) != 0xF) break;
        std::memset(bad + i, 0, 4);
    }
    GatherResult r{i, 0, 0};
    if (i < run) {
        // The rest (a group with a bad time or value, and the last < 4 samples) sample by sample.
        const GatherResult tail = gather<NCH, false>(in, first + static_cast<size_t>(i), run - i, t_first,
                                                   n_total + i, dt, tol, limit, nullptr, nullptr, bad + i);
        r.done += tail.done;
        r.nonfinite = tail.nonfinite;
        r.saturated = tail.saturated;
    }
    return r;
}
#endif

// One call site per instantiation, so each is inlined into the push loop.
inline GatherResult gather_any(bool stage, int nch, const Input &in, size_t first, int run,
                               double t_first, int64_t n_total, double dt, double tol, double limit,
                               double *staged, double *staged_theta, unsigned char *bad) {
#define GYROCAL_GATHER(NCH, STAGE) \
    gather<NCH, STAGE>(in, first, run, t_first, n_total, dt, tol, limit, staged, staged_theta, bad)
    if (stage) return nch == 1 ? GYROCAL_GATHER(1, true) : nch == 2 ? GYROCAL_GATHER(2, true) : GYROCAL_GATHER(3, true);
    return nch == 1 ? GYROCAL_GATHER(1, false) : nch == 2 ? GYROCAL_GATHER(2, false) : GYROCAL_GATHER(3, false);
#undef GYROCAL_GATHER
}

void fill_nan(gyrocal_dither_result &r) {
    for (int c = 0; c < GYROCAL_MAX_CHANNELS; ++c) {
        r.coupling[c] = r.quadrature[c] = r.coupling_std[c] = r.quadrature_std[c] = NAN;
        r.noise_rad_s[c] = r.bias_rad_s[c] = NAN;
    }
    r.dither_amplitude_rad = r.dither_frequency_hz = r.dither_phase_rad = NAN;
}

}  // namespace

extern "C" {

gyrocal_status gyrocal_estimator_create(const gyrocal_estimator_config *cfg, gyrocal_estimator **out) {
    auto &slot = gyrocal::create_error_slot();
    return gyrocal::guarded(slot, [&]() -> gyrocal_status {
        if (!out) return slot.set(GYROCAL_E_NULL, "gyrocal_estimator_create: out is NULL");
        *out = nullptr;
        if (!cfg) return slot.set(GYROCAL_E_NULL, "gyrocal_estimator_create: cfg is NULL");
        // Owned until handed out: an allocation that fails below frees what was made.
        std::unique_ptr<gyrocal_estimator> e(new (std::nothrow) gyrocal_estimator());
        if (!e) return slot.set(GYROCAL_E_NO_MEMORY, "gyrocal_estimator_create: out of memory");
        const gyrocal_status st = gyrocal::make_setup(*cfg, e->setup, slot);
        if (st != GYROCAL_OK) return st;
        e->paper = e->setup.cfg.method == GYROCAL_METHOD_PAPER;
        try {
            // The regression always measures the dither angle; ls regresses the gyros too.
            e->clock.configure(e->setup);
            e->regression.configure(e->setup, e->paper ? 1 : 1 + e->setup.cfg.channels, !e->paper);
            if (e->paper) e->lockin.configure(e->setup);
            e->spikes.configure(1 + e->setup.cfg.channels);
            if (e->setup.sea) {
                e->sea_record.configure(e->setup.cfg.channels, gyrocal::SeaSolver::capacity_blocks(e->setup));
                e->sea.configure(e->setup, e->setup.cfg.channels);
            }
        } catch (const std::bad_alloc &) {
            // Name what was asked for: the sea record is the only part that can be large.
            if (!e->setup.sea) return slot.set(GYROCAL_E_NO_MEMORY, "gyrocal_estimator_create: out of memory");
            return slot.set(GYROCAL_E_NO_MEMORY,
                            "gyrocal_estimator_create: out of memory allocating the ls at sea record "
                            "(config.max_record_s %g s: %lld blocks)",
                            e->setup.cfg.max_record_s,
                            static_cast<long long>(gyrocal::SeaSolver::capacity_blocks(e->setup)));
        }
        estimator_reset(*e);
        *out = e.release();
        slot.clear();
        return GYROCAL_OK;
    });
}

gyrocal_status gyrocal_estimator_push(gyrocal_estimator *e, size_t n, const double *t_s,
                                      ptrdiff_t t_stride, const double *dither_rad,
                                      ptrdiff_t dither_stride, const double *gyro_rad_s,
                                      ptrdiff_t gyro_row_stride, ptrdiff_t gyro_channel_stride) {
    if (!e) return GYROCAL_E_NULL;
    if (n == 0) return GYROCAL_OK;
    if (!t_s || !dither_rad || !gyro_rad_s)
        return e->error.set(GYROCAL_E_NULL, "gyrocal_estimator_push: t_s, dither_rad or gyro_rad_s is NULL");
    const int nch = e->setup.cfg.channels;
    if (t_stride == 0 || dither_stride == 0 || gyro_row_stride == 0 ||
        (nch > 1 && gyro_channel_stride == 0))
        return e->error.set(GYROCAL_E_INVALID_ARG, "gyrocal_estimator_push: a stride is 0");

    const gyrocal::EstimatorSetup &s = e->setup;
    const double dt = s.dt;
    const double tol = s.cfg.time_tol * dt;
    const double sat = s.cfg.saturation_rad_s;
    const bool paper = e->paper;
    if (e->n_total == 0) {
        e->t_first = t_s[0];
        if (!std::isfinite(e->t_first))
            return e->error.set(GYROCAL_E_TIME, "sample 0: time %g is not finite", e->t_first);
        e->t_start = e->t_first + static_cast<double>(s.settle_samples) * dt;
        if (paper) {
            const double t_d = std::isnan(s.cfg.dither_start_s) ? e->t_start : s.cfg.dither_start_s;
            e->lockin.set_phase_offset(e->t_start - t_d);
        }
    }
    const double t_first = e->t_first;
    int64_t n_total = e->n_total;
    // Saturation and non-finite values are caught by one comparison per value: |x| < limit is
    // false for NaN, for infinities and for |x| >= saturation.
    const double limit = sat > 0.0 ? sat : INFINITY;
    constexpr int kRun = gyrocal::kMaxFeedRun;
    double staged[kRun * GYROCAL_MAX_CHANNELS];
    double staged_theta[kRun];
    unsigned char bad[kRun];
    const Input in{t_s, t_stride, dither_rad, dither_stride, gyro_rad_s, gyro_row_stride,
                   gyro_channel_stride};
    size_t i = 0;
    gyrocal_status status = GYROCAL_OK;
    int64_t bad_index = -1;
    double bad_time = 0.0;
    // Every array contiguous (t and dither stride 1, gyro rows of nch values: numpy's and most
    // loggers' layout): the AVX2 checks, and the caller's arrays are read in place.
#if GYROCAL_HAVE_DISPATCH
    const bool direct = t_stride == 1 && dither_stride == 1 && gyro_row_stride == nch &&
                        (nch == 1 || gyro_channel_stride == 1) &&
                        gyrocal::dispatch_isa() >= gyrocal::Isa::avx2;
#else
    const bool direct = false;
#endif
    while (i < n && status == GYROCAL_OK) {
        // Coarse alignment: time-checked only.
        while (i < n && n_total < s.settle_samples) {
            const double t = t_s[static_cast<ptrdiff_t>(i) * t_stride];
            if (!(std::fabs(t - (t_first + static_cast<double>(n_total) * dt)) <= tol)) {
                status = GYROCAL_E_TIME;
                bad_index = n_total;
                bad_time = t;
                break;
            }
            ++n_total;
            ++i;
        }
        if (i >= n || status != GYROCAL_OK) break;
        // A run is checked as a whole, then summed block by block (ls) or given to the lock-in
        // (paper). paper: a run never crosses a period end; the lock-in takes it whole and the
        // dither-angle block sums are formed from the staged values afterwards, in the same
        // sample order. ls: a run may span blocks and periods.
        const int64_t room = paper ? e->clock.period_room() : static_cast<int64_t>(kRun);
        const int run = static_cast<int>(std::min(std::min(static_cast<int64_t>(n - i), room), static_cast<int64_t>(kRun)));
        const double *theta_in = dither_rad + static_cast<ptrdiff_t>(i) * dither_stride;
        const double *gyro_in = gyro_rad_s + static_cast<ptrdiff_t>(i) * gyro_row_stride;
        // Contiguous input: the run's clean prefix (times on the grid, values finite and
        // unsaturated, no spike) is checked and spike-tested in one pass; the rest, from the
        // first sample that is not clean, by the separate check and spike test below.
        int clean = 0;
        GatherResult g;
#if GYROCAL_HAVE_DISPATCH
        if (direct) {
            const gyrocal::SpikeFilter::TimeGrid grid{t_s + i, t_first, n_total, dt, tol};
            clean = e->spikes.scan_clean_rows(run, grid, theta_in, gyro_in, limit);
            std::memset(bad, 0, static_cast<size_t>(clean));
            const size_t from = i + static_cast<size_t>(clean);
            const int rest = run - clean;
            const int64_t m = n_total + clean;
            g = nch == 1   ? check_contiguous_avx2<1>(in, from, rest, t_first, m, dt, tol, limit, bad + clean)
                : nch == 2 ? check_contiguous_avx2<2>(in, from, rest, t_first, m, dt, tol, limit, bad + clean)
                           : check_contiguous_avx2<3>(in, from, rest, t_first, m, dt, tol, limit, bad + clean);
        } else
#endif
            g = gather_any(paper, nch, in, i, run, t_first, n_total, dt, tol, limit, staged,
                           staged_theta, bad);
        const int done = clean + g.done;
        e->n_nonfinite += g.nonfinite;
        e->n_saturated += g.saturated;
        // Spikes are marked bad before the regression and the lock-in see the run.
        const int spikes = e->spikes.scan(g.done, theta_in + static_cast<ptrdiff_t>(clean) * dither_stride,
                                          dither_stride, gyro_in + static_cast<ptrdiff_t>(clean) * gyro_row_stride,
                                          gyro_row_stride, gyro_channel_stride, limit, bad + clean);
        e->n_spikes += spikes;
        if (done < run) {
            status = GYROCAL_E_TIME;
            bad_index = n_total + done;
            bad_time = t_s[(static_cast<ptrdiff_t>(i) + done) * t_stride];
        }
        const bool any_bad = g.nonfinite + g.saturated + spikes > 0;  // else bad[] is all 0
        if (!paper) {
            gyrocal::feed_ls(s, e->clock, e->regression, e->lanes, e->sea_record,
                             {done, theta_in, dither_stride, gyro_in, gyro_row_stride, gyro_channel_stride,
                              bad, any_bad, direct});
        } else if (done > 0) {
            // Where the lock-in and the sums read: the caller's arrays or the staged copies
            // (rows of GYROCAL_MAX_CHANNELS values, 0-padded).
            const int row = direct ? nch : GYROCAL_MAX_CHANNELS;
            gyrocal::feed_paper(e->clock, e->regression, e->lockin,
                                {done, direct ? theta_in : staged_theta, 1, direct ? gyro_in : staged, row, 1, bad,
                                 any_bad, direct});
        }
        n_total += done;
        i += static_cast<size_t>(done);
    }
    e->n_total = n_total;
    if (status == GYROCAL_E_TIME) {
        const double expected = t_first + static_cast<double>(bad_index) * dt;
        const char *what = !std::isfinite(bad_time)          ? "is not finite"
                           : bad_time < expected - 0.5 * dt ? "goes backwards or repeats"
                           : bad_time > expected + 0.5 * dt ? "leaves a gap"
                                                            : "is off the sample grid (rate differs from the configured one?)";
        return e->error.set(GYROCAL_E_TIME, "sample %lld: time %.9g s %s (expected %.9g s at %g Hz)",
                            static_cast<long long>(bad_index), bad_time, what, expected,
                            s.cfg.sample_rate_hz);
    }
    return GYROCAL_OK;
}

gyrocal_status gyrocal_estimator_result(gyrocal_estimator *e, gyrocal_dither_result *r) {
    if (!e) return GYROCAL_E_NULL;
    if (!r) return e->error.set(GYROCAL_E_NULL, "gyrocal_estimator_result: result is NULL");
    return gyrocal::guarded(e->error, [&]() -> gyrocal_status {
        const gyrocal::EstimatorSetup &s = e->setup;
        const auto &cfg = s.cfg;
        std::memset(r, 0, sizeof *r);
        r->struct_size = sizeof *r;
        r->channels = cfg.channels;
        fill_nan(*r);
        r->n_nonfinite = e->n_nonfinite;
        r->n_saturated = e->n_saturated;
        r->n_spikes = e->n_spikes;
        r->periods = e->regression.periods();
        uint32_t flags = 0;
        if (e->n_nonfinite) flags |= GYROCAL_FLAG_NONFINITE;
        if (e->n_saturated) flags |= GYROCAL_FLAG_SATURATED;
        if (e->n_spikes) flags |= GYROCAL_FLAG_SPIKES;
        if (r->periods < cfg.min_periods) flags |= GYROCAL_FLAG_FEW_PERIODS;
        r->flags = flags;

        gyrocal::RegressionSolution sol;  // ~2.3 KB; the large matrices live in the regression
        gyrocal_status st = e->regression.solve(sol, e->error);
        if (st != GYROCAL_OK) return st;
        // ls at sea, while the record of whole periods fits max_record_s.
        // The sea stage only ever adds to the plain fit: where it cannot run (the record outgrew
        // max_record_s) or its equations are not separable (too few periods for the lines it
        // found, degenerate channels), the result is the plain fit, flagged SEA_OFF.
        bool sea = !e->paper && s.sea && e->sea.fits(r->periods) && !e->sea_record.overflow;
        gyrocal::SeaSolution &ss = e->sea_solution;
        if (sea) {
            gyrocal::ErrorSlot sea_error;
            sea = e->sea.solve(e->sea_record, r->periods, ss, sea_error) == GYROCAL_OK;
        }
        if (!e->paper && s.sea && !sea) r->flags |= GYROCAL_FLAG_SEA_OFF;

        // The dither angle's centre phasor and its slope give amplitude, frequency, phase.
        const double *xd = sol.x[0];
        const cplx theta = sea ? ss.theta : cplx(xd[0] + xd[2] * sol.ubar, -(xd[1] + xd[3] * sol.ubar));
        const cplx theta_slope = sea ? ss.theta_slope : cplx(xd[2], -xd[3]);
        const double amplitude = std::abs(theta);
        r->dither_amplitude_rad = amplitude;
        const double f0 = 1.0 / cfg.dither_period_s;
        if (amplitude < 0.05 * cfg.dither_amplitude_rad) {
            r->flags |= GYROCAL_FLAG_NO_DITHER;
            // The regression follows the dither's phase only to first order over the record, so
            // a dither whose frequency is off the configured one by more than ~1/(K T0) also
            // averages to nothing: say so, with the number for this record.
            return e->error.set(GYROCAL_E_NO_DITHER,
                                "no dither: measured amplitude %.3g rad is below 5 %% of the nominal %.3g rad "
                                "(no dither in the record, or its frequency is off the configured %.6g Hz "
                                "by more than about %.2g Hz over these %lld periods)",
                                amplitude, cfg.dither_amplitude_rad, f0,
                                f0 / static_cast<double>(std::max<int64_t>(r->periods, 1)),
                                static_cast<long long>(r->periods));
        }
        // The phasors' reference frequency: the sea stage's common columns follow the measured
        // dither frequency, the plain fit's are at f0.
        const double f_fit = sea ? ss.f_ref : f0;
        const double f_meas = f_fit + (theta_slope / theta).imag() / (2.0 * M_PI * cfg.dither_period_s);
        const double t_d = std::isnan(cfg.dither_start_s) ? e->t_start : cfg.dither_start_s;
        r->dither_frequency_hz = f_meas;
        const double w_fit = sea ? 2.0 * M_PI * ss.f_ref : s.w0;
        r->dither_phase_rad = wrap_pi(std::arg(theta) + 0.5 * M_PI - w_fit * (e->t_start - t_d));
        if (std::fabs(amplitude / cfg.dither_amplitude_rad - 1.0) > cfg.amplitude_tol)
            r->flags |= GYROCAL_FLAG_AMPLITUDE_OFF;
        if (std::fabs(f_meas / f0 - 1.0) > cfg.frequency_tol) r->flags |= GYROCAL_FLAG_FREQUENCY_OFF;

        if (!e->paper) {
            const double w_meas = 2.0 * M_PI * f_meas;
            // The gyro phasor is H(f_m) c i w Theta: a declared sampling aperture's response
            // at the measured dither frequency is divided out with the rate.
            const cplx kappa = gyrocal::has_aperture(cfg)
                                   ? 1.0 / (cplx(0.0, w_meas) * theta * gyrocal::aperture_response(cfg, f_meas))
                                   : 1.0 / (cplx(0.0, w_meas) * theta);
            const double kr = kappa.real(), ki = kappa.imag();
            auto quad = [&](double j0, double j1, double sigma2) {
                const double v = j0 * j0 * sol.cov_unit[0][0] + 2.0 * j0 * j1 * sol.cov_unit[0][1] +
                                 j1 * j1 * sol.cov_unit[1][1];
                return std::sqrt(std::fmax(v, 0.0) * sigma2);
            };
            if (sea) {
                // Each pass's couplings from its channels' phasors, composed with the first
                // pass's channels as lenders.
                auto read = [&](const gyrocal::SeaChannel *chs, double *c_out, double *q_out, double *cs_out,
                                double *qs_out) {
                    for (int c = 0; c < cfg.channels; ++c) {
                        const gyrocal::SeaChannel &ch = chs[c];
                        c_out[c] = kr * ch.pc + ki * ch.ps;
                        q_out[c] = -ki * ch.pc + kr * ch.ps;
                        auto qf = [&](double j0, double j1) {
                            const double v =
                                j0 * j0 * ch.cov[0][0] + 2.0 * j0 * j1 * ch.cov[0][1] + j1 * j1 * ch.cov[1][1];
                            return std::sqrt(std::fmax(v, 0.0));
                        };
                        cs_out[c] = qf(kr, ki);
                        qs_out[c] = qf(-ki, kr);
                    }
                    gyrocal::compose_references(cfg, chs, ss.ch, kappa, w_meas, c_out, q_out, cs_out, qs_out);
                };
                read(ss.ch, r->coupling, r->quadrature, r->coupling_std, r->quadrature_std);
                double c2[GYROCAL_MAX_CHANNELS], q2[GYROCAL_MAX_CHANNELS], cs2[GYROCAL_MAX_CHANNELS],
                    qs2[GYROCAL_MAX_CHANNELS];
                if (ss.n_lent > 0) read(ss.lent, c2, q2, cs2, qs2);
                for (int c = 0; c < cfg.channels; ++c) {
                    // The second pass where it halves the coupling's variance, or where only it
                    // kept a line beside f0 (docs/estimators.md, "Lent columns"); the bias stays
                    // the first pass's (a rate column carries the other's).
                    const bool second = ss.n_lent > 0 && (cs2[c] < r->coupling_std[c] * M_SQRT1_2 ||
                                                          (ss.lent[c].beside && !ss.ch[c].beside));
                    const gyrocal::SeaChannel &ch = second ? ss.lent[c] : ss.ch[c];
                    if (second)
                        r->coupling[c] = c2[c], r->quadrature[c] = q2[c], r->coupling_std[c] = cs2[c],
                        r->quadrature_std[c] = qs2[c];
                    r->noise_rad_s[c] = std::sqrt(ch.sigma2);
                    r->bias_rad_s[c] = ss.ch[c].bias;
                    // The lines are the channel's own search's (the first pass): in the second
                    // pass a line the lenders' columns explain is not searched for, though it
                    // is in the channel's motion.
                    const gyrocal::SeaChannel &own = ss.ch[c];
                    r->n_lines[c] = own.n_lines;
                    for (int l = 0; l < own.n_lines; ++l) r->lines_hz[c][l] = own.lines_hz[l];
                }
                r->samples_used = ss.samples_used;
                return GYROCAL_OK;
            }
            for (int c = 0; c < cfg.channels; ++c) {
                const double *x = sol.x[1 + c];
                const double pc = x[0] + x[2] * sol.ubar, ps = x[1] + x[3] * sol.ubar;
                r->coupling[c] = kr * pc + ki * ps;
                r->quadrature[c] = -ki * pc + kr * ps;
                const double sigma2 = sol.sigma2[1 + c];
                r->coupling_std[c] = quad(kr, ki, sigma2);
                r->quadrature_std[c] = quad(-ki, kr, sigma2);
                r->noise_rad_s[c] = std::sqrt(sigma2);
                double bias = 0.0, upow = 1.0;
                for (int p = 0; p < s.n_poly; ++p, upow *= sol.ubar) bias += x[s.poly_offset + p] * upow;
                r->bias_rad_s[c] = bias;
            }
            r->samples_used = e->regression.samples_committed();
            return GYROCAL_OK;
        }

        gyrocal::LockIn::Reading reading;
        e->lockin.read(reading);
        const double scale = 2.0 / (cfg.dither_amplitude_rad * s.w0);
        const double t_window = static_cast<double>(reading.samples) * s.dt;
        const double bandwidth = gyrocal::butter_noise_bandwidth(cfg.lpf_order, cfg.lpf_cutoff_hz);
        const double to_std = reading.settled ? 1.0 / std::sqrt(2.0 * bandwidth * t_window) : NAN;
        for (int c = 0; c < cfg.channels; ++c) {
            r->coupling[c] = scale * reading.mean[c];
            r->quadrature[c] = scale * reading.mean[GYROCAL_MAX_CHANNELS + c];
            r->coupling_std[c] = scale * reading.stdev[c] * to_std;
            r->quadrature_std[c] = scale * reading.stdev[GYROCAL_MAX_CHANNELS + c] * to_std;
        }
        if (gyrocal::has_aperture(cfg)) {
            // rho = c - i q read against the nominal reference is H(f0) times the coupling's:
            // divide it out (the lock-in's two outputs are taken as independent for the std).
            const cplx k = 1.0 / gyrocal::aperture_response(cfg, f0);
            const double kr = k.real(), ki = k.imag();
            for (int c = 0; c < cfg.channels; ++c) {
                const double cm = r->coupling[c], qm = r->quadrature[c];
                const double sc = r->coupling_std[c], sq = r->quadrature_std[c];
                r->coupling[c] = kr * cm + ki * qm;
                r->quadrature[c] = -ki * cm + kr * qm;
                r->coupling_std[c] = std::sqrt(kr * kr * sc * sc + ki * ki * sq * sq);
                r->quadrature_std[c] = std::sqrt(ki * ki * sc * sc + kr * kr * sq * sq);
            }
        }
        r->samples_used = reading.samples;
        if (!reading.settled) r->flags |= GYROCAL_FLAG_NOT_SETTLED;
        return GYROCAL_OK;
    });
}

int64_t gyrocal_estimator_samples(const gyrocal_estimator *e) { return e ? e->n_total : 0; }

void gyrocal_estimator_reset(gyrocal_estimator *e) {
    if (e) estimator_reset(*e);
}

void gyrocal_estimator_destroy(gyrocal_estimator *e) { delete e; }

const char *gyrocal_estimator_last_error(const gyrocal_estimator *e) {
    // NULL: the handle of a failed create, so its message (the same rule for every handle).
    return e ? e->error.message : gyrocal_create_error();
}

}  // extern "C"

// The fields of the handle for the saved state (estimator_state.cpp). A field added to
// gyrocal_estimator must be added to EstimatorParts and to the blob there too, or a restored
// estimator would not resume bitwise; the size check below is the reminder (x86-64 Linux).
gyrocal::EstimatorParts gyrocal::estimator_parts(gyrocal_estimator &e) {
#if defined(__x86_64__) && defined(__linux__)
    static_assert(sizeof(gyrocal_estimator) == gyrocal::kSavedHandleSize,
                  "gyrocal_estimator changed: save/load the new field (estimator_state.cpp), then "
                  "update kSavedHandleSize");
#endif
    return {&e.error, &e.setup,   &e.clock, &e.regression, &e.lockin,      &e.spikes,      &e.sea_record, &e.lanes,
            &e.n_total, &e.t_first,    &e.t_start,     &e.n_nonfinite, &e.n_saturated, &e.n_spikes};
}

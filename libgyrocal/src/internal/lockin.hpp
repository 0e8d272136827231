// The paper's lock-in (docs/estimators.md, "Method paper"): mix with the nominal reference,
// Butterworth low-pass, average the output over whole periods after the filter has settled.
#pragma once

#include <cstdint>

#include "internal/estimator_setup.hpp"
#include "internal/state_io.hpp"

#include "internal/cpu_dispatch.hpp"

#if defined(__GNUC__)
#define GYROCAL_ALWAYS_INLINE inline __attribute__((always_inline))
#else
#define GYROCAL_ALWAYS_INLINE inline
#endif
#include "internal/butterworth.hpp"

namespace gyrocal {

constexpr int kLockInLanes = 2 * GYROCAL_MAX_CHANNELS;  // in-phase and quadrature per channel
// The six lanes are padded to eight so every per-lane array is one AVX-512 or two AVX vectors;
// the two extra lanes filter zeros and are never read back.
constexpr int kLockInPadded = 8;

class LockIn {
public:
    void configure(const EstimatorSetup &setup);
    void reset();

    // The dither angle's block sums, formed in the same loop as the filter (their add chain
    // then runs beside the filter's instead of in a pass of its own), in sample order: the
    // first block goes on from `open` for first_room samples, every later one starts from 0.0
    // and has `block` samples (the run never crosses a period end, where a block is cut).
    // sums[b] receives block b's sum, the last one's partial sum when the run ends inside it.
    struct AngleSums {
        const double *theta;  // the run's n angles, contiguous (rad)
        double open;          // the open block's sum so far (rad)
        int first_room;       // 1..block
        int block;            // D
        double *sums;         // room for n / block + 2 sums (rad)
    };

    // Hot path: n used samples; row i of the gyro values starts at gyro + row_stride i and
    // holds row_values (1 to 3) consecutive channel values (missing channels count as 0);
    // bad[i] != 0 for samples to hold over. The caller never lets a run cross a period end.
    void run(int n, const double *gyro, int row_stride, int row_values, const unsigned char *bad,
             const AngleSums &angle);

    // The owner calls this when a period ends; next_start_m is the first used-sample index of
    // the next period and next_index that period's number.
    void close_period(int64_t next_index, int64_t next_start_m);
    // t_start - t_d (s): the reference phase at t_start is w0 times this; known once the
    // first sample has come.
    void set_phase_offset(double offset_s);

    struct Reading {
        bool settled = false;
        int64_t samples = 0;          // samples in the read-out window
        double mean[kLockInLanes];    // w1 per lane (or the latest output if not settled)
        double stdev[kLockInLanes];   // sample standard deviation of the output in the window
    };
    void read(Reading &out) const;

    // Saved state (estimator_state.cpp): every mutable field below; the filter coefficients,
    // window start and reference step come from configure() on load. load() also checks the
    // state against the regression's clock (period number, its first used sample, used
    // samples so far) and refuses (false, message in r) one that disagrees.
    void save(StateWriter &w) const;
    bool load(StateReader &r, int64_t period_index, int64_t period_start_m, int64_t used);

private:
    template <int Sections>
    void run_body(int n, const double *gyro, int row_stride, int row_values,
                  const unsigned char *bad, const AngleSums &angle);
    template <int Sections>
    void run_sections(int n, const double *gyro, int row_stride, int row_values,
                  const unsigned char *bad, const AngleSums &angle);
#if GYROCAL_HAVE_DISPATCH
    template <int Sections>
    void run_sections_avx2(int n, const double *gyro, int row_stride, int row_values,
                  const unsigned char *bad, const AngleSums &angle);
    template <int Sections, bool Odd>
    void run_sections_avx512(int n, const double *gyro, int row_stride, int row_values,
                  const unsigned char *bad, const AngleSums &angle);
#endif
    double reference_phase(int64_t count) const;
    void advance_reference(int64_t count, double sc, double ss, double &rc, double &rs) const;
    // Sets the reference to sample m exactly; period_start_m is the current period's start.
    void anchor_reference(int64_t m, int64_t period_start_m);

    const EstimatorSetup *setup_ = nullptr;
    // Butterworth sections (scipy's sos rows) and the recurrence state per section and lane.
    // The state is kept as (y, p, z2) after sample n: y_n the section's output, z2_n scipy's
    // second state, p_n = b1 x_n + z2_{n-1} (so scipy's first state is z1_n = p_n - a1 y_n).
    // Then y_{n+1} = (b0 x_{n+1} + p_n) - a1 y_n has a single multiply-add on the loop-carried
    // chain instead of two (docs/estimators.md, "Method paper").
    int sections_ = 0;
    bool odd_ = false;  // odd order with the exact zeros a2[0] = 0 and b2[last] = 0
    double b0_[kButterMaxSections], b1_[kButterMaxSections], b2_[kButterMaxSections];
    double a1_[kButterMaxSections], a2_[kButterMaxSections];
    alignas(64) double y_[kButterMaxSections][kLockInPadded];
    alignas(64) double p_[kButterMaxSections][kLockInPadded];
    alignas(64) double z2_[kButterMaxSections][kLockInPadded];
    int64_t window_first_period_ = 0;  // k_e
    double phase_offset_ = 0.0;        // t_start - t_d, s
    int64_t current_start_m_ = 0;      // first used-sample index of the current period
    double step_cos_ = 1.0, step_sin_ = 0.0;
    double ref_cos_ = 1.0, ref_sin_ = 0.0;
    alignas(64) double held_[kLockInPadded];
    alignas(64) double last_[kLockInPadded];
    // Current period's window sums, shifted by the period's first output for accuracy.
    bool window_active_ = false;
    int64_t period_count_ = 0;
    alignas(64) double shift_[kLockInPadded];
    alignas(64) double sum_[kLockInPadded];
    alignas(64) double sum2_[kLockInPadded];
    // Window so far: count, mean and sum of squared deviations (combined period by period).
    int64_t window_count_ = 0;
    double window_mean_[kLockInLanes];
    double window_m2_[kLockInLanes];
};

}  // namespace gyrocal

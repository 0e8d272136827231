// Estimator configuration: defaults, validation and derived layout.
#include <cmath>
#include <cstddef>
#include <cstring>

#include "internal/estimator_setup.hpp"
#include "internal/sea_solver.hpp"  // SeaSolver::capacity_blocks: the allocation bounded here

namespace gyrocal {

gyrocal_status make_setup(const gyrocal_estimator_config &in, EstimatorSetup &s, ErrorSlot &slot) {
    // A caller built against an older 0.x header passes the shorter struct it knew: its
    // fields are read and the later ones take their defaults (no prior; instantaneous rates).
    constexpr size_t kBeforeReferences = offsetof(gyrocal_estimator_config, coupling_prior);
    constexpr size_t kBeforeAperture = offsetof(gyrocal_estimator_config, gyro_aperture_s);
    if (in.struct_size != sizeof(gyrocal_estimator_config) && in.struct_size != kBeforeReferences &&
        in.struct_size != kBeforeAperture)
        return slot.set(GYROCAL_E_INVALID_ARG,
                        "config.struct_size is %zu, expected %zu: initialise the config with "
                        "gyrocal_estimator_config_init()",
                        in.struct_size, sizeof(gyrocal_estimator_config));
    gyrocal_estimator_config c;
    std::memset(&c, 0, sizeof c);
    std::memcpy(&c, &in, in.struct_size);  // a byte copy: the method field is checked as an int below
    c.struct_size = sizeof c;
    auto positive = [](double v) { return std::isfinite(v) && v > 0.0; };
    if (!positive(c.sample_rate_hz))
        return slot.set(GYROCAL_E_INVALID_ARG, "config.sample_rate_hz %g is not a positive number",
                        c.sample_rate_hz);
    if (c.channels < 1 || c.channels > GYROCAL_MAX_CHANNELS)
        return slot.set(GYROCAL_E_INVALID_ARG, "config.channels %d is outside 1..%d", c.channels,
                        GYROCAL_MAX_CHANNELS);
    if (!positive(c.dither_amplitude_rad))
        return slot.set(GYROCAL_E_INVALID_ARG, "config.dither_amplitude_rad %g is not positive",
                        c.dither_amplitude_rad);
    if (!positive(c.dither_period_s))
        return slot.set(GYROCAL_E_INVALID_ARG, "config.dither_period_s %g is not positive",
                        c.dither_period_s);
    // Read the enum's bits as an int: C callers may store any int there, and loading an
    // out-of-range value as the enum type would be undefined behaviour in C++.
    int method = 0;
    static_assert(sizeof method == sizeof c.method, "gyrocal_method is int-sized");
    std::memcpy(&method, &in.method, sizeof method);
    if (method != GYROCAL_METHOD_LS && method != GYROCAL_METHOD_PAPER)
        return slot.set(GYROCAL_E_INVALID_ARG, "config.method %d is neither LS nor PAPER", method);
    if (!(std::isfinite(c.settle_s) && c.settle_s >= 0.0))
        return slot.set(GYROCAL_E_INVALID_ARG, "config.settle_s %g is not >= 0", c.settle_s);
    if (std::isinf(c.dither_start_s))
        return slot.set(GYROCAL_E_INVALID_ARG, "config.dither_start_s is infinite");
    const double f0 = 1.0 / c.dither_period_s;
    const double nyquist = 0.5 * c.sample_rate_hz;
    if (!(c.dither_period_s * c.sample_rate_hz >= 8.0))
        return slot.set(GYROCAL_E_INVALID_ARG,
                        "config: %g samples per dither period; at least 8 are needed",
                        c.dither_period_s * c.sample_rate_hz);
    if (c.lpf_order < 1 || c.lpf_order > GYROCAL_BUTTER_MAX_ORDER)
        return slot.set(GYROCAL_E_INVALID_ARG, "config.lpf_order %d is outside 1..%d", c.lpf_order,
                        GYROCAL_BUTTER_MAX_ORDER);
    if (c.lpf_cutoff_hz == 0.0) c.lpf_cutoff_hz = f0 / 10.0;
    if (!(positive(c.lpf_cutoff_hz) && c.lpf_cutoff_hz < nyquist))
        return slot.set(GYROCAL_E_INVALID_ARG, "config.lpf_cutoff_hz %g is outside (0, %g)",
                        c.lpf_cutoff_hz, nyquist);
    if (std::isnan(c.lpf_settle_s))
        c.lpf_settle_s = 5.0 / (2.0 * M_PI * c.lpf_cutoff_hz * std::sin(M_PI / (2.0 * c.lpf_order)));
    if (!(std::isfinite(c.lpf_settle_s) && c.lpf_settle_s >= 0.0))
        return slot.set(GYROCAL_E_INVALID_ARG, "config.lpf_settle_s %g is not >= 0", c.lpf_settle_s);
    if (c.harmonics < 1 || c.harmonics > kMaxHarmonics)
        return slot.set(GYROCAL_E_INVALID_ARG, "config.harmonics %d is outside 1..%d", c.harmonics,
                        kMaxHarmonics);
    if (c.drift_order < 0 || c.drift_order > 2)
        return slot.set(GYROCAL_E_INVALID_ARG, "config.drift_order %d is outside 0..2", c.drift_order);
    if (c.n_disturbances < 0 || c.n_disturbances > GYROCAL_MAX_DISTURBANCES)
        return slot.set(GYROCAL_E_INVALID_ARG, "config.n_disturbances %d is outside 0..%d",
                        c.n_disturbances, GYROCAL_MAX_DISTURBANCES);
    for (int j = 0; j < c.n_disturbances; ++j)
        if (!(positive(c.disturbance_hz[j]) && c.disturbance_hz[j] < nyquist))
            return slot.set(GYROCAL_E_INVALID_ARG, "config.disturbance_hz[%d] %g is outside (0, %g)", j,
                            c.disturbance_hz[j], nyquist);
    if (c.disturbance_sidebands < 0 || c.disturbance_sidebands > 3)
        return slot.set(GYROCAL_E_INVALID_ARG, "config.disturbance_sidebands %d is outside 0..3",
                        c.disturbance_sidebands);
    if (c.taper_periods < 0 || c.taper_periods > 8)
        return slot.set(GYROCAL_E_INVALID_ARG, "config.taper_periods %d is outside 0..8", c.taper_periods);
    if (!positive(c.block_s))
        return slot.set(GYROCAL_E_INVALID_ARG, "config.block_s %g is not a positive number", c.block_s);
    if (!(std::isfinite(c.saturation_rad_s) && c.saturation_rad_s >= 0.0))
        return slot.set(GYROCAL_E_INVALID_ARG, "config.saturation_rad_s %g is not >= 0",
                        c.saturation_rad_s);
    if (!positive(c.amplitude_tol) || !positive(c.frequency_tol))
        return slot.set(GYROCAL_E_INVALID_ARG, "config.amplitude_tol / frequency_tol must be > 0");
    if (c.min_periods < 2)
        return slot.set(GYROCAL_E_INVALID_ARG, "config.min_periods %d is below 2", c.min_periods);
    if (c.kinematic_regressors != 0 && c.kinematic_regressors != 1)
        return slot.set(GYROCAL_E_INVALID_ARG, "config.kinematic_regressors %d is neither 0 nor 1",
                        c.kinematic_regressors);
    if (c.max_lines < 0 || c.max_lines > GYROCAL_MAX_FOUND_LINES)
        return slot.set(GYROCAL_E_INVALID_ARG, "config.max_lines %d is outside 0..%d", c.max_lines,
                        GYROCAL_MAX_FOUND_LINES);
    if (!(c.line_false_alarm > 0.0 && c.line_false_alarm < 1.0))
        return slot.set(GYROCAL_E_INVALID_ARG, "config.line_false_alarm %g is outside (0, 1)",
                        c.line_false_alarm);
    // The sea stage's workspace is sized from max_record_s at create (and at state load, from
    // the blob): a bound here keeps a mistyped config or a crafted blob from asking for more
    // memory than any calibration record needs.
    if (!(positive(c.max_record_s) && c.max_record_s <= GYROCAL_MAX_RECORD_S))
        return slot.set(GYROCAL_E_INVALID_ARG,
                        "config.max_record_s %g s is outside (0, %g] s (GYROCAL_MAX_RECORD_S)",
                        c.max_record_s, GYROCAL_MAX_RECORD_S);
    if (!(c.max_record_s * c.sample_rate_hz <= 1e9))
        return slot.set(GYROCAL_E_INVALID_ARG,
                        "config.max_record_s %g s is %g samples at %g Hz; at most 1e9",
                        c.max_record_s, c.max_record_s * c.sample_rate_hz, c.sample_rate_hz);
    for (int j = 0; j < GYROCAL_MAX_CHANNELS; ++j) {
        if (!std::isfinite(c.coupling_prior[j]))
            return slot.set(GYROCAL_E_INVALID_ARG, "config.coupling_prior[%d] %g is not finite", j,
                            c.coupling_prior[j]);
        if (!(std::isfinite(c.coupling_prior_std[j]) && c.coupling_prior_std[j] >= 0.0))
            return slot.set(GYROCAL_E_INVALID_ARG,
                            "config.coupling_prior_std[%d] %g is not a finite number >= 0", j,
                            c.coupling_prior_std[j]);
    }
    // The aperture's response is divided out at the dither frequency: within a quarter period
    // it is a correction (|sinc| >= 0.9); beyond, the declaration is a mistake (units?).
    const double quarter = 0.25 * c.dither_period_s;
    if (!(std::isfinite(c.gyro_aperture_s) && c.gyro_aperture_s >= 0.0 && c.gyro_aperture_s <= quarter))
        return slot.set(GYROCAL_E_INVALID_ARG,
                        "config.gyro_aperture_s %g s is outside [0, %g] s (a quarter dither period)",
                        c.gyro_aperture_s, quarter);
    if (!(std::isfinite(c.gyro_aperture_end_s) && std::fabs(c.gyro_aperture_end_s) <= quarter))
        return slot.set(GYROCAL_E_INVALID_ARG,
                        "config.gyro_aperture_end_s %g s is outside [-%g, %g] s (a quarter dither period)",
                        c.gyro_aperture_end_s, quarter, quarter);
    if (!(positive(c.time_tol) && c.time_tol < 0.5))
        return slot.set(GYROCAL_E_INVALID_ARG, "config.time_tol %g is outside (0, 0.5) samples",
                        c.time_tol);

    // Times become sample counts (int64) and periods become block layouts (int): keep both
    // far inside their ranges, so no conversion can overflow.
    constexpr double kMaxSamples = 4503599627370496.0;  // 2^52
    if (!(c.settle_s * c.sample_rate_hz <= kMaxSamples))
        return slot.set(GYROCAL_E_INVALID_ARG, "config.settle_s %g s is %g samples; at most 2^52",
                        c.settle_s, c.settle_s * c.sample_rate_hz);
    if (!(c.lpf_settle_s * c.sample_rate_hz <= kMaxSamples))
        return slot.set(GYROCAL_E_INVALID_ARG, "config.lpf_settle_s %g s is %g samples; at most 2^52",
                        c.lpf_settle_s, c.lpf_settle_s * c.sample_rate_hz);
    if (!(c.dither_period_s * c.sample_rate_hz <= 1e9))
        return slot.set(GYROCAL_E_INVALID_ARG,
                        "config.dither_period_s %g s is %g samples per period; at most 1e9",
                        c.dither_period_s, c.dither_period_s * c.sample_rate_hz);
    if (std::isfinite(c.dither_start_s) && !(std::fabs(c.dither_start_s) <= 1e15))
        return slot.set(GYROCAL_E_INVALID_ARG, "config.dither_start_s %g s is beyond 1e15 s",
                        c.dither_start_s);

    s.cfg = c;
    s.sea = c.method == GYROCAL_METHOD_LS && (c.kinematic_regressors != 0 || c.max_lines > 0);
    s.dt = 1.0 / c.sample_rate_hz;
    s.w0 = 2.0 * M_PI * f0;
    s.samples_per_period = c.sample_rate_hz * c.dither_period_s;
    s.settle_samples = static_cast<int64_t>(std::ceil(c.settle_s * c.sample_rate_hz - 1e-9));
    s.lpf_settle_samples = static_cast<int64_t>(std::ceil(c.lpf_settle_s * c.sample_rate_hz - 1e-9));

    // Disturbance lines and their sidebands, dropping those that would collide with the dither
    // line, its harmonics, DC or each other.
    s.n_lines = 0;
    const int S = c.disturbance_sidebands;
    for (int j = 0; j < c.n_disturbances; ++j) {
        for (int k = -S; k <= S; ++k) {
            const double f = std::fabs(c.disturbance_hz[j] + k * f0);  // -f is the line at f
            if (!(f > 0.0 && f < nyquist)) continue;
            bool keep = true;
            for (int h = 0; h <= c.harmonics && keep; ++h)
                if (std::fabs(f - h * f0) < 0.05 * f0) keep = false;
            for (int l = 0; l < s.n_lines && keep; ++l)
                if (std::fabs(f - s.line_hz[l]) < 0.01 * f0) keep = false;
            if (keep) s.line_hz[s.n_lines++] = f;
        }
    }
    s.n_harmonic_pairs = c.harmonics - 1;
    s.n_poly = c.drift_order + 1;
    s.poly_offset = 4 + 2 * s.n_harmonic_pairs;
    s.n_regressors = s.poly_offset + s.n_poly + 2 * s.n_lines;

    double f_max = c.harmonics * f0;
    for (int l = 0; l < s.n_lines; ++l) f_max = std::fmax(f_max, s.line_hz[l]);
    // At most block_s (default 0.1 s): the block sums decimate the data with a boxcar, which
    // lets content near multiples of the block rate alias onto the regressors; a 10 Hz block
    // rate keeps the azimuth lock's control error (0.5-5 Hz) and slow vibration clear of that.
    const double block_s = std::fmin(std::fmin(c.dither_period_s / 40.0, 1.0 / (8.0 * f_max)), c.block_s);
    s.block_length = static_cast<int>(std::fmax(1.0, std::floor(c.sample_rate_hz * block_s + 1e-9)));
    // The taper keeps the blocks of a few periods: bound what create allocates for them.
    const double blocks_per_period = std::ceil(s.samples_per_period / s.block_length);
    if (blocks_per_period > kMaxBlocksPerPeriod)
        return slot.set(GYROCAL_E_INVALID_ARG,
                        "config: %g blocks of %d samples per dither period (%g s at %g Hz, highest "
                        "regressor %g Hz); at most %d: use a shorter period, a lower sample rate or "
                        "no disturbance line this high",
                        blocks_per_period, s.block_length, c.dither_period_s, c.sample_rate_hz, f_max,
                        kMaxBlocksPerPeriod);
    if (s.sea) {
        const int64_t blocks = SeaSolver::capacity_blocks(s);  // what create will allocate
        if (blocks > GYROCAL_MAX_RECORD_BLOCKS)
            return slot.set(GYROCAL_E_INVALID_ARG,
                            "config.max_record_s %g s needs a sea record of %lld blocks of %d "
                            "samples; at most %d (GYROCAL_MAX_RECORD_BLOCKS, about 1 GB): use a "
                            "shorter max_record_s",
                            c.max_record_s, static_cast<long long>(blocks), s.block_length,
                            GYROCAL_MAX_RECORD_BLOCKS);
    }
    return GYROCAL_OK;
}

}  // namespace gyrocal

extern "C" void gyrocal_estimator_config_init(gyrocal_estimator_config *cfg) {
    if (!cfg) return;
    std::memset(cfg, 0, sizeof *cfg);
    cfg->struct_size = sizeof *cfg;
    cfg->channels = 3;
    cfg->method = GYROCAL_METHOD_LS;
    cfg->settle_s = 20.0;
    cfg->dither_start_s = NAN;
    cfg->lpf_order = 3;
    cfg->lpf_cutoff_hz = 0.0;
    cfg->lpf_settle_s = NAN;
    cfg->harmonics = 3;
    cfg->drift_order = 1;
    cfg->disturbance_sidebands = 3;
    cfg->taper_periods = 3;
    cfg->block_s = 0.1;
    cfg->amplitude_tol = 0.1;
    cfg->frequency_tol = 0.01;
    cfg->min_periods = 10;
    cfg->time_tol = 0.25;
    cfg->kinematic_regressors = 1;
    cfg->max_lines = 16;
    cfg->line_false_alarm = 0.01;
    cfg->max_record_s = 1800.0;
}

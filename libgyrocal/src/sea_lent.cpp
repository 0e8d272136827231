// The ls estimator at sea, second pass (docs/estimators.md, "Lent columns").
//
// A ship line is one motion every gyro sees: the vertical gyro senses a heading line with unit
// gain, a horizontal gyro only through its misalignment to the vertical and the earth rate
// turned by the heading (some 1e-4 of it). Where such a line lies a bin or two from f0, the
// horizontal gyro's own search places it in its weak data among the platform's roll lines,
// and the misplaced line takes the coupling's variance (sea_lines seed 37 east: sigma 5.4"
// against a bound of 0.063"). The other channels' rates and angles, each less its dither line,
// explain that content at every frequency with two coefficients: so every channel is fitted
// again with them as base columns, the line search running on what they leave, and the
// coefficients are composed as the references' are. The caller (estimator.cpp) takes the
// second pass per channel only where it halves the coupling's variance.
#include <cmath>

#include "internal/sea_solver.hpp"

namespace gyrocal {

void SeaSolver::second_pass(const SeaRecord &rec, int64_t nb, int64_t B, SeaSolution &out) {
    // Lenders: every channel with white noise, its columns from its first-pass design (before
    // any references of its own). One without a prior is composed with its own estimate.
    const size_t n = static_cast<size_t>(cap_);
    if (!(std::abs(out.theta) > 0.0) || nch_ < 2) return;  // (one channel: nobody to lend to)
    int n_lenders = 0;
    for (int j = 0; j < nch_; ++j) {
        lenders_[j] = false;
        if (!(floor_[nch_ + j] > 0.0)) continue;
        double *rate = lend_.data() + static_cast<size_t>(2 * j) * n;
        if (!lend_columns(rec, j, rate, rate + n, lend_pc_[j], lend_ps_[j], floor_[kLentIds + 2 * j + 1])) return;
        floor_[kLentIds + 2 * j] = floor_[nch_ + j];
        lenders_[j] = true;
        ++n_lenders;
    }
    if (n_lenders == 0) return;
    // The second pass writes out.ch; the first pass's result stays there.
    SeaChannel first[GYROCAL_MAX_CHANNELS];
    for (int i = 0; i < nch_; ++i) first[i] = out.ch[i];
    ErrorSlot quiet;
    const bool ok = fit_channels(rec, nb, B, true, out, quiet) == GYROCAL_OK;
    for (int i = 0; i < nch_; ++i) {
        if (ok) out.lent[i] = out.ch[i];
        out.ch[i] = first[i];
    }
    out.n_lent = ok ? nch_ : 0;
}

}  // namespace gyrocal

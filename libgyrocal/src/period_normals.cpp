// The normals (period_normals.hpp): one period's A and b at its close.
#include <algorithm>
#include <cstring>

#include "internal/period_normals.hpp"
#include "internal/period_sums.hpp"

namespace gyrocal {

void PeriodNormals::configure(const EstimatorSetup &setup, BlockRegressors &regressors,
                              const PeriodMaps &maps, int n_series, bool need_noise) {
    setup_ = &setup;
    regressors_ = &regressors;
    maps_ = &maps;
    n_series_ = n_series;
    need_noise_ = need_noise;
    P_ = setup.n_regressors;
}

void PeriodNormals::reset() {
    periods_ = 0;
    samples_committed_ = 0;
    std::memset(a_, 0, sizeof a_);
    std::memset(b_, 0, sizeof b_);
}

void PeriodNormals::start_period(const PeriodClock &clock) {
    const int64_t period_start = clock.period_start();
    const int n_freq = regressors_->n_freq();
    // The period's local regressors depend only on its length: built once per length.
    local_cur_ = &regressors_->local_normal(clock.period_length());
    if (clock.period_index() % kMapAnchor == 0) {
        map_cur_ = maps_->map(period_start);
    } else {
        map_cur_.uk = static_cast<double>(period_start) / setup_->samples_per_period;
        for (int f = 0; f < n_freq; ++f) {
            const double c = map_cur_.c[f], sn = map_cur_.s[f];
            map_cur_.c[f] = c * step_c_[f] - sn * step_s_[f];
            map_cur_.s[f] = c * step_s_[f] + sn * step_c_[f];
        }
    }
    // The next period's map advances this one by its length.
    for (int f = 0; f < n_freq; ++f) {
        step_c_[f] = local_cur_->step_c[f];
        step_s_[f] = local_cur_->step_s[f];
    }
    std::memset(ah_period_, 0, sizeof ah_period_);
    std::memset(ah2_period_, 0, sizeof ah2_period_);
    period_samples_ = 0;
    period_dropped_ = 0;
}

// Takes the current period's dropped blocks out of a_ and of the noise rows (rare).
void PeriodNormals::downdate_dropped(const PeriodClock &clock, const PeriodStore &blocks) {
    const EstimatorSetup &s = *setup_;
    const int P = P_;
    const int64_t period_start = clock.period_start(), period_length = clock.period_length();
    for (int j = 0; j < blocks.n_blocks; ++j) {
        if (!blocks.bad[static_cast<size_t>(j)]) continue;
        const int64_t offset = static_cast<int64_t>(j) * s.block_length;
        const int L = static_cast<int>(std::min<int64_t>(s.block_length, period_length - offset));
        const int64_t start = period_start + offset;
        BlockRegressors::cplx phase[kMaxFrequencies];
        regressors_->phases(start, phase);
        double r[kMaxRegressors];
        regressors_->block_regressors(phase, static_cast<double>(start) / s.samples_per_period, L, r);
        const double w = 1.0 / static_cast<double>(L);
        for (int i = 0; i < P; ++i) {
            const double ri = r[i] * w;
            for (int q = i; q < P; ++q) {
                const double v = ri * r[q];
                a_[i * P + q] -= v;
                if (q != i) a_[q * P + i] -= v;
            }
        }
        if (!need_noise_) continue;
        const double h = period_window(offset, L, period_length);
        for (int f = 0; f < 2; ++f) {
            const double hr = h * r[f] * w;
            for (int i = 0; i < P; ++i) ah_period_[f][i] -= hr * r[i];
            ah2_period_[f][0] -= h * hr * r[0];
            ah2_period_[f][1] -= h * hr * r[1];
        }
    }
}

// The period's A_k and b_k (and noise rows) into the sums, then it counts as complete.
void PeriodNormals::close_period(const PeriodClock &clock, const PeriodStore &blocks, NoiseLevels &noise) {
    const int P = P_;
    const int S = regressors_->stride();
    const BlockRegressors::LocalNormal &loc = *local_cur_;
    const PeriodMap &t = map_cur_;
    // A_k = T_k A_loc T_k^T: O(P^2) per period instead of O(P^2) per block, by row operations
    // (T_k A_loc) and then column operations along each row (. T_k^T), both only over the
    // block upper triangle (A_k is symmetric; solve() mirrors it); then the dropped blocks
    // come back out.
    double *m = scratch_;
    maps_->apply<false, true>(t, loc.a.data(), m, P, P);
    maps_->right_upper(t, m, a_);
    if (period_dropped_ > 0) downdate_dropped(clock, blocks);
    // The data side: b_k = T_k sum_j r_loc_j y_j over the kept blocks (a dropped block's means
    // are 0), and (with the noise) its Hann-windowed F rows Rot sum_j h_j r_loc_j[F] y_j.
    alignas(32) double bl[kMaxSeries * (kMaxRegressors + 8)];
    period_sums(n_series_, loc.c.data(), S, blocks.y.data(), blocks.n_blocks, bl);
    if (!need_noise_) {
        for (int k = 0; k < n_series_; ++k) maps_->apply<true>(t, bl + k * S, b_[k], 1, 1);
        commit();
        return;
    }
    // The noise rows: F rows of T_k AH_loc T_k^T = Rot (AH_loc[F,:] T_k^T), and Rot AH2 Rot^T.
    const double r0[2][2] = {{t.c[0], -t.s[0]}, {t.s[0], t.c[0]}};  // the f0 rotation
    {
        double right[2][kMaxRegressors];
        for (int f = 0; f < 2; ++f) maps_->apply<false>(t, loc.ah.data() + f * P, right[f], 1, 1);
        for (int f = 0; f < 2; ++f)
            for (int i = 0; i < P; ++i) ah_period_[f][i] += r0[f][0] * right[0][i] + r0[f][1] * right[1][i];
        for (int f = 0; f < 2; ++f)
            for (int g = 0; g < 2; ++g) {
                double acc = 0.0;
                for (int q = 0; q < 2; ++q)
                    for (int p = 0; p < 2; ++p) acc += r0[f][q] * loc.ah2[2 * q + p] * r0[g][p];
                ah2_period_[f][g] += acc;
            }
    }
    double bh[kMaxSeries][2];
    for (int k = 0; k < n_series_; ++k) {
        const double *v = bl + k * S;
        maps_->apply<true>(t, v, b_[k], 1, 1);
        for (int f = 0; f < 2; ++f) bh[k][f] = r0[f][0] * v[P] + r0[f][1] * v[P + 1];
    }

    noise.add_period(ah_period_, ah2_period_, bh);
    commit();
}

}  // namespace gyrocal

// The regression's and the period clock's saved state (regression_state.hpp). Written in this
// order, read back in the same order. Only the used parts of the fixed arrays are written (P
// regressors, n_series series, n_freq frequencies, the blocks a period store holds, the
// batches a noise level keeps); what configure() derives (the layout, the frequencies, the
// workspace, setup_) is the fresh regression's own.
#include <algorithm>
#include <cmath>

#include "internal/regression_state.hpp"

namespace gyrocal {

void RegressionState::save(const Regression &g, const PeriodClock &c, StateWriter &w) {
    const BlockRegressors &x = g.regressors_;
    const PeriodNormals &n = g.normals_;
    const int P = n.P_;
    const size_t nf = static_cast<size_t>(x.n_freq_);
    for (const BlockRegressors::Kernel &k : x.kernels_) w.put(k.length);
    for (const BlockRegressors::LocalNormal &l : x.local_) w.put(l.length);
    w.put(x.local_next_);
    w.put(static_cast<int>(n.local_cur_ - x.local_));
    w.put(n.map_cur_.uk);
    w.put_array(n.map_cur_.c, nf);
    w.put_array(n.map_cur_.s, nf);
    w.put_array(n.step_c_, nf);
    w.put_array(n.step_s_, nf);
    w.put(c.period_start_);
    w.put(c.period_length_);
    w.put(c.m_);
    w.put(c.period_index_);
    w.put(c.period_end_);
    w.put(c.block_start_);
    w.put(c.block_end_);
    w.put(c.block_index_);
    w.put_array(g.block_sum_, kMaxSeries);
    w.put(c.block_count_);
    w.put_bool(g.block_bad_);
    for (int f = 0; f < 2; ++f) w.put_array(n.ah_period_[f], static_cast<size_t>(P));
    w.put_array(&n.ah2_period_[0][0], 4);
    w.put(n.period_samples_);
    w.put(n.period_dropped_);
    w.put(n.periods_);
    w.put(n.samples_committed_);
    w.put_array(n.a_, static_cast<size_t>(P) * static_cast<size_t>(P));
    for (int k = 0; k < g.n_series_; ++k) w.put_array(n.b_[k], static_cast<size_t>(P));
    for (const NoiseLevels::Level &level : g.noise_.levels_) {
        w.put(level.periods_in_part);
        w.put(level.batches);
        // An empty part is all zeros (reset() and every completed batch clear it).
        if (level.periods_in_part > 0) {
            for (int f = 0; f < 2; ++f) w.put_array(level.a_part[f], static_cast<size_t>(P));
            w.put_array(&level.a2_part[0][0], 4);
            for (int k = 0; k < g.n_series_; ++k) w.put_array(level.b_part[k], 2);
        }
        if (!g.need_noise_) continue;
        const size_t nb = static_cast<size_t>(std::min<int64_t>(level.batches, kBatchesKept));
        w.put_vector(level.a_kept, nb * static_cast<size_t>(2 * P));
        w.put_vector(level.a2_kept, nb * 4);
        w.put_vector(level.b_kept, nb * static_cast<size_t>(2 * g.n_series_));
    }
    auto store = [&](const PeriodStore &p) {
        w.put(p.n_blocks);
        w.put(p.start);
        w.put(p.length);
        w.put_vector(p.y, static_cast<size_t>(p.n_blocks) * static_cast<size_t>(g.n_series_));
        w.put_vector(p.bad, static_cast<size_t>(p.n_blocks));
    };
    const TaperStore &t = g.taper_;
    store(t.current_);
    for (const PeriodStore &p : t.first_) store(p);
    for (const PeriodStore &p : t.ring_) store(p);
}

bool RegressionState::load_store(StateReader &r, PeriodStore &p, int n_series) {
    r.get(p.n_blocks);
    r.get(p.start);
    r.get(p.length);
    if (!r.ok()) return false;
    const size_t max_blocks = p.bad.size();
    if (p.n_blocks < 0 || static_cast<size_t>(p.n_blocks) > max_blocks)
        return r.fail("regression: a period store's block count is out of range");
    size_t n = 0;
    const size_t nb = static_cast<size_t>(p.n_blocks);
    if (!r.get_vector(p.y, nb * static_cast<size_t>(n_series), n, "regression: period store data too long"))
        return false;
    if (n != nb * static_cast<size_t>(n_series)) return r.fail("regression: period store data length");
    if (!r.get_vector(p.bad, nb, n, "regression: period store flags too long")) return false;
    if (n != nb) return r.fail("regression: period store flags length");
    return true;
}

bool RegressionState::load(Regression &g, PeriodClock &c, StateReader &r) {
    BlockRegressors &x = g.regressors_;
    PeriodNormals &n = g.normals_;
    TaperStore &t = g.taper_;
    const int P = n.P_;
    const int n_series = g.n_series_;
    const bool need_noise = g.need_noise_;
    const size_t nf = static_cast<size_t>(x.n_freq_);
    const double n0 = g.setup_->samples_per_period;
    const int64_t D = g.setup_->block_length;
    const int64_t max_period = static_cast<int64_t>(std::ceil(n0)) + 1;
    int kernel_length[3], local_cur = -1;
    int64_t local_length[2];
    for (int &l : kernel_length) r.get(l);
    for (int64_t &l : local_length) r.get(l);
    r.get(x.local_next_);
    r.get(local_cur);
    r.get(n.map_cur_.uk);
    r.get_array(n.map_cur_.c, nf);
    r.get_array(n.map_cur_.s, nf);
    r.get_array(n.step_c_, nf);
    r.get_array(n.step_s_, nf);
    r.get(c.period_start_);
    r.get(c.period_length_);
    r.get(c.m_);
    r.get(c.period_index_);
    r.get(c.period_end_);
    r.get(c.block_start_);
    r.get(c.block_end_);
    r.get(c.block_index_);
    r.get_array(g.block_sum_, kMaxSeries);
    r.get(c.block_count_);
    r.get_bool(g.block_bad_);
    for (int f = 0; f < 2; ++f) r.get_array(n.ah_period_[f], static_cast<size_t>(P));
    r.get_array(&n.ah2_period_[0][0], 4);
    r.get(n.period_samples_);
    r.get(n.period_dropped_);
    r.get(n.periods_);
    r.get(n.samples_committed_);
    r.get_array(n.a_, static_cast<size_t>(P) * static_cast<size_t>(P));
    for (int k = 0; k < n_series; ++k) r.get_array(n.b_[k], static_cast<size_t>(P));
    if (!r.ok()) return false;

    if (const char *what = c.check(n.periods_, t.max_blocks())) return r.fail(what);
    const int64_t periods = n.periods_;
    if (n.period_dropped_ < 0 || n.period_dropped_ > c.block_index_ || n.period_samples_ < 0 ||
        n.period_samples_ > c.block_start_ - c.period_start_ || n.samples_committed_ < 0 ||
        n.samples_committed_ > c.period_start_)
        return r.fail("regression: period sample counts out of range");
    if (x.local_next_ < 0 || x.local_next_ > 1 || local_cur < 0 || local_cur > 1 ||
        local_length[local_cur] != c.period_length_)
        return r.fail("regression: local normal table index out of range");
    for (int64_t l : local_length)
        if (l != -1 && (l < 1 || l > max_period)) return r.fail("regression: local normal length out of range");
    for (int l : kernel_length)
        if (l != -1 && (l < 1 || l > D)) return r.fail("regression: kernel length out of range");

    for (int l = 0; l < kNoiseLevels; ++l) {
        NoiseLevels::Level &level = g.noise_.levels_[l];
        r.get(level.periods_in_part);
        r.get(level.batches);
        if (!r.ok()) return false;
        // Level l holds the periods since its last complete batch of 2^l (add_period).
        const int64_t in_part = need_noise && l > 0 ? ((periods >> (l - 1)) & 1) << (l - 1) : 0;
        const int64_t batches = need_noise ? periods >> l : 0;
        if (level.periods_in_part != in_part || level.batches != batches)
            return r.fail("regression: noise batch counts disagree with the period count");
        if (level.periods_in_part > 0) {
            for (int f = 0; f < 2; ++f) r.get_array(level.a_part[f], static_cast<size_t>(P));
            r.get_array(&level.a2_part[0][0], 4);
            for (int s = 0; s < n_series; ++s) r.get_array(level.b_part[s], 2);
        }
        if (!need_noise) continue;
        const size_t nb = static_cast<size_t>(std::min<int64_t>(level.batches, kBatchesKept));
        size_t got = 0;
        const size_t na = nb * static_cast<size_t>(2 * P), na2 = nb * 4, nbk = nb * static_cast<size_t>(2 * n_series);
        if (!r.get_vector(level.a_kept, na, got, "regression: noise batch rows too long") || got != na ||
            !r.get_vector(level.a2_kept, na2, got, "regression: noise batch rows too long") || got != na2 ||
            !r.get_vector(level.b_kept, nbk, got, "regression: noise batch rows too long") || got != nbk)
            return r.fail("regression: noise batch rows length");
    }

    if (!load_store(r, t.current_, n_series)) return false;
    if (t.current_.n_blocks != c.block_index_ || t.current_.start != c.period_start_ ||
        t.current_.length != c.period_length_)
        return r.fail("regression: the current period's store disagrees with its clock");
    for (PeriodStore &p : t.first_)
        if (!load_store(r, p, n_series)) return false;
    for (PeriodStore &p : t.ring_)
        if (!load_store(r, p, n_series)) return false;
    // The stores solve() reads (the first and the last taper complete periods) hold exactly
    // their period's blocks.
    const int taper = t.taper_;
    auto exact = [&](const PeriodStore &p, int64_t period) {
        const int64_t s0 = period == 0 ? 0 : round_half_away(static_cast<double>(period) * n0);
        const int64_t len = round_half_away(static_cast<double>(period + 1) * n0) - s0;
        return p.start == s0 && p.length == len && p.n_blocks == (len + D - 1) / D;
    };
    for (int64_t q = 0; q < std::min<int64_t>(periods, taper); ++q)
        if (!exact(t.first_[static_cast<size_t>(q)], q)) return r.fail("regression: a stored first period is off the period grid");
    for (int64_t q = std::max<int64_t>(0, periods - taper); q < periods; ++q)
        if (!exact(t.ring_[static_cast<size_t>(q % taper)], q)) return r.fail("regression: a stored last period is off the period grid");

    // The caches, rebuilt from their lengths: the tables first (filling them goes through
    // kernel()), then the kernel slots as they were.
    for (int i = 0; i < 2; ++i) {
        x.local_[i].length = -1;
        x.local_[i].n_blocks = 0;
        if (local_length[i] != -1) x.fill_local(x.local_[i], local_length[i]);
    }
    n.local_cur_ = &x.local_[local_cur];
    for (int i = 0; i < 3; ++i) {
        x.kernels_[i].length = -1;
        if (kernel_length[i] != -1) x.kernel_sums(kernel_length[i], x.kernels_[i]);
    }
    return r.ok();
}

}  // namespace gyrocal

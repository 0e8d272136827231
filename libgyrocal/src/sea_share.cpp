// The ls estimator at sea, between the two stages: lines shared between channels
// (docs/estimators.md, "Lines shared between channels").
//
// A ship line is one motion, seen by every gyro, but with very different strengths: the
// vertical gyro senses a heading line with unit gain, a horizontal gyro only through its
// misalignment to the vertical (1e-4). A frequency is only as good as the channel that
// measures it: on sea_lines seed 59 the x gyro's own search put a heading line 1.2 Rayleigh
// bins above f0 at 0.05115 Hz, the vertical gyro at its true 0.05199 Hz, and the misplaced
// line took 25" (121 ppm, 8 sigma) of the x gyro's dither response. So each channel is offered
// the lines the others found, strongest first, and takes one only where its own data agree:
// - a line it found itself within the spacing distance takes the other channel's frequency
//   when that channel measured the line with the larger signal-to-noise ratio and the fit's
//   residual grows by less than the 99 % point of chi-square with one degree of freedom (a
//   different line of this channel, close to the other's, is kept where it is);
// - a line it did not find is added when the residual's periodogram at that frequency passes
//   the search's own test, with the multiplicity of the lines offered instead of the bins.
// A shared line keeps the other channel's frequency: it is not refined on the weak data, and it
// has no frequency-slope columns (u c, u s), which near f0 trade with the dither line and
// multiplied the coupling's variance (seed 60: the x gyro's sigma 2.9" -> 13" with them).
// Naively imposing the vertical gyro's lines on every channel instead was measured and broke
// the others (docs/accuracy.md).
#include <algorithm>
#include <cmath>
#include <cstring>

#include "internal/sea_solver.hpp"

namespace gyrocal {

namespace {

// The 99 % point of chi-square with one degree of freedom: a residual growth below it is
// consistent with the other channel's frequency being this channel's line.
constexpr double kShareChi2 = 6.634896601021214;

struct Offer {
    double snr, f;
};

}  // namespace

int SeaSolver::place_lines(int Pb, const ChannelDesign &dz, int from) {
    int col = Pb;
    for (int l = 0; l < from; ++l) col += dz.fixed[l] ? kFixedLineColumns : kLineColumns;
    const int first = col;
    int P = col;
    for (int l = from; l < dz.n_lines; ++l) P += dz.fixed[l] ? kFixedLineColumns : kLineColumns;
    for (int l = from; l < dz.n_lines; ++l) {
        const int count = dz.fixed[l] ? kFixedLineColumns : kLineColumns;
        line_columns(col, dz.lines[l], count);
        col += count;
    }
    set_column_products(first, P - first, P);
    return P;
}

double SeaSolver::weighted_rss(const SeaRecord &rec, const double *y, int P) {
    double *e = e_.data();
    residual(rec, y, P, e);
    double r = 0.0;
    for (int64_t b = 0; b < n_; ++b) r += v_[b] * e[b] * e[b];
    return r;
}

bool SeaSolver::line_significant(double f, const double *lines, int n_lines, double eta) {
    const size_t count = residual_periodogram(lines, n_lines);
    if (count == 0) return false;
    return line_power(s_.data(), f) > eta * background(f, count);
}

gyrocal_status SeaSolver::share_lines(const SeaRecord &rec, int64_t nb, int64_t B, SeaSolution &out,
                                      ErrorSlot &slot) {
    const auto &cfg = setup_->cfg;
    double *beta = beta_.data();
    for (int j = 0; j < nch_; ++j) stage1_[j] = design_[j];
    int64_t n_good = 0;
    for (int64_t b = 0; b < n_; ++b) n_good += rec_good_[static_cast<size_t>(b)] ? 1 : 0;
    for (int i = 0; i < nch_; ++i) {
        if (!(floor_[nch_ + i] > 0.0)) continue;
        // The offers: every other channel's found lines, strongest first (stable), less any
        // within the spacing distance of a stronger one.
        Offer offers[GYROCAL_MAX_CHANNELS * kMaxSeaLines];
        int n_off = 0;
        for (int j = 0; j < nch_; ++j) {
            if (j == i) continue;
            const ChannelDesign &dj = stage1_[j];
            for (int l = dj.n_declared; l < dj.n_lines; ++l) {
                const Offer o{dj.snr[l], dj.lines[l]};
                int at = n_off++;
                while (at > 0 && offers[at - 1].snr < o.snr) offers[at] = offers[at - 1], --at;
                offers[at] = o;
            }
        }
        int n_uniq = 0;
        for (int c = 0; c < n_off; ++c) {
            bool apart = true;
            for (int u = 0; u < n_uniq && apart; ++u) apart = std::fabs(offers[c].f - offers[u].f) >= excl_;
            if (apart) offers[n_uniq++] = offers[c];
        }
        if (n_uniq == 0) continue;

        ChannelDesign &dz = design_[i];
        const double *y = rec.g[i].data();
        ErrorSlot quiet;  // a shared line that does not fit is not an error of the result
        // The channel's first-stage design, its fit and weighted residual sum of squares.
        int P = rebuild_design(i);
        const int Pb = base_columns(dz);
        gyrocal_status st = wls(P, y, beta, false, slot);
        if (st != GYROCAL_OK) return st;
        double rss = weighted_rss(rec, y, P);
        const double eta = std::log(static_cast<double>(n_uniq) / cfg.line_false_alarm);
        bool changed = false;
        // Restores the design of dz from line l on after a rejected trial.
        auto restore = [&](int l) {
            P = place_lines(Pb, dz, l);
            const gyrocal_status s2 = wls(P, y, beta, false, quiet);
            (void)s2;  // this design was solved before
            rss = weighted_rss(rec, y, P);
        };
        for (int c = 0; c < n_uniq; ++c) {
            const double fc = offers[c].f;
            int near = -1;
            for (int l = dz.n_declared; l < dz.n_lines; ++l)
                if (std::fabs(dz.lines[l] - fc) < excl_ &&
                    (near < 0 || std::fabs(dz.lines[l] - fc) < std::fabs(dz.lines[near] - fc)))
                    near = l;
            if (near >= 0) {
                // The same line: the better-measured frequency, where this channel's fit agrees.
                const int l = near;
                if (!(offers[c].snr > dz.snr[l]) || dz.lines[l] == fc) continue;
                const double f_was = dz.lines[l];
                const unsigned char fixed_was = dz.fixed[l];
                dz.lines[l] = fc;
                if (!kept(fc, dz.lines, dz.n_lines, l)) {
                    dz.lines[l] = f_was;
                    continue;
                }
                const int P_was = P;
                dz.fixed[l] = 1;
                P = place_lines(Pb, dz, l);
                if (wls(P, y, beta, false, quiet) != GYROCAL_OK) {
                    dz.lines[l] = f_was, dz.fixed[l] = fixed_was;
                    restore(l);
                    continue;
                }
                const double rss1 = weighted_rss(rec, y, P);
                const double s2 = rss / static_cast<double>(std::max<int64_t>(n_good - P_was, 1));
                if ((rss1 - rss) / s2 < kShareChi2) {
                    rss = rss1;
                    dz.snr[l] = offers[c].snr;
                    changed = true;
                } else {
                    dz.lines[l] = f_was, dz.fixed[l] = fixed_was;
                    restore(l);
                }
                continue;
            }
            // A line this channel did not find: added where its residual shows it.
            if (dz.n_lines - dz.n_declared >= cfg.max_lines || P + kLineColumns > kMaxSeaRegressors) continue;
            if (!kept(fc, dz.lines, dz.n_lines)) continue;
            if (!line_significant(fc, dz.lines, dz.n_lines, eta)) continue;
            const int l = dz.n_lines++;
            dz.lines[l] = fc;
            dz.fixed[l] = 1;
            dz.snr[l] = offers[c].snr;
            P = place_lines(Pb, dz, l);
            if (wls(P, y, beta, false, quiet) != GYROCAL_OK) {
                --dz.n_lines;
                restore(l);
                continue;
            }
            rss = weighted_rss(rec, y, P);
            changed = true;
        }
        if (!changed) continue;
        // The channel's result from its new design (as the first stage's final fit).
        SeaChannel &ch = out.ch[i];
        st = finish_channel(rec, y, P, nb, B, ch, slot);
        if (st != GYROCAL_OK) return st;
        record_design(dz, ch);
    }
    return GYROCAL_OK;
}

}  // namespace gyrocal

// The ls estimator at sea, after the lines are shared: the tilt stage (docs/estimators.md,
// "The yaw seen through the residual tilt").
//
// A stabilised platform still tilts a little, and its azimuth turns with the ship. To first
// order in the tilt (tau_x, tau_y, in the gyro frame) a horizontal gyro senses
// x: tau_x' - K' tau_y,  y: tau_y' + K' tau_x
// (K' the vertical rate; the same in every azimuth, because a rotation about the vertical
// commutes with the cross product). Each product of a yaw line and a tilt line is a pair of
// lines at |f_K +- f_t|. The search finds those away from f0; one within half a Rayleigh bin of
// f0 no search can tell from the dither line, and it moves the coupling by many sigma
// (sea_lines: 0.2-0.5" at sigma 0.07"; paper2003 with such a roll period: 1.1-8.6" at 0.1").
// One column, the vertical rate times the other horizontal gyro's tilt angle, predicts all of
// them with one coefficient, which the separable ones determine:
// - the vertical rate: the vertical gyro less its dither line and polynomial (its own fit),
//   so that neither, times the angle, lies at f0;
// - the tilt angle: the analytic integral of the tilt lines, the horizontal gyros' lines that
//   are neither a yaw line (or its harmonic: the gyro's misalignment times the vertical rate)
//   nor the product of a yaw line with a stronger tilt line, nor one of a pair at a yaw line's
//   dither sidebands. A sum of fitted lines has no integrated gyro noise and none of the gyro's kinematic response, which the running
//   integral of the gyro has and which, times the vertical rate, lies on f0 (it broke
//   paper2003, docs/accuracy.md);
// - the column replaces the found lines it explains (their free columns would take those
//   lines away from its coefficient) where the residual agrees (a chi-square test), and is
//   read at the physical coefficient where its own agrees with it (its part near f0 trades
//   with the coupling);
// - where it does not (another line beside an explained one: paper2003's f_K + f_r lies on
//   2 f_K - f0 when f_K - f_r is near f0), the column's part at f0 is taken out at the
//   physical coefficient (-1 for x, +1 for y) if the trial's own coefficient agrees, leaving
//   kTiltSystematic of it as a systematic in the channel's covariance; else all of it is one.
#include <cmath>
#include <cstring>

#include "internal/sea_solver.hpp"

namespace gyrocal {

namespace {

constexpr double kTiltChi2One = 6.634896601021214;  // chi2_1(0.99)
constexpr double kZ99 = 2.3263478740408408;         // the standard normal's 99 % point
// The physical coefficient of each horizontal channel's column: x: -K' tau_y, y: +K' tau_x.
constexpr double kTiltSign[kVertical] = {-1.0, 1.0};
// A trial coefficient within this fraction of the physical one agrees with it.
constexpr double kTiltAgree = 0.5;
// The correction at the physical coefficient leaves this fraction of it as a systematic.
constexpr double kTiltSystematic = 0.03;

// A trial coefficient beta_t agrees with the physical one s: its sign, and within kTiltAgree
// of its size (false for NaN, a trial that did not fit).
bool agrees_with_physical(double beta_t, double s) {
    return beta_t * s > 1.0 - kTiltAgree && beta_t * s < 1.0 + kTiltAgree;
}
// A vertical line of at least this fraction of the strongest one's amplitude is a yaw line.
constexpr double kYawLine = 0.01;
// Two lines at a yaw line's mirrored dither sidebands whose squared amplitudes are within this
// factor of each other (a factor 2 in amplitude) are that yaw line seen through the dither.
constexpr double kSidebandPair = 4.0;

// The 99 % point of chi-square with k degrees of freedom (Wilson-Hilferty; within 0.5 % of
// the exact value for k >= 5, the smallest count here, and the same formula in the reference).
double chi2_99(int k) {
    const double a = 2.0 / (9.0 * k);
    const double c = 1.0 - a + kZ99 * std::sqrt(a);
    return k * c * c * c;
}

}  // namespace

void SeaSolver::tilt_stage(const SeaRecord &rec, int64_t nb, int64_t B, SeaSolution &out) {
    const size_t n = static_cast<size_t>(cap_);
    const int po = 2 + 2 * (setup_->cfg.harmonics - 1);
    double *beta = beta_.data();
    ErrorSlot quiet;  // a trial that does not fit is not an error of the result
    const ChannelDesign &dv = design_[kVertical];
    if (!(floor_[nch_ + kVertical] > 0.0)) return;  // a dead vertical gyro

    // The vertical rate, into ref_ (free until the references), from the vertical gyro's fit.
    double *rate = ref_.data();
    double yaw[kMaxSeaLines];  // Hz
    int n_yaw = 0;
    {
        const int P = rebuild_design(kVertical);
        if (wls(P, rec.g[kVertical].data(), beta, false, quiet) != GYROCAL_OK) return;
        for (int64_t b = 0; b < n_; ++b) {
            double fit = 0.0;
            for (int p = 0; p < 2; ++p) fit += Xg_[static_cast<size_t>(p) * n + b] * beta[p];
            for (int p = po; p < pg_; ++p) fit += Xg_[static_cast<size_t>(p) * n + b] * beta[p];
            rate[b] = rec_good_[static_cast<size_t>(b)] ? rec.g[kVertical][static_cast<size_t>(b)] - fit : 0.0;
        }
        // The yaw lines: the vertical lines of at least kYawLine times the strongest one's
        // amplitude. The weaker ones (the azimuth lock's control error, the tilt's sidebands
        // through the dither) make no yaw-times-tilt line a search could find, and their many
        // sums and differences would take real lines for such products.
        double amp[kMaxSeaLines], top = 0.0;
        int o = base_columns(dv);
        for (int l = 0; l < dv.n_lines; ++l) {
            const bool fx = dv.fixed[l] != 0;
            const double re = beta[o] + (fx ? 0.0 : beta[o + 6] * ubar_);
            const double im = beta[o + 1] + (fx ? 0.0 : beta[o + 7] * ubar_);
            amp[l] = std::sqrt(re * re + im * im);
            top = std::fmax(top, amp[l]);
            o += fx ? kFixedLineColumns : kLineColumns;
        }
        for (int l = 0; l < dv.n_lines; ++l)
            if (amp[l] >= kYawLine * top) yaw[n_yaw++] = dv.lines[l];
    }
    // Each horizontal gyro's tilt angle (its tilt lines, integrated) times the vertical rate:
    // the column offered to the other one. The tilt lines, the two gyros' lines strongest
    // first: every line but those within half a bin of a yaw line or its harmonic (the gyro's
    // misalignment times the vertical rate) or of |f_K +- f_t| for a yaw line f_K and a
    // stronger tilt line f_t of either gyro (the yaw seen through that tilt).
    struct Cand {
        double amp2, f, c, s, cu, su;  // |phasor|^2 at the centre, Hz, coefficients (rad/s)
        int ch;
    };
    Cand cand[kVertical * kMaxSeaLines];
    int n_cand = 0;
    for (int j = 0; j < kVertical; ++j) {
        const ChannelDesign &dj = design_[j];
        if (!(floor_[nch_ + j] > 0.0)) continue;
        const int P = rebuild_design(j);
        if (wls(P, rec.g[j].data(), beta, false, quiet) != GYROCAL_OK) continue;
        int o = base_columns(dj);
        for (int l = 0; l < dj.n_lines; ++l) {
            const bool fx = dj.fixed[l] != 0;
            Cand c{0.0, dj.lines[l], beta[o], beta[o + 1], fx ? 0.0 : beta[o + 6], fx ? 0.0 : beta[o + 7], j};
            const double re = c.c + c.cu * ubar_, im = c.s + c.su * ubar_;
            c.amp2 = re * re + im * im;
            int at = n_cand++;  // insertion, stable: of equal ones the first (channel, line) first
            while (at > 0 && cand[at - 1].amp2 < c.amp2) cand[at] = cand[at - 1], --at;
            cand[at] = c;
            o += fx ? kFixedLineColumns : kLineColumns;
        }
    }
    double tilt_all[kVertical * kMaxSeaLines];
    int n_all = 0;
    auto intermod = [&](double f) {
        for (int a = 0; a < n_yaw; ++a)
            for (int k = 0; k < n_all; ++k)
                if (std::fabs(f - std::fabs(yaw[a] + tilt_all[k])) < guard_ ||
                    std::fabs(f - std::fabs(yaw[a] - tilt_all[k])) < guard_)
                    return true;
        return false;
    };
    int n_tilt[kVertical] = {0, 0};
    for (int j = 0; j < kVertical; ++j) {
        double *col = tilt_.data() + static_cast<size_t>(1 - j) * n;
        for (int64_t b = 0; b < n_; ++b) col[b] = 0.0;
    }
    // The yaw lines and their second harmonics (the earth rate turning with the heading: its
    // second order) are no tilt.
    auto heading = [&](double f) {
        for (int a = 0; a < n_yaw; ++a)
            if (std::fabs(f - yaw[a]) < guard_ || std::fabs(f - 2.0 * yaw[a]) < guard_) return true;
        return false;
    };
    // A yaw line's dither sidebands (f_K +- f0, f_K +- 2 f0) carry the vertical rate seen
    // through the dither tilt, K' sin(theta) and K' cos(theta): always both, with equal
    // amplitudes. A line at one of them whose mirror (f_K -+ s f0) is a line of the same gyro
    // within a factor 2 in amplitude is that pair, wherever the kinematic column left it
    // (paper2003 with spikes and a step: two lines of 8.6e-3 rad/s, whose integral made the
    // column 600 times its physical size). A line there without its mirror is a tilt line:
    // exactly the one whose product with f_K lies near f0 (sea_lines seed 30; the independent
    // simulator at isolation 1e-3, where the tilt line is as strong as a sideband).
    const double f0 = 1.0 / setup_->cfg.dither_period_s;
    auto sideband = [&](const Cand &c) {
        for (int a = 0; a < n_yaw; ++a)
            for (int s = -2; s <= 2; ++s) {
                if (s == 0 || !(std::fabs(c.f - std::fabs(yaw[a] + s * f0)) < guard_)) continue;
                const double mirror = std::fabs(yaw[a] - s * f0);
                for (int k = 0; k < n_cand; ++k) {
                    const Cand &m = cand[k];
                    if (&m == &c || m.ch != c.ch || !(std::fabs(m.f - mirror) < guard_)) continue;
                    if (m.amp2 <= kSidebandPair * c.amp2 && c.amp2 <= kSidebandPair * m.amp2) return true;
                }
            }
        return false;
    };
    for (int k = 0; k < n_cand; ++k) {
        const Cand &c = cand[k];
        if (heading(c.f) || intermod(c.f) || sideband(c)) continue;
        tilt_all[n_all++] = c.f;
        ++n_tilt[c.ch];
        double *col = tilt_.data() + static_cast<size_t>(1 - c.ch) * n;
        const double w = 2.0 * M_PI * c.f;
        for (int64_t b = 0; b < n_; ++b) {
            const double ph = w * tau_[b];
            col[b] += ((c.c + c.cu * u_[b]) * std::sin(ph) - (c.s + c.su * u_[b]) * std::cos(ph)) / w;
        }
    }
    for (int j = 0; j < kVertical; ++j) {
        double *col = tilt_.data() + static_cast<size_t>(1 - j) * n;
        for (int64_t b = 0; b < n_; ++b) col[b] *= rate[b];
    }

    int64_t n_good = 0;
    for (int64_t b = 0; b < n_; ++b) n_good += rec_good_[static_cast<size_t>(b)] ? 1 : 0;
    for (int i = 0; i < kVertical; ++i) {
        const int j = 1 - i;
        if (n_tilt[j] == 0 || !(floor_[nch_ + i] > 0.0)) continue;
        const double *col = tilt_.data() + static_cast<size_t>(i) * n;
        const double floor_col = noise_floor(col);
        ChannelDesign &dz = design_[i];
        const double *y = rec.g[i].data();
        // The design as it stands, its residual.
        const int P_a = rebuild_design(i);
        if (wls(P_a, y, beta, false, quiet) != GYROCAL_OK) continue;
        const double rss_a = weighted_rss(rec, y, P_a);
        // The trial: the found lines the column explains taken out, the column in.
        ChannelDesign trial = dz;
        trial.n_lines = dz.n_declared;
        int saved = 0;
        for (int l = dz.n_declared; l < dz.n_lines; ++l) {
            if (!heading(dz.lines[l]) && intermod(dz.lines[l])) {
                saved += dz.fixed[l] ? kFixedLineColumns : kLineColumns;
                continue;
            }
            const int k = trial.n_lines++;
            trial.lines[k] = dz.lines[l];
            trial.fixed[k] = dz.fixed[l];
            trial.snr[k] = dz.snr[l];
        }
        trial.tilt = true;
        const ChannelDesign kept_design = dz;
        dz = trial;
        const int P_b = rebuild_design(i);
        bool accept = wls(P_b, y, beta, false, quiet) == GYROCAL_OK;
        const double beta_t = accept ? beta[pg_ + dz.n_kin] : NAN;  // the column's coefficient
        if (accept) {
            const int at = 0;
            accept = costliest_column(beta + pg_ + dz.n_kin, &at, 1, &floor_col, floor_[nch_ + i]) < 0;
        }
        if (accept) {
            const double rss_b = weighted_rss(rec, y, P_b);
            const double s2 = rss_a / static_cast<double>(std::max<int64_t>(n_good - P_a, 1));
            const double grow = (rss_b - rss_a) / s2;
            accept = saved > 1 ? grow < chi2_99(saved - 1) : -grow > kTiltChi2One;
        }
        SeaChannel ch = out.ch[i];
        const double s = kTiltSign[i];
        if (accept && agrees_with_physical(beta_t, s)) {
            // A kept column whose coefficient agrees with the physical one: the read-out as if
            // it had been fixed there. Its part near f0 is the dither line over the record, and
            // the free coefficient trades with the coupling along it (paper2003, a product 0.2
            // bins above f0: the x gyro's coefficient -0.90, the coupling 0.42" off at 4.8
            // sigma). Frisch-Waugh: the fixed fit's dither phasor is the free one plus
            // (beta_t - s) delta, delta the column's on the design without it; kTiltSystematic
            // of delta a systematic (finish_channel applies both).
            dz.tilt = false;
            const bool fits_col = wls(rebuild_design(i), col, beta, false, quiet) == GYROCAL_OK;
            for (int k = 0; k < 2 && fits_col; ++k) {
                ch.tilt_shift[k] = (s - beta_t) * beta[k];
                ch.tilt_sys[k] = kTiltSystematic * beta[k];
            }
            dz.tilt = true;
            rebuild_design(i);  // the trial's design again, for its final fit
        }
        if (accept) accept = finish_channel(rec, y, P_b, nb, B, ch, quiet) == GYROCAL_OK;
        if (!accept) {
            // The column stays out, and with it whatever it holds near f0, which no fit can
            // tell from the dither line: its reading as a dither phasor at a unit coefficient,
            // delta. Where the trial's coefficient agrees with the physical one (its sign, and
            // within kTiltAgree of its size), delta is taken out at the physical coefficient
            // and kTiltSystematic of it is a systematic; otherwise all of it is.
            dz = kept_design;
            if (rebuild_design(i) != P_a || wls(P_a, col, beta, false, quiet) != GYROCAL_OK) continue;
            const double delta[2] = {beta[0], beta[1]};
            const bool agrees = agrees_with_physical(beta_t, s);
            SeaChannel c = out.ch[i];
            for (int k = 0; k < 2; ++k) {
                c.tilt_shift[k] = agrees ? s * delta[k] : 0.0;
                c.tilt_sys[k] = agrees ? kTiltSystematic * delta[k] : delta[k];
            }
            if (finish_channel(rec, y, P_a, nb, B, c, quiet) != GYROCAL_OK) continue;
            c.pc1 = c.pc, c.ps1 = c.ps;
            std::memcpy(c.cov1, c.cov, sizeof c.cov);
            out.ch[i] = c;
            continue;
        }
        record_design(dz, ch);
        out.ch[i] = ch;
    }
}

}  // namespace gyrocal

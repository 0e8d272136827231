// The ls estimator at sea, second stage: references (docs/estimators.md, "References").
//
// In swell the vertical gyro sees the ship's heading motion at the dither frequency, and no
// other gyro measures it: its own coupling is only as good as that motion allows (sigma of
// thousands of arcsec). The horizontal gyros see the same motion through their misalignment
// to the vertical (m omega_v) and through the earth rate, which turns with the heading; both
// land on their couplings. The vertical gyro's rate and the angle it measures (its running
// integral) are regressors for them, but each carries the vertical gyro's dither response,
// whose coefficient moves into the coupling: beta c_z, second order under pitch dither and the
// whole coupling under azimuth dither. Before the data, the experiment plan knows c_z well
// (0 or 1 within the installation tolerances): so a channel whose data determine its
// coupling worse than that prior lends the others its two columns, each less its dither line,
// and their couplings are composed with the precision-weighted combination of its own
// estimate and the prior. A better-determined channel lends nothing: it would only carry its
// own error at f0 into the others.
#include <cmath>
#include <cstring>

#include "internal/sea_solver.hpp"

namespace gyrocal {

namespace {

// A reference whose own estimate lies farther than this from its prior, in combined sigmas,
// shows the prior wrong: the composition then takes the estimate as it is.
constexpr double kPriorConflictSigmas = 3.0;

}  // namespace

int SeaSolver::rebuild_design(int i) {
    const ChannelDesign &dz = design_[i];
    const size_t n = static_cast<size_t>(cap_);
    int P = pg_;
    for (int c = 0; c < dz.n_kin; ++c, ++P)
        std::memcpy(X_.data() + static_cast<size_t>(P) * n, base_column(dz.kin[c]),
                    sizeof(double) * static_cast<size_t>(n_));
    if (dz.tilt) {
        std::memcpy(X_.data() + static_cast<size_t>(P) * n, tilt_.data() + static_cast<size_t>(i) * n,
                    sizeof(double) * static_cast<size_t>(n_));
        ++P;
    }
    set_column_products(pg_, P - pg_, P);
    return place_lines(P, dz, 0);
}

bool SeaSolver::lend_columns(const SeaRecord &rec, int j, double *rate, double *angle, double &ang_pc,
                             double &ang_ps, double &floor_angle) {
    // The rate less its dither line; the angle: dropped blocks filled, the running sum of the
    // block rotations at the block centre, less its dither line on the common columns.
    const size_t n = static_cast<size_t>(cap_);
    const double dt = setup_->dt;
    double *beta = beta_.data();
    const double *g = rec.g[j].data(), *dj = design_[j].dither;
    double *filled = y_.data();
    fill_dropped(g, filled);
    double sum = 0.0;
    for (int64_t b = 0; b < n_; ++b) {
        const bool good = rec_good_[static_cast<size_t>(b)] != 0;
        double line = 0.0;
        for (int p = 0; p < 2; ++p) line += Xg_[static_cast<size_t>(p) * n + b] * dj[p];
        rate[b] = good ? g[b] - line : 0.0;
        const double step = filled[b] * L_[b] * dt;  // the block's rotation, rad
        sum += step;
        angle[b] = good ? sum - 0.5 * step : 0.0;
    }
    ErrorSlot quiet;
    if (wls(pg_, angle, beta, false, quiet) != GYROCAL_OK) return false;
    for (int64_t b = 0; b < n_; ++b) {
        if (!rec_good_[static_cast<size_t>(b)]) continue;
        double line = 0.0;
        for (int p = 0; p < 2; ++p) line += Xg_[static_cast<size_t>(p) * n + b] * beta[p];
        angle[b] -= line;
    }
    ang_pc = beta[0];
    ang_ps = beta[1];
    floor_angle = noise_floor(angle);
    return true;
}

gyrocal_status SeaSolver::references(const SeaRecord &rec, int64_t nb, int64_t B, SeaSolution &out) {
    const auto &cfg = setup_->cfg;
    const double T0 = cfg.dither_period_s;
    double kr, ki;
    if (!coupling_direction(out, T0, kr, ki)) return GYROCAL_OK;
    int refs[GYROCAL_MAX_CHANNELS], n_refs = 0;
    for (int j = 0; j < nch_; ++j) {
        double var = 0.0;
        coupling_of(out.ch[j], kr, ki, var);
        const double sd = std::sqrt(std::fmax(var, 0.0));
        if (cfg.coupling_prior_std[j] > 0.0 && floor_[nch_ + j] > 0.0 && sd > cfg.coupling_prior_std[j])
            refs[n_refs++] = j;
    }
    if (n_refs == 0) return GYROCAL_OK;

    // Each reference's columns: its rate less its own dither line (from its first-stage fit),
    // and its angle less the angle's dither line.
    const size_t n = static_cast<size_t>(cap_);
    double *beta = beta_.data();
    double floor_ref[2 * GYROCAL_MAX_CHANNELS], ang_pc[GYROCAL_MAX_CHANNELS], ang_ps[GYROCAL_MAX_CHANNELS];
    ErrorSlot quiet;
    for (int r = 0; r < n_refs; ++r) {
        double *rate = ref_.data() + static_cast<size_t>(2 * r) * n;
        if (!lend_columns(rec, refs[r], rate, rate + n, ang_pc[r], ang_ps[r], floor_ref[2 * r + 1]))
            return GYROCAL_OK;
        floor_ref[2 * r] = floor_[nch_ + refs[r]];
    }

    for (int i = 0; i < nch_; ++i) {
        int cand[kMaxReferenceColumns], n_cand = 0;  // 2 r + k: reference r's rate (k = 0) or angle
        for (int r = 0; r < n_refs; ++r)
            if (refs[r] != i) cand[n_cand++] = 2 * r, cand[n_cand++] = 2 * r + 1;
        if (n_cand == 0) continue;
        const double *y = rec.g[i].data();
        const int P = rebuild_design(i);
        int P2 = P;
        // The same errors-in-variables rule as the kinematic columns: drop the column that would
        // add the most white noise while that exceeds half the channel's own.
        while (n_cand > 0) {
            P2 = P;
            for (int c = 0; c < n_cand; ++c, ++P2)
                std::memcpy(X_.data() + static_cast<size_t>(P2) * n, ref_.data() + static_cast<size_t>(cand[c]) * n,
                            sizeof(double) * static_cast<size_t>(n_));
            set_column_products(P, P2 - P, P2);
            if (wls(P2, y, beta, false, quiet) != GYROCAL_OK) {
                n_cand = 0;  // not separable: the channel keeps its first-stage fit
                break;
            }
            if (!(floor_[nch_ + i] > 0.0)) break;
            const int worst = costliest_column(beta + P, cand, n_cand, floor_ref, floor_[nch_ + i]);
            if (worst < 0) break;
            for (int c = worst; c + 1 < n_cand; ++c) cand[c] = cand[c + 1];
            --n_cand;
        }
        if (n_cand == 0) continue;
        SeaChannel ch = out.ch[i];
        if (finish_channel(rec, y, P2, nb, B, ch, quiet) != GYROCAL_OK) continue;
        ch.bias = out.ch[i].bias;  // the channel's own bias: a rate column carries the other's
        ch.n_refs = 0;
        for (int r = 0; r < n_refs; ++r) {
            double rate = 0.0, angle = 0.0;
            bool used = false;
            for (int c = 0; c < n_cand; ++c)
                if (cand[c] / 2 == r) {
                    (cand[c] % 2 == 0 ? rate : angle) = beta[P + c];
                    used = true;
                }
            if (!used) continue;
            const int q = ch.n_refs++;
            ch.ref[q] = refs[r];
            ch.ref_rate[q] = rate;
            ch.ref_angle[q] = angle;
            ch.ref_angle_pc[q] = ang_pc[r];
            ch.ref_angle_ps[q] = ang_ps[r];
        }
        out.ch[i] = ch;
    }
    return GYROCAL_OK;
}

void compose_references(const gyrocal_estimator_config &cfg, const SeaChannel *chs, const SeaChannel *lenders,
                        std::complex<double> kappa, double w, double *coupling, double *quadrature,
                        double *coupling_std, double *quadrature_std) {
    using cplx = std::complex<double>;
    const double kr = kappa.real(), ki = kappa.imag();
    double c_var[GYROCAL_MAX_CHANNELS], q_var[GYROCAL_MAX_CHANNELS];
    for (int i = 0; i < cfg.channels; ++i)
        c_var[i] = coupling_std[i] * coupling_std[i], q_var[i] = quadrature_std[i] * quadrature_std[i];
    for (int i = 0; i < cfg.channels; ++i) {
        const SeaChannel &ch = chs[i];
        for (int q = 0; q < ch.n_refs; ++q) {
            const int j = ch.ref[q];
            const SeaChannel &rj = lenders[j];
            // The reference's own estimate (its first-stage fit), coupling and quadrature.
            const double own[2] = {kr * rj.pc1 + ki * rj.ps1, -ki * rj.pc1 + kr * rj.ps1};
            auto sd_of = [&](double j0, double j1) {
                return std::sqrt(std::fmax(
                    j0 * j0 * rj.cov1[0][0] + 2.0 * j0 * j1 * rj.cov1[0][1] + j1 * j1 * rj.cov1[1][1], 0.0));
            };
            const double sd[2] = {sd_of(kr, ki), sd_of(-ki, kr)};
            const double mean[2] = {cfg.coupling_prior[j], 0.0};
            const double b = cfg.coupling_prior_std[j];
            double est[2], var[2];
            for (int k = 0; k < 2; ++k) {
                if (!(b > 0.0) || !(sd[k] > 0.0 && std::isfinite(sd[k])) ||
                    std::fabs(own[k] - mean[k]) > kPriorConflictSigmas * std::hypot(sd[k], b)) {
                    est[k] = own[k];  // the data rule (no prior, or nothing to weigh)
                    var[k] = sd[k] * sd[k];
                } else {
                    const double wt = b * b / (b * b + sd[k] * sd[k]);
                    est[k] = mean[k] + wt * (own[k] - mean[k]);
                    var[k] = wt * sd[k] * sd[k];
                }
            }
            // rho = c - i q. The rate column's dither content was the reference's own estimate;
            // the angle column's truth is the combined rate over i w, of which its fitted
            // dither phasor was taken out.
            const cplx rho_t(est[0], -est[1]), rho_h(own[0], -own[1]);
            const cplx ang = cplx(ch.ref_angle_pc[q], -ch.ref_angle_ps[q]) * kappa;
            const cplx d = ch.ref_rate[q] * (rho_t - rho_h) + ch.ref_angle[q] * (rho_t / cplx(0.0, w) - ang);
            coupling[i] += d.real();
            quadrature[i] += -d.imag();
            const double ga = ch.ref_angle[q] / w, br = ch.ref_rate[q];
            c_var[i] += br * br * var[0] + ga * ga * var[1];
            q_var[i] += br * br * var[1] + ga * ga * var[0];
        }
    }
    for (int i = 0; i < cfg.channels; ++i) coupling_std[i] = std::sqrt(c_var[i]), quadrature_std[i] = std::sqrt(q_var[i]);
}

}  // namespace gyrocal

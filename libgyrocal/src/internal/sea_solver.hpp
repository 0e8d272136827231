// The ls estimator at sea (docs/estimators.md, "Method ls at sea"): over the decimated record
// of the complete periods, per channel, a weighted least-squares fit with kinematic regressors
// (the other channels' rates times tan(dither angle)), narrow lines found in the residual and
// added one at a time, and the noise at the dither frequency from batch projections of the
// residual; then the references (sea_references.cpp): a channel the plan knows better than
// its data lends the others its rate and angle; then the second pass (sea_lent.cpp): every
// channel with white noise lends them, and every channel is fitted again. Every buffer is
// allocated by configure(); solve() allocates nothing.
#pragma once

#include <complex>
#include <cstdint>
#include <vector>

#include "internal/error.hpp"
#include "internal/estimator_setup.hpp"
#include "internal/fft.hpp"
#include "internal/sea_record.hpp"

namespace gyrocal {

constexpr int kMaxSeaRegressors = 160;  // per channel: common + kinematic + 8 per line
constexpr int kLineColumns = 8;         // c, s, c tan.., see sea_solver.cpp
// A line whose frequency another channel measured (sea_share.cpp) is fixed: it has no
// frequency-slope columns u c, u s, only the first kFixedLineColumns.
constexpr int kFixedLineColumns = 6;
constexpr int kMaxSeaLines = GYROCAL_MAX_DISTURBANCES + GYROCAL_MAX_FOUND_LINES;
constexpr int kRefinePasses = 10;  // at most; fixed, so C and the reference take the same steps
// The refinement stops after a pass that moved no line by more than this many fine bins (the
// steps shrink geometrically; 7.3 passes on average on sea_lines, docs/estimators.md).
constexpr double kRefineTol = 1e-9;
// A channel's search goes past at most this many peaks that are not separable (step 7), each
// with a band of this many line spacings max(0.01 f0, 1/T_rec) either side excluded.
constexpr int kMaxPassedPeaks = 2;
constexpr double kPassedWidth = 2.0;
// A new line that is not separable, or (within kPairWidth Rayleigh bins of f0) that walks more
// than kPairWalk Rayleigh bins from its peak when refined, is tried with a partner: the largest
// searchable peak within kPairWidth Rayleigh bins (kPairWidth / T_rec) of it that passes the
// threshold (step 7). A walked line's pair replaces it if its fit is better by more than
// kPairChi2, the 99 % point of chi-square with 8 degrees of freedom (the partner's columns;
// scipy.stats.chi2.ppf(0.99, 8)).
constexpr double kPairWidth = 4.0;
constexpr double kPairWalk = 0.05;
constexpr double kPairChi2 = 20.090235029663233;
constexpr int kGoldenSteps = 20;
constexpr int kZeroPad = 4;
// A declared line is kept down to this many Rayleigh bins (1/T_rec) from a harmonic, where the
// search stops at half a bin (docs/estimators.md, "Line search"): half the padded
// periodogram's fine bin.
constexpr double kDeclaredGuardBins = 0.5 / kZeroPad;
// A line beside f0 (closer than the search's half bin, down to kDeclaredGuardBins) is kept if
// it moves the coupling by more than kBesideZ sigma of the difference (docs/estimators.md, "A
// line beside f0"). No such line is looked for in a channel whose coupling is above
// kDitherAxisCoupling (the dither axis gyro's scale factor).
constexpr double kBesideZ = 4.0;
// Its frequency is searched on a grid of this step (Rayleigh bins) over the ring.
constexpr double kBesideStepBins = 0.0625;
constexpr double kDitherAxisCoupling = 0.5;
// The common columns are evaluated at the dither frequency the dither angle measures, found
// by this many passes from the configured one (fixed, so C and the reference agree).
constexpr int kDitherFrequencyPasses = 3;
constexpr double kDitherFrequencyStep = 1e-9;  // relative: smaller steps are not taken
// Before the passes, the dither frequency is acquired on a grid of this step times 1/T_rec over
// f0 (1 +- frequency_tol); a grid of more than kAcquireMaxSteps steps is not searched.
constexpr double kAcquireStep = 0.25;
constexpr int64_t kAcquireMaxSteps = 100000;
// A reference channel lends two columns (its rate and its angle) to each other channel.
constexpr int kMaxReferenceColumns = 2 * (GYROCAL_MAX_CHANNELS - 1);
// The base columns a channel may take after the common ones, by id: the kinematic column of
// channel j is id j; in the second pass (docs/estimators.md, "Lent columns") channel j's rate
// is id kLentIds + 2 j and its angle kLentIds + 2 j + 1.
constexpr int kLentIds = 2 * GYROCAL_MAX_CHANNELS;
constexpr int kMaxBaseIds = 4 * GYROCAL_MAX_CHANNELS;
// The tilt stage (sea_tilt.cpp) gives a horizontal channel one column.
constexpr int kMaxDesignColumns = kMaxSeaRegressors + 1 + kMaxReferenceColumns;
constexpr int kVertical = 2;  // gyro z, nominally along the azimuth axis (docs/conventions.md)

struct SeaChannel {
    double pc = 0.0, ps = 0.0;  // centre phasor of the dither line, X = pc - i ps
    double cov[2][2] = {{0, 0}, {0, 0}};  // covariance of (pc, ps)
    double sigma2 = 0.0;        // white-equivalent per-sample noise variance at f0, (rad/s)^2
    double bias = 0.0;          // polynomial part at the centre, rad/s
    int n_lines = 0;            // lines found (declared ones not counted)
    // 1 where the test beside f0 kept a line (docs/estimators.md, "A line beside f0"): the read-out
    // takes the second pass where only it found one.
    int beside = 0;
    double lines_hz[GYROCAL_MAX_FOUND_LINES] = {0};
    int n_regressors = 0;
    // Where the tilt stage could not fit its column (sea_tilt.cpp): the column's part at f0,
    // taken out of (pc, ps) at the physical coefficient (tilt_shift), and a systematic whose
    // outer product is part of cov (tilt_sys); both 0 otherwise.
    double tilt_shift[2] = {0.0, 0.0};
    double tilt_sys[2] = {0.0, 0.0};
    // Without the references (what the composition takes of a reference channel).
    double pc1 = 0.0, ps1 = 0.0, cov1[2][2] = {{0, 0}, {0, 0}};
    // References (docs/estimators.md, "References"): channel ref[r]'s rate and angle columns
    // had coefficients ref_rate[r] (-) and ref_angle[r] (1/s); the angle column's fitted
    // dither phasor was ref_angle_pc[r] - i ref_angle_ps[r] (rad).
    int n_refs = 0;
    int ref[GYROCAL_MAX_CHANNELS] = {0};
    double ref_rate[GYROCAL_MAX_CHANNELS] = {0}, ref_angle[GYROCAL_MAX_CHANNELS] = {0};
    double ref_angle_pc[GYROCAL_MAX_CHANNELS] = {0}, ref_angle_ps[GYROCAL_MAX_CHANNELS] = {0};
};

struct SeaSolution {
    // The second pass (docs/estimators.md, "Lent columns"): every channel fitted again with
    // the others' rates and angles as base columns; its couplings are composed with the first
    // pass's (ch) and taken where they halve the variance. n_lent = 0: no second pass.
    int n_lent = 0;
    SeaChannel lent[GYROCAL_MAX_CHANNELS];
    int64_t periods = 0;
    int64_t samples_used = 0;
    double ubar = 0.0;
    std::complex<double> theta, theta_slope;  // dither angle's centre and slope phasors
    double f_ref = 0.0;  // Hz: the frequency of the common columns, the phasors' reference
    SeaChannel ch[GYROCAL_MAX_CHANNELS];
};

class SeaSolver {
public:
    // Blocks the record can hold for records of whole periods up to max_record_s.
    static int64_t capacity_blocks(const EstimatorSetup &setup);
    void configure(const EstimatorSetup &setup, int channels);
    // True when K complete periods fit the sea stage (round(K N0) <= max_record_s fs).
    bool fits(int64_t periods) const;
    gyrocal_status solve(const SeaRecord &rec, int64_t periods, SeaSolution &out, ErrorSlot &slot);

private:
    struct Fit;  // defined in the .cpp
    // A channel's final design of the first stage, to rebuild it for the references.
    struct ChannelDesign {
        int n_kin = 0;
        int kin[kMaxBaseIds] = {0};  // the ids of the base columns it kept (kLentIds)
        int n_lines = 0;                      // declared and found
        int n_declared = 0;                   // lines[0..n_declared) are the declared ones
        double lines[kMaxSeaLines] = {0};
        unsigned char fixed[kMaxSeaLines] = {0};  // taken from another channel: kFixedLineColumns
        double snr[kMaxSeaLines] = {0};  // |line phasor|^2 / the channel's white floor (first stage)
        double dither[2] = {0};               // its dither columns' coefficients (pc, ps)
        bool tilt = false;  // the tilt stage's column (tilt_) follows the kinematic columns
    };
    // The columns before the lines: the gyro columns, kinematic, the tilt column.
    int base_columns(const ChannelDesign &dz) const { return pg_ + dz.n_kin + (dz.tilt ? 1 : 0); }
    // The base column of an id (kLentIds), n_ blocks.
    const double *base_column(int id) const;
    // Every channel's first stage (base columns, line search), the shared lines and the tilt
    // stage, into out.ch; with lent, the base columns include the others' lent columns.
    gyrocal_status fit_channels(const SeaRecord &rec, int64_t nb, int64_t B, bool lent, SeaSolution &out,
                                ErrorSlot &slot);
    // Channel j's rate less its dither line (from design_[j]) and its angle less the angle's
    // dither line, into rate[0..n_) and angle[0..n_); the angle's fitted dither phasor and the
    // angle's white floor. False if the angle's fit fails.
    bool lend_columns(const SeaRecord &rec, int j, double *rate, double *angle, double &ang_pc, double &ang_ps,
                      double &floor_angle);
    // The second pass: lenders' columns into lend_, every channel fitted again into out.lent.
    void second_pass(const SeaRecord &rec, int64_t nb, int64_t B, SeaSolution &out);
    gyrocal_status finish_channel(const SeaRecord &rec, const double *y, int P, int64_t nb, int64_t B,
                                  SeaChannel &ch, ErrorSlot &slot);
    // After finish_channel on design dz: keep its dither coefficients (beta_) in dz, its found
    // lines in ch, and ch's result as the one without references (in the second pass, its
    // lent columns' coefficients become ch's references).
    void record_design(ChannelDesign &dz, SeaChannel &ch);
    // The second stage (sea_references.cpp): never fails; a channel whose references do not
    // fit keeps its first-stage result.
    gyrocal_status references(const SeaRecord &rec, int64_t nb, int64_t B, SeaSolution &out);
    int rebuild_design(int i);
    // The tilt stage (sea_tilt.cpp), after the lines are shared: with three gyros, each
    // horizontal one is offered the vertical rate times the other horizontal gyro's tilt
    // angle, in place of the yaw-times-tilt lines that column explains; where its residual
    // does not agree, the column's part at f0 is corrected for or made a systematic. Never
    // fails: a fit that fails leaves the channel as it was.
    void tilt_stage(const SeaRecord &rec, int64_t nb, int64_t B, SeaSolution &out);
    // The line columns of dz from line `from` on, after the Pb base columns (fixed lines have
    // kFixedLineColumns), with their products; returns the design's column count.
    int place_lines(int Pb, const ChannelDesign &dz, int from);
    // Between the stages (sea_share.cpp): every channel is offered the lines the others found.
    gyrocal_status share_lines(const SeaRecord &rec, int64_t nb, int64_t B, SeaSolution &out, ErrorSlot &slot);
    // Sum of v e^2 of the residual e_ of the fit beta_ over the first P columns.
    double weighted_rss(const SeaRecord &rec, const double *y, int P);
    // The residual's periodogram test at a given frequency f (docs, "Lines shared between
    // channels"): its power at f against eta times the local median level.
    bool line_significant(double f, const double *lines, int n_lines, double eta);
    void residual(const SeaRecord &rec, const double *y, int P, double *e) const;
    static int costliest_column(const double *beta, const int *cand, int n_cand, const double *floors,
                                double channel_floor);
    void fill_dropped(const double *x, double *f) const;
    gyrocal_status wls(int P, const double *y, double *beta, bool inverse, ErrorSlot &slot);
    void set_column_products(int first, int count, int P);
    void line_columns(int col, double f, int count = kLineColumns);
    void common_columns();
    // The gyro channels' common columns (docs/estimators.md, "Data"): the dither line shaped as
    // the dither angle is, Re[(1 + r (u - ubar)) (c1 + i s1)] and its quadrature, r = the
    // angle's slope over centre phasor, then the harmonics and polynomial of Xc_; into Xg_.
    void gyro_columns(std::complex<double> r);
    // The dither frequency to start the passes from: f0, or where the dither angle's power
    // peaks within frequency_tol if that is more than a grid step from f0 (Hz).
    double acquire_dither_frequency(double f0);
    double golden_max(const double *s, double lo, double hi) const;
    // |sum_b s_b e^{-i 2 pi f tau_b}|^2 (docs, "Line search", step 6).
    double line_power(const double *s, double f) const;
    // The line search's periodogram (steps 3-4) of the residual e_: s_ = v e_, power_, and the
    // searchable bins idx_ given lines[0..n_lines) and the peaks passed over,
    // passed[0..n_passed) (step 7); returns their count.
    size_t residual_periodogram(const double *lines, int n_lines, const double *passed = nullptr,
                                int n_passed = 0);
    // The background mu around f over the searchable bins idx_[0..count) (step 4).
    double background(double f, size_t count);
    // The partner of a new line at f_hat that is not separable or walked (step 7), Hz, or NaN
    // if no bin within kPairWidth / T_rec of it passes the threshold eta. Reads the
    // periodogram of the last residual_periodogram call (count searchable bins) and compacts
    // idx_ to the bins f_hat's line leaves searchable.
    double pair_partner(double f_hat, double eta, size_t count);
    // The frequency (Hz) of a line beside f0 for a channel with design columns [0, P) and lines
    // lines[0..n_lines) (docs/estimators.md, "A line beside f0", step 1), NaN if none is allowed.
    // Uses the columns from P on, beta_ and e_.
    double beside_f0_frequency(const SeaRecord &rec, const double *y, int P, const double *lines, int n_lines);
    // The coupling kr pc + ki ps of a channel's dither phasor, and its variance (var).
    static double coupling_of(const SeaChannel &ch, double kr, double ki, double &var);
    // The coupling's direction kappa = kr + i ki = 1/(i 2 pi f_m Theta) in the dither phasor
    // (pc, ps), from the dither angle's phasor in out; false (kr = ki = 0) where it is zero.
    static bool coupling_direction(const SeaSolution &out, double T0, double &kr, double &ki);
    // The spacing rule of a line at f (docs/estimators.md, "Line search"), against
    // lines[0..n_lines) other than lines[skip].
    // A declared line is held to `guard` (Hz) from the harmonics, a found one to guard_.
    bool kept(double f, const double *lines, int n_lines, int skip = -1) const {
        return kept(f, lines, n_lines, skip, guard_);
    }
    bool kept(double f, const double *lines, int n_lines, int skip, double guard) const;
    // f within guard_dc_ of 0 Hz or guard (Hz) of a harmonic h f0, 1 <= h <= H + 2, Hz
    bool near_harmonic(double f, double f0, double guard) const;
    double noise_floor(const double *x);

    const EstimatorSetup *setup_ = nullptr;
    int nch_ = 0;
    int64_t cap_ = 0;     // blocks
    int64_t n_ = 0;       // blocks of the current solve
    int pc_ = 0;          // common columns (the dither angle's fit)
    int pg_ = 0;          // the gyro channels' common columns, pc_ - 2 (gyro_columns)
    double f_ref_ = 0.0;  // Hz: the frequency of the common columns (common_columns)
    double f_top_ = 0.0, T_rec_ = 0.0, df_fine_ = 0.0, guard_ = 0.0, guard_declared_ = 0.0, guard_dc_ = 0.0, excl_ = 0.0, ubar_ = 0.0;

    // Per block of the current solve.
    std::vector<double> tau_, u_, L_, v_, vf_, Lg_, h_, theta_, e_, s_, y_, vx_;  // vf_: w L of every block
    std::vector<unsigned char> rec_good_;  // the record's good flags of the current solve
    std::vector<int64_t> period_, grid_;
    // Design matrix (column-major, cap_ rows, kMaxDesignColumns columns) and common columns.
    std::vector<double> X_, Xc_, Xg_, kin_;  // kin_: each channel's rate * tan(theta)
    std::vector<double> ref_;           // (rate, angle) columns of each reference channel
    std::vector<double> lend_;          // (rate, angle) columns of each lender, second pass
    double lend_pc_[GYROCAL_MAX_CHANNELS] = {0}, lend_ps_[GYROCAL_MAX_CHANNELS] = {0};  // angles' dither phasors
    bool lenders_[GYROCAL_MAX_CHANNELS] = {false};  // the channels lend_ holds, second pass
    std::vector<double> tilt_;          // the tilt column of each horizontal channel
    ChannelDesign design_[GYROCAL_MAX_CHANNELS];
    ChannelDesign stage1_[GYROCAL_MAX_CHANNELS];  // the designs before the lines are shared
    // White-noise floors: the kinematic columns, the channels, then the lent columns (by id).
    double floor_[kMaxBaseIds] = {0};
    // Normal matrix of the current design and the Cholesky / inverse workspaces (P x P).
    std::vector<double> A_, Ae_, chol_, inv_, d_, rhs_, tmp_, beta_, tmp2_;
    // Periodogram.
    Fft fft_;
    std::vector<std::complex<double>> spec_;
    std::vector<double> power_, freqs_, scratch_;
    std::vector<unsigned char> base_mask_, mask_;
    std::vector<int64_t> idx_;
    size_t nfft_ = 0;
};

// numpy's median of x[0..m): the middle value, or the mean of the two middle values; NaN for
// m = 0 (reorders x).
double median_of(double *x, size_t m);

// The couplings of the channels fitted with references, composed with the prior-combined
// coupling of each reference (docs/estimators.md, "References"). kappa = 1 / (i w Theta),
// w the measured dither frequency (rad/s); coupling .. quadrature_std hold the channels'
// results as read from their fits and are updated in place.
// ch: the channels composed (their refs), lenders: the channels they refer to.
void compose_references(const gyrocal_estimator_config &cfg, const SeaChannel *ch, const SeaChannel *lenders,
                        std::complex<double> kappa, double w, double *coupling, double *quadrature,
                        double *coupling_std, double *quadrature_std);

}  // namespace gyrocal

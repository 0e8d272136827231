// libFuzzer harness of the dither estimator (both methods).
//
// Input layout (read front to back, see fuzz_input.hpp and make_corpus.py):
//   config  : for every field a selector byte s: s < 160 a plausible value derived from s,
//             160..223 the default of gyrocal_estimator_config_init, >= 224 the raw bytes that
//             follow (8 for a double, 4 for an int: NaN, Inf, huge, negative, anything).
//   signal  : start time, dither amplitude/period factors, couplings, noise, disturbance.
//   ops     : a sequence of pushes (any chunk size, four memory layouts, perturbations: NaN,
//             Inf, saturation, raw values, times off the grid / duplicated / gaps / NaN),
//             results, resets and calls with NULL pointers or zero strides.
// Invariants checked (abort = crash report):
//   - create either succeeds or fails with INVALID_ARG/NO_MEMORY, NULL handle and a message;
//   - push returns OK or TIME; on TIME exactly the samples before the offending one are kept,
//     and the offending one really is off the grid of docs/estimators.md ("Timing");
//   - result returns OK, INSUFFICIENT_DATA or NO_DITHER, counts are consistent, flags only use
//     the known bits and agree with the counts, failures carry a message;
//   - result() does not change the state (two calls in a row are bitwise identical);
//   - the accepted samples pushed again in one chunk into a fresh estimator give a bitwise
//     identical result (chunking, layout and interleaved result() calls are invisible).
#include <cmath>
#include <cstring>
#include <vector>

#include "fuzz_input.hpp"

namespace {

using fuzz::Reader;

// Per input, to keep one execution in the millisecond range (a result with a long taper and
// one-sample blocks costs ~1e7 flops under the sanitizers). Four results (there were 12: an
// input with as many sea results of 1024 samples, 4.5 s each under ASan, hit libFuzzer's 30 s
// timeout once every channel lent to the second pass).
constexpr size_t kMaxSamples = 1u << 15;
constexpr int kMaxOps = 256;
constexpr int kMaxResults = 4;
// GYROCAL_FLAG_* up to SPIKES (0x100), SEA_OFF (0x80) included.
constexpr uint32_t kKnownFlags = 0x1FFu;

static_assert(sizeof(gyrocal_method) == sizeof(int32_t), "the harness writes method as an int");

// Selector: 0 = plausible value from s, 1 = keep the default, 2 = raw bytes.
int selector(uint8_t s) { return s < 160 ? 0 : (s < 224 ? 1 : 2); }

double pick(Reader &in, double current, double (*plausible)(uint8_t s, const gyrocal_estimator_config &),
            const gyrocal_estimator_config &cfg) {
    const uint8_t s = in.u8();
    switch (selector(s)) {
    case 0: return plausible(s, cfg);
    case 1: return current;
    default: return in.f64();
    }
}

int pick_int(Reader &in, int current, int (*plausible)(uint8_t s)) {
    const uint8_t s = in.u8();
    switch (selector(s)) {
    case 0: return plausible(s);
    case 1: return current;
    default: return in.i32();
    }
}

double f0_of(const gyrocal_estimator_config &c) {
    return (c.dither_period_s > 0.0 && std::isfinite(c.dither_period_s)) ? 1.0 / c.dither_period_s : 1.0;
}

gyrocal_estimator_config make_config(Reader &in) {
    gyrocal_estimator_config cfg;
    gyrocal_estimator_config_init(&cfg);
    const uint8_t size_sel = in.u8();
    if (size_sel >= 250) cfg.struct_size = in.u32();
    cfg.sample_rate_hz = pick(in, 100.0, [](uint8_t s, const gyrocal_estimator_config &) {
        static const double table[8] = {1.0, 2.0, 10.0, 16.0, 50.0, 100.0, 200.0, 1000.0};
        return table[s % 8] * (1.0 + 0.37 * ((s / 8) % 4));
    }, cfg);
    // Few samples per period (8..167), so short inputs still cover many periods.
    cfg.dither_period_s = pick(in, 20.0, [](uint8_t s, const gyrocal_estimator_config &c) {
        const double fs = (c.sample_rate_hz > 0.0 && std::isfinite(c.sample_rate_hz)) ? c.sample_rate_hz : 100.0;
        return (8.0 + s + 0.25 * (s % 4)) / fs;
    }, cfg);
    cfg.channels = pick_int(in, 3, [](uint8_t s) { return 1 + s % 3; });
    cfg.dither_amplitude_rad = pick(in, 0.087, [](uint8_t s, const gyrocal_estimator_config &) {
        return 0.01 + 1e-3 * s;
    }, cfg);
    {
        const uint8_t s = in.u8();
        int32_t method = cfg.method;
        if (selector(s) == 0) method = s & 1;
        else if (selector(s) == 2) method = in.i32();
        std::memcpy(&cfg.method, &method, sizeof method);  // as a C caller would store it
    }
    cfg.settle_s = pick(in, 0.0, [](uint8_t s, const gyrocal_estimator_config &c) {
        return (s % 6) * 0.4 / f0_of(c);
    }, cfg);
    cfg.dither_start_s = pick(in, NAN, [](uint8_t s, const gyrocal_estimator_config &c) {
        return s % 3 == 0 ? NAN : (s - 80.0) * 0.1 / f0_of(c);
    }, cfg);
    cfg.lpf_order = pick_int(in, 3, [](uint8_t s) { return 1 + s % 8; });
    cfg.lpf_cutoff_hz = pick(in, 0.0, [](uint8_t s, const gyrocal_estimator_config &c) {
        return s % 4 == 0 ? 0.0 : f0_of(c) * (0.02 + 0.01 * (s % 50));
    }, cfg);
    cfg.lpf_settle_s = pick(in, NAN, [](uint8_t s, const gyrocal_estimator_config &c) {
        return s % 3 == 0 ? NAN : (s % 10) * 0.5 / f0_of(c);
    }, cfg);
    cfg.harmonics = pick_int(in, 3, [](uint8_t s) { return 1 + s % 4; });
    cfg.drift_order = pick_int(in, 1, [](uint8_t s) { return s % 3; });
    cfg.n_disturbances = pick_int(in, 0, [](uint8_t s) { return s % 5; });
    for (int j = 0; j < GYROCAL_MAX_DISTURBANCES; ++j)
        cfg.disturbance_hz[j] = pick(in, 0.0, [](uint8_t s, const gyrocal_estimator_config &c) {
            return f0_of(c) * (0.05 + 0.04 * s);
        }, cfg);
    cfg.disturbance_sidebands = pick_int(in, 2, [](uint8_t s) { return s % 3; });
    cfg.taper_periods = pick_int(in, 3, [](uint8_t s) { return s % 9; });
    cfg.saturation_rad_s = pick(in, 0.0, [](uint8_t s, const gyrocal_estimator_config &c) {
        const double rate = std::fabs(c.dither_amplitude_rad) * 2.0 * M_PI * f0_of(c);
        return s % 2 ? 0.0 : rate * (0.5 + s / 50.0);
    }, cfg);
    cfg.amplitude_tol = pick(in, 0.1, [](uint8_t s, const gyrocal_estimator_config &) {
        return 0.01 + 0.002 * s;
    }, cfg);
    cfg.frequency_tol = pick(in, 0.01, [](uint8_t s, const gyrocal_estimator_config &) {
        return 0.001 + 1e-4 * s;
    }, cfg);
    cfg.min_periods = pick_int(in, 10, [](uint8_t s) { return 2 + s % 20; });
    cfg.time_tol = pick(in, 0.25, [](uint8_t s, const gyrocal_estimator_config &) {
        return 0.01 + 0.01 * (s % 49);
    }, cfg);
    // The ls at sea costs O(lines x passes x columns x blocks) in result() (docs/estimators.md):
    // with the defaults, a long record and 16 lines took longer than libFuzzer's 30 s timeout
    // under ASan, and 4 declared lines refined over 3800 samples took 5 s of CPU per result.
    // Four lines and at most 512 samples in the sea record keep one result to about a second
    // (1024 samples took 4.5 s with the second pass); the search still runs, and a longer
    // record takes the SEA_OFF fallback, fuzzed too.
    cfg.max_lines = 4;
    const double fs = (cfg.sample_rate_hz > 0.0 && std::isfinite(cfg.sample_rate_hz)) ? cfg.sample_rate_hz : 100.0;
    cfg.max_record_s = std::fmin(cfg.max_record_s, 512.0 / fs);
    // The plan's priors (the references stage of the ls at sea) in half of the inputs, and a
    // bad one now and then, chosen from bytes already read so the committed corpus keeps its
    // meaning. A prior std below most fuzzed sigmas makes every channel a reference.
    if (cfg.min_periods % 2 == 0)
        for (int j = 0; j < GYROCAL_MAX_CHANNELS; ++j) {
            cfg.coupling_prior[j] = j == 1 ? -1.0 : 0.0;
            cfg.coupling_prior_std[j] = cfg.min_periods % 4 == 0 ? 1e-3 : 1e-9;
        }
    // (not at the default min_periods of 10: at % 7 == 3 every hand-written seed, which keeps
    // the default, failed create and fuzzed nothing past it)
    if (cfg.min_periods % 7 == 6) cfg.coupling_prior_std[static_cast<unsigned>(cfg.taper_periods) % 3u] = -1.0;
    return cfg;
}

// Deterministic analytic signal: the truth does not matter here, only that the data look
// like a dither experiment often enough to reach every branch of the estimators.
struct Signal {
    double t_first = 0.0, dt = 0.01;
    double amp = 0.087, w = 2.0 * M_PI / 20.0;
    double c[3] = {0, 0, 0}, q[3] = {0, 0, 0}, bias[3] = {0, 0, 0};
    double dist_amp = 0.0, dist_w = 0.0;
    double noise = 0.0;
    uint32_t rng = 1;

    double uniform() {  // xorshift32 in (-0.5, 0.5)
        rng ^= rng << 13;
        rng ^= rng >> 17;
        rng ^= rng << 5;
        return (rng + 0.5) / 4294967296.0 - 0.5;
    }
    void sample(int64_t n, double &t, double &theta, double g[3]) {
        const double tau = static_cast<double>(n) * dt;
        t = t_first + tau;
        theta = amp * std::sin(w * tau);
        const double rate = amp * w * std::cos(w * tau);
        const double dist = dist_amp * std::sin(dist_w * tau + 0.3);
        for (int k = 0; k < 3; ++k) g[k] = c[k] * rate + q[k] * w * theta + bias[k] + dist + noise * uniform();
    }
};

Signal make_signal(Reader &in, const gyrocal_estimator_config &cfg) {
    Signal s;
    const bool usable = cfg.sample_rate_hz > 0.0 && std::isfinite(cfg.sample_rate_hz);
    s.dt = usable ? 1.0 / cfg.sample_rate_hz : 0.01;
    const uint8_t ts = in.u8();
    s.t_first = ts < 200 ? (ts - 100.0) * 0.37 : in.f64();
    static const double amp_factor[8] = {1.0, 1.0, 1.0, 0.5, 0.0, 0.04, 1.3, 0.06};
    static const double period_factor[8] = {1.0, 1.0, 1.0, 1.003, 0.98, 1.2, 0.5, 1.0001};
    const double theta0 = std::isfinite(cfg.dither_amplitude_rad) ? cfg.dither_amplitude_rad : 0.087;
    const double T0 = (std::isfinite(cfg.dither_period_s) && cfg.dither_period_s > 0.0) ? cfg.dither_period_s : 20.0;
    s.amp = theta0 * amp_factor[in.u8() % 8];
    s.w = 2.0 * M_PI / (T0 * period_factor[in.u8() % 8]);
    for (int k = 0; k < 3; ++k) {
        s.c[k] = (k == 1 ? -1.0 : 0.0) + 1e-5 * in.i8();
        s.q[k] = 1e-5 * in.i8();
        s.bias[k] = 1e-6 * in.i8();
    }
    s.dist_amp = 1e-4 * in.u8();
    s.dist_w = cfg.n_disturbances > 0 && std::isfinite(cfg.disturbance_hz[0]) ? 2.0 * M_PI * cfg.disturbance_hz[0] : 0.0;
    s.noise = 1e-6 * in.u8();
    s.rng = in.u32() | 1u;
    return s;
}

struct Record {  // the accepted samples, row-major
    std::vector<double> t, theta, g;
    void clear() {
        t.clear();
        theta.clear();
        g.clear();
    }
    size_t size() const { return t.size(); }
};

void check_result(gyrocal_estimator *e, const gyrocal_estimator_config &cfg, gyrocal_status st,
                  const gyrocal_dither_result &r) {
    FUZZ_CHECK(fuzz::status_in(st, GYROCAL_OK, GYROCAL_E_INSUFFICIENT_DATA, GYROCAL_E_NO_DITHER),
               "result status");
    const int64_t n = gyrocal_estimator_samples(e);
    FUZZ_CHECK(r.struct_size == sizeof r, "result struct_size");
    FUZZ_CHECK(r.channels == cfg.channels, "result channels");
    FUZZ_CHECK((r.flags & ~kKnownFlags) == 0u, "unknown flag bits");
    FUZZ_CHECK(r.periods >= 0 && r.samples_used >= 0 && r.samples_used <= n, "counts");
    FUZZ_CHECK(r.n_nonfinite >= 0 && r.n_saturated >= 0 && r.n_nonfinite + r.n_saturated <= n, "bad-sample counts");
    FUZZ_CHECK(((r.flags & GYROCAL_FLAG_NONFINITE) != 0) == (r.n_nonfinite > 0), "NONFINITE flag vs count");
    FUZZ_CHECK(((r.flags & GYROCAL_FLAG_SATURATED) != 0) == (r.n_saturated > 0), "SATURATED flag vs count");
    FUZZ_CHECK(((r.flags & GYROCAL_FLAG_FEW_PERIODS) != 0) == (r.periods < cfg.min_periods), "FEW_PERIODS flag");
    if (cfg.saturation_rad_s == 0.0) FUZZ_CHECK(r.n_saturated == 0, "saturation off");
    if (r.periods < 2) FUZZ_CHECK(st == GYROCAL_E_INSUFFICIENT_DATA, "fewer than 2 periods is insufficient");
    if (st == GYROCAL_E_NO_DITHER) FUZZ_CHECK(r.flags & GYROCAL_FLAG_NO_DITHER, "NO_DITHER status without flag");
    if (st == GYROCAL_OK) FUZZ_CHECK(!(r.flags & GYROCAL_FLAG_NO_DITHER), "NO_DITHER flag on success");
    if (st != GYROCAL_OK) {
        const char *m = gyrocal_estimator_last_error(e);
        FUZZ_CHECK(fuzz::is_message(m) && m[0] != '\0', "a failed result has a message");
        for (int c = 0; c < cfg.channels; ++c) FUZZ_CHECK(std::isnan(r.coupling[c]), "failed result: NaN estimates");
    }
    if (st == GYROCAL_OK && cfg.method == GYROCAL_METHOD_LS)
        FUZZ_CHECK(!(r.flags & GYROCAL_FLAG_NOT_SETTLED), "NOT_SETTLED is paper only");
    if (cfg.method == GYROCAL_METHOD_PAPER)
        for (int c = 0; c < cfg.channels; ++c)
            FUZZ_CHECK(std::isnan(r.noise_rad_s[c]) && std::isnan(r.bias_rad_s[c]), "paper: noise and bias NaN");
}

gyrocal_status checked_result(gyrocal_estimator *e, const gyrocal_estimator_config &cfg,
                              gyrocal_dither_result &r) {
    std::memset(&r, 0xA5, sizeof r);  // result() must fill every byte it reports
    const gyrocal_status st = gyrocal_estimator_result(e, &r);
    check_result(e, cfg, st, r);
    return st;
}

// The timing rule of docs/estimators.md, evaluated exactly as specified.
bool on_grid(double t, double t_first, int64_t n, double dt, double tol) {
    const double expected = t_first + static_cast<double>(n) * dt;
    return std::fabs(t - expected) <= tol;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    Reader in(data, size);
    const gyrocal_estimator_config cfg = make_config(in);

    gyrocal_estimator *e = reinterpret_cast<gyrocal_estimator *>(&in);  // must be cleared
    const gyrocal_status cs = gyrocal_estimator_create(&cfg, &e);
    if (cs != GYROCAL_OK) {
        FUZZ_CHECK(fuzz::status_in(cs, GYROCAL_E_INVALID_ARG, GYROCAL_E_NO_MEMORY), "create status");
        FUZZ_CHECK(e == nullptr, "no handle after a failed create");
        const char *m = gyrocal_create_error();
        FUZZ_CHECK(fuzz::is_message(m) && m[0] != '\0', "a failed create has a message");
        if (cs == GYROCAL_E_INVALID_ARG) FUZZ_CHECK(std::strstr(m, "config") != nullptr, "message names the config");
        return 0;
    }
    FUZZ_CHECK(e != nullptr, "handle after create");
    FUZZ_CHECK(gyrocal_estimator_samples(e) == 0, "fresh estimator is empty");

    Signal sig = make_signal(in, cfg);
    const double dt = 1.0 / cfg.sample_rate_hz;
    const double tol = cfg.time_tol * dt;
    const int nch = cfg.channels;

    Record rec;
    rec.t.reserve(kMaxSamples);
    rec.theta.reserve(kMaxSamples);
    rec.g.reserve(3 * kMaxSamples);
    std::vector<double> tb, thb, gb;
    tb.reserve(2 * 4096 + 2);
    thb.reserve(3 * 4096 + 3);
    gb.reserve(5 * 4096 + 5);
    int64_t gen_index = 0;  // generator sample index: continues across pushes
    size_t pushed_total = 0;
    gyrocal_dither_result r, r2;
    int results_left = kMaxResults;

    for (int op_count = 0; op_count < kMaxOps && !in.done() && pushed_total < kMaxSamples; ++op_count) {
        const uint8_t op = in.u8();
        if (op < 140) {
            size_t len = 1 + in.u16() % 4096;
            if (len > kMaxSamples - pushed_total) len = kMaxSamples - pushed_total;
            pushed_total += len;
            const uint8_t layout = in.u8() % 4;
            // Row-major staging of the chunk, then perturbations.
            std::vector<double> t(len), th(len), g(3 * len);
            // The generator resumes at the first rejected sample of the last push (the data
            // after it were not consumed), so the record stays on the generator's grid.
            for (size_t i = 0; i < len; ++i) sig.sample(gen_index + static_cast<int64_t>(i), t[i], th[i], &g[3 * i]);
            const uint8_t np = in.u8();
            const int perturbations = np < 160 ? 0 : 1 + np % 3;
            for (int p = 0; p < perturbations; ++p) {
                const size_t at = in.u16() % len;
                const uint8_t kind = in.u8();
                const int ch = kind / 16 % 3;
                switch (kind % 10) {
                case 0: g[3 * at + ch] = NAN; break;
                case 1: th[at] = (kind & 1) ? INFINITY : -INFINITY; break;
                case 2: g[3 * at + ch] = (kind & 1 ? -1.0 : 1.0) * (cfg.saturation_rad_s > 0.0 ? cfg.saturation_rad_s : 1e300); break;
                case 3: g[3 * at + ch] = in.f64(); break;
                case 4: th[at] = in.f64(); break;
                case 5: t[at] += 0.01 * in.i8() * dt; break;
                case 6: t[at] = at > 0 ? t[at - 1] : t[at] - dt; break;
                case 7: t[at] += dt * (1 + in.u8() % 5); break;
                case 8: t[at] = in.f64(); break;
                default: t[at] = NAN; break;
                }
            }
            // Lay the chunk out in memory in one of four ways.
            const double *tp, *thp, *gp;
            ptrdiff_t ts, ths, grs, gcs;
            tb.assign(2 * len, 0.0);
            thb.assign(3 * len, 0.0);
            gb.assign(5 * len, 0.0);
            switch (layout) {
            case 0:  // contiguous row-major
                tp = t.data(), ts = 1, thp = th.data(), ths = 1, gp = g.data(), grs = 3, gcs = 1;
                break;
            case 1:  // channel-major gyro block
                for (size_t i = 0; i < len; ++i)
                    for (int c = 0; c < 3; ++c) gb[c * len + i] = g[3 * i + c];
                tp = t.data(), ts = 1, thp = th.data(), ths = 1, gp = gb.data(), grs = 1,
                gcs = static_cast<ptrdiff_t>(len);
                break;
            case 2:  // interleaved with padding
                for (size_t i = 0; i < len; ++i) {
                    tb[2 * i] = t[i];
                    thb[3 * i] = th[i];
                    for (int c = 0; c < 3; ++c) gb[5 * i + c] = g[3 * i + c];
                }
                tp = tb.data(), ts = 2, thp = thb.data(), ths = 3, gp = gb.data(), grs = 5, gcs = 1;
                break;
            default:  // stored backwards, read with negative strides
                for (size_t i = 0; i < len; ++i) {
                    tb[len - 1 - i] = t[i];
                    thb[len - 1 - i] = th[i];
                    for (int c = 0; c < 3; ++c) gb[3 * (len - 1 - i) + (2 - c)] = g[3 * i + c];
                }
                tp = tb.data() + (len - 1), ts = -1, thp = thb.data() + (len - 1), ths = -1;
                gp = gb.data() + 3 * (len - 1) + 2, grs = -3, gcs = -1;
                break;
            }
            const int64_t before = gyrocal_estimator_samples(e);
            const double t_first = before == 0 ? t[0] : rec.t[0];
            const gyrocal_status st = gyrocal_estimator_push(e, len, tp, ts, thp, ths, gp, grs, gcs);
            FUZZ_CHECK(fuzz::status_in(st, GYROCAL_OK, GYROCAL_E_TIME), "push status");
            const int64_t after = gyrocal_estimator_samples(e);
            const size_t accepted = static_cast<size_t>(after - before);
            FUZZ_CHECK(after >= before && accepted <= len, "accepted count");
            if (st == GYROCAL_OK) {
                FUZZ_CHECK(accepted == len, "OK push keeps every sample");
            } else {
                FUZZ_CHECK(accepted < len, "TIME push stops at a sample");
                const char *m = gyrocal_estimator_last_error(e);
                FUZZ_CHECK(fuzz::is_message(m) && std::strstr(m, "sample") != nullptr, "TIME message names the sample");
                const double bad_first = before == 0 && accepted == 0 ? t[0] : t_first;
                FUZZ_CHECK(!on_grid(t[accepted], bad_first, before + static_cast<int64_t>(accepted), dt, tol) ||
                               !std::isfinite(t[accepted]),
                           "the rejected sample is off the grid");
            }
            for (size_t i = 0; i < accepted; ++i) {
                FUZZ_CHECK(on_grid(t[i], before == 0 ? t[0] : t_first, before + static_cast<int64_t>(i), dt, tol),
                           "an accepted sample is on the grid");
                rec.t.push_back(t[i]);
                rec.theta.push_back(th[i]);
                for (int c = 0; c < 3; ++c) rec.g.push_back(g[3 * i + c]);
            }
            gen_index += static_cast<int64_t>(accepted);
        } else if (op < 180) {
            if (results_left-- > 0) checked_result(e, cfg, r);
        } else if (op < 190) {
            gyrocal_estimator_reset(e);
            FUZZ_CHECK(gyrocal_estimator_samples(e) == 0, "reset empties");
            rec.clear();
            gen_index = 0;
        } else if (op < 200) {
            const int64_t before = gyrocal_estimator_samples(e);
            double t1 = 0.0, th1 = 0.0, g1[3] = {0, 0, 0};
            FUZZ_CHECK(gyrocal_estimator_push(e, 1, nullptr, 1, &th1, 1, g1, 3, 1) == GYROCAL_E_NULL, "NULL t");
            FUZZ_CHECK(gyrocal_estimator_push(e, 1, &t1, 1, nullptr, 1, g1, 3, 1) == GYROCAL_E_NULL, "NULL dither");
            FUZZ_CHECK(gyrocal_estimator_push(e, 1, &t1, 1, &th1, 1, nullptr, 3, 1) == GYROCAL_E_NULL, "NULL gyro");
            FUZZ_CHECK(gyrocal_estimator_push(e, 1, &t1, 0, &th1, 1, g1, 3, 1) == GYROCAL_E_INVALID_ARG, "t stride 0");
            FUZZ_CHECK(gyrocal_estimator_push(e, 1, &t1, 1, &th1, 0, g1, 3, 1) == GYROCAL_E_INVALID_ARG, "dither stride 0");
            FUZZ_CHECK(gyrocal_estimator_push(e, 1, &t1, 1, &th1, 1, g1, 0, 1) == GYROCAL_E_INVALID_ARG, "row stride 0");
            if (nch > 1)
                FUZZ_CHECK(gyrocal_estimator_push(e, 1, &t1, 1, &th1, 1, g1, 3, 0) == GYROCAL_E_INVALID_ARG,
                           "channel stride 0");
            FUZZ_CHECK(gyrocal_estimator_result(e, nullptr) == GYROCAL_E_NULL, "NULL result");
            FUZZ_CHECK(std::strlen(gyrocal_estimator_last_error(e)) > 0, "NULL message");
            FUZZ_CHECK(gyrocal_estimator_samples(e) == before, "rejected calls keep nothing");
        } else if (op < 210) {
            FUZZ_CHECK(gyrocal_estimator_push(e, 0, nullptr, 0, nullptr, 0, nullptr, 0, 0) == GYROCAL_OK, "n = 0");
        } else if ((results_left -= 2) >= 0) {
            const gyrocal_status a = checked_result(e, cfg, r);
            const gyrocal_status b = checked_result(e, cfg, r2);
            FUZZ_CHECK(a == b && std::memcmp(&r, &r2, sizeof r) == 0, "result() does not change the state");
        }
        FUZZ_CHECK(gyrocal_estimator_samples(e) == static_cast<int64_t>(rec.size()), "sample count == record");
    }

    // The whole record in one chunk, into a fresh estimator: bitwise the same result.
    const gyrocal_status final_status = checked_result(e, cfg, r);
    gyrocal_estimator *whole = nullptr;
    FUZZ_CHECK(gyrocal_estimator_create(&cfg, &whole) == GYROCAL_OK, "the same config creates twice");
    const gyrocal_status st = gyrocal_estimator_push(whole, rec.size(), rec.t.data(), 1, rec.theta.data(), 1,
                                                     rec.g.data(), 3, 1);
    FUZZ_CHECK(st == GYROCAL_OK || rec.size() == 0, "the accepted samples are accepted again");
    FUZZ_CHECK(gyrocal_estimator_samples(whole) == static_cast<int64_t>(rec.size()), "replayed count");
    const gyrocal_status whole_status = checked_result(whole, cfg, r2);
    FUZZ_CHECK(final_status == whole_status, "one chunk vs many: same status");
    FUZZ_CHECK(std::memcmp(&r, &r2, sizeof r) == 0, "one chunk vs many: bitwise identical result");
    gyrocal_estimator_destroy(whole);
    gyrocal_estimator_destroy(e);
    return 0;
}

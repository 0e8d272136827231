// libFuzzer harness of the estimator's saved state (gyrocal_estimator_state_load,
// estimator_state.cpp; docs/estimators.md "Pickling").
//
// Input: the first byte selects the mode, the second a base estimator (four configurations:
// ls at sea, ls plain, paper, ls one channel) and bytes 3-4 how many samples of a fixed test
// signal it has seen when its state is saved.
//   mode 0: the rest is a blob handed to gyrocal_estimator_state_load as it is;
//   mode 1: the rest is a list of (offset u16, value u8) edits of the base blob's state (the
//           part behind the configuration), CRC-32 re-stamped, so the content checks behind
//           the CRC are reached;
//   mode 2: the base blob's configuration replaced by that of another base (byte 5), CRC
//           re-stamped: a state that does not belong to its configuration;
//   mode 3: the base blob cut or extended to the length in bytes 5-6.
// Invariants: load returns OK or INVALID_ARG (NO_MEMORY allowed), a failure leaves *out NULL
// with a message; an accepted blob saves back to exactly the same bytes, takes more samples
// and gives a result with a documented status; the unedited base blob resumes bitwise (the
// same continuation into the original and the copy gives memcmp-equal results).
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "fuzz_input.hpp"
#include "internal/estimator_state.hpp"

namespace {

using fuzz::Reader;

constexpr size_t kSignal = 3000;  // samples of the test signal: 20 Hz, T0 = 4 s (80 per period)
constexpr int kBases = 4;

uint32_t crc32(const unsigned char *p, size_t n) {
    uint32_t c = 0xFFFFFFFFu;
    for (size_t i = 0; i < n; ++i) {
        c ^= p[i];
        for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
    }
    return ~c;
}

void restamp(std::vector<unsigned char> &b) {
    const uint32_t c = crc32(b.data(), b.size() - 4);
    std::memcpy(b.data() + b.size() - 4, &c, 4);
}

struct Signal {
    std::vector<double> t, dither, gyro;
    Signal() : t(kSignal), dither(kSignal), gyro(3 * kSignal) {
        const double w = 2.0 * M_PI / 4.0, theta0 = 0.05;
        uint32_t x = 12345;
        for (size_t i = 0; i < kSignal; ++i) {
            const double ti = static_cast<double>(i) / 20.0;
            t[i] = 100.0 + ti;
            dither[i] = theta0 * std::sin(w * ti);
            for (int c = 0; c < 3; ++c) {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                const double noise = 1e-6 * (static_cast<double>(x) / 4294967296.0 - 0.5);
                gyro[3 * i + c] = (1e-4 * (c + 1)) * theta0 * w * std::cos(w * ti) + noise;
            }
        }
        gyro[3 * 700] = NAN;   // a skipped sample
        gyro[3 * 1500 + 1] = 1e5;  // a spike
    }
};

const Signal &signal() {
    static const Signal s;
    return s;
}

gyrocal_estimator_config base_config(int which) {
    gyrocal_estimator_config cfg;
    gyrocal_estimator_config_init(&cfg);
    cfg.sample_rate_hz = 20.0;
    cfg.dither_period_s = 4.0;
    cfg.dither_amplitude_rad = 0.05;
    cfg.settle_s = 2.0;
    cfg.min_periods = 2;
    cfg.taper_periods = 2;
    cfg.max_record_s = 30.0;  // the sea record overflows inside the signal
    switch (which) {
    case 0: break;  // ls at sea
    case 1: cfg.kinematic_regressors = 0; cfg.max_lines = 0; break;
    case 2: cfg.method = GYROCAL_METHOD_PAPER; cfg.lpf_settle_s = 20.0; break;
    default: cfg.channels = 1; cfg.max_lines = 2; break;
    }
    return cfg;
}

void push(gyrocal_estimator *e, size_t from, size_t to) {
    if (from >= to) return;
    const Signal &s = signal();
    const gyrocal_status st = gyrocal_estimator_push(e, to - from, s.t.data() + from, 1, s.dither.data() + from, 1,
                                                     s.gyro.data() + 3 * from, 3, 1);
    FUZZ_CHECK(fuzz::status_in(st, GYROCAL_OK, GYROCAL_E_TIME), "push status");
}

gyrocal_status result(gyrocal_estimator *e, gyrocal_dither_result &r) {
    std::memset(&r, 0, sizeof r);
    const gyrocal_status st = gyrocal_estimator_result(e, &r);
    FUZZ_CHECK(fuzz::status_in(st, GYROCAL_OK, GYROCAL_E_INSUFFICIENT_DATA, GYROCAL_E_NO_DITHER), "result status");
    FUZZ_CHECK(st == GYROCAL_OK || fuzz::is_message(gyrocal_estimator_last_error(e)), "result message");
    return st;
}

std::vector<unsigned char> save(const gyrocal_estimator *e) {
    std::vector<unsigned char> b(gyrocal_estimator_state_size(e));
    FUZZ_CHECK(gyrocal_estimator_state_save(e, b.data(), b.size()) == GYROCAL_OK, "save");
    return b;
}

// Loads blob; on success checks the round trip and runs the estimator on. Returns the handle
// (or NULL) for the caller's own checks.
gyrocal_estimator *check_load(const std::vector<unsigned char> &blob) {
    gyrocal_estimator *e = reinterpret_cast<gyrocal_estimator *>(&e);  // must become NULL on failure
    const gyrocal_status st = gyrocal_estimator_state_load(blob.empty() ? nullptr : blob.data(), blob.size(), &e);
    if (blob.empty()) {
        FUZZ_CHECK(st == GYROCAL_E_NULL && e == nullptr, "NULL buf");
        return nullptr;
    }
    FUZZ_CHECK(fuzz::status_in(st, GYROCAL_OK, GYROCAL_E_INVALID_ARG, GYROCAL_E_NO_MEMORY), "load status");
    if (st != GYROCAL_OK) {
        FUZZ_CHECK(e == nullptr, "a failed load leaves *out NULL");
        FUZZ_CHECK(fuzz::is_message(gyrocal_create_error()) && gyrocal_create_error()[0] != '\0', "load message");
        return nullptr;
    }
    FUZZ_CHECK(save(e) == blob, "an accepted state saves back to the same bytes");
    return e;
}

void run_on(gyrocal_estimator *e) {
    gyrocal_dither_result r;
    (void)result(e, r);
    const int64_t at = gyrocal_estimator_samples(e);
    if (at >= 0 && static_cast<uint64_t>(at) < kSignal)
        push(e, static_cast<size_t>(at), std::min<size_t>(kSignal, static_cast<size_t>(at) + 200));
    (void)result(e, r);
}

void write_seed(const std::string &dir, const std::string &name, const std::vector<unsigned char> &bytes) {
    const std::string path = dir + "/" + name;
    FILE *f = std::fopen(path.c_str(), "wb");
    FUZZ_CHECK(f != nullptr, "seed directory writable");
    FUZZ_CHECK(std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size(), "seed written");
    std::fclose(f);
}

// The seed corpus, written by this build (a blob is only valid for the build that wrote it):
// mode 0 inputs holding whole blobs of each base at a few points of the signal (small enough
// for fuzz.sh's -max_len), and mode 1-3 descriptors.
void write_seeds(const std::string &dir) {
    const size_t cuts[] = {0, 41, 90};
    for (int which = 0; which < kBases; ++which) {
        for (size_t cut : cuts) {
            const gyrocal_estimator_config cfg = base_config(which);
            gyrocal_estimator *e = nullptr;
            FUZZ_CHECK(gyrocal_estimator_create(&cfg, &e) == GYROCAL_OK, "base config");
            push(e, 0, cut);
            std::vector<unsigned char> in{0};
            const std::vector<unsigned char> blob = save(e);
            in.insert(in.end(), blob.begin(), blob.end());
            write_seed(dir, "seed-blob-" + std::to_string(which) + "-" + std::to_string(cut) + ".bin", in);
            gyrocal_estimator_destroy(e);
        }
        const unsigned char c1 = static_cast<unsigned char>(1234 & 0xFF), c2 = static_cast<unsigned char>(1234 >> 8);
        const unsigned char w = static_cast<unsigned char>(which);
        write_seed(dir, "seed-edit-" + std::to_string(which) + ".bin", {1, w, c1, c2, 8, 0, 7});
        write_seed(dir, "seed-swap-" + std::to_string(which) + ".bin", {2, w, c1, c2, static_cast<unsigned char>(which + 1)});
        write_seed(dir, "seed-cut-" + std::to_string(which) + ".bin", {3, w, c1, c2, 0x40, 0x01});
    }
}

}  // namespace

// GYROCAL_FUZZ_WRITE_SEEDS=DIR: write the seed corpus into DIR and exit (scripts/fuzz.sh
// does so before each run, tests/fuzz/corpus/estimator_state holds a committed copy).
extern "C" int LLVMFuzzerInitialize(int *, char ***) {
    if (const char *dir = std::getenv("GYROCAL_FUZZ_WRITE_SEEDS")) {
        write_seeds(dir);
        std::exit(0);
    }
    return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    if (size < 4) return 0;
    Reader in(data, size);
    const int mode = in.u8() % 4;
    if (mode == 0) {
        std::vector<unsigned char> blob(data + 1, data + size);
        if (gyrocal_estimator *e = check_load(blob)) {
            run_on(e);
            gyrocal_estimator_destroy(e);
        }
        return 0;
    }
    const int which = in.u8() % kBases;
    const size_t cut = in.u16() % (kSignal + 1);
    const gyrocal_estimator_config cfg = base_config(which);
    gyrocal_estimator *orig = nullptr;
    FUZZ_CHECK(gyrocal_estimator_create(&cfg, &orig) == GYROCAL_OK, "base config");
    push(orig, 0, cut);
    std::vector<unsigned char> blob = save(orig);
    const size_t config_end = gyrocal::kStateConfigOffset + gyrocal::state_config_bytes();
    FUZZ_CHECK(blob.size() > config_end + 4, "blob layout");
    bool edited = false;
    if (mode == 1) {
        const size_t span = blob.size() - 4 - config_end;
        while (!in.done()) {
            const size_t off = config_end + in.u16() % span;
            const uint8_t v = in.u8();
            edited = edited || blob[off] != v;
            blob[off] = v;
        }
        restamp(blob);
    } else if (mode == 2) {
        const int other = in.u8() % kBases;
        const gyrocal_estimator_config ocfg = base_config(other);
        gyrocal_estimator *o = nullptr;
        FUZZ_CHECK(gyrocal_estimator_create(&ocfg, &o) == GYROCAL_OK, "other config");
        const std::vector<unsigned char> ob = save(o);
        gyrocal_estimator_destroy(o);
        std::memcpy(blob.data() + gyrocal::kStateConfigOffset, ob.data() + gyrocal::kStateConfigOffset,
                    config_end - gyrocal::kStateConfigOffset);
        edited = other != which;
        restamp(blob);
    } else {
        const size_t len = in.u16();
        edited = len != blob.size();
        blob.resize(len, 0);
    }
    gyrocal_estimator *copy = check_load(blob);
    FUZZ_CHECK(edited || copy != nullptr, "an unedited state loads");
    if (copy != nullptr && !edited) {
        // Bitwise resumption: the same continuation into both.
        push(orig, cut, kSignal);
        push(copy, cut, kSignal);
        gyrocal_dither_result a, b;
        FUZZ_CHECK(result(orig, a) == result(copy, b), "same status");
        FUZZ_CHECK(std::memcmp(&a, &b, sizeof a) == 0, "resumed bitwise");
    } else if (copy != nullptr) {
        run_on(copy);
    }
    gyrocal_estimator_destroy(copy);
    gyrocal_estimator_destroy(orig);
    return 0;
}

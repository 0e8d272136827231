// libFuzzer harness of the compensator.
//
// Input (front to back, see fuzz_input.hpp): create attempts from C or M (near-identity,
// raw, scaled by huge or tiny powers, singular, random, permutation matrices; bias NULL,
// small, raw), then operations on one buffer the harness owns: apply_rate,
// apply_increment, drift_equivalent with any n, offset and stride (valid ones kept inside
// the buffer, invalid ones |stride| < 3 or in-place with unequal strides), apply1, updates
// with any matrix, get with any NULL combination, and NULL handles.
// Invariants: the documented status for every call; failed calls change nothing (neither
// the buffer nor the calibration); get() returns exactly what create/update was given; a
// published C and M are finite and inverse to each other; block outputs equal apply1
// bitwise (docs/compensation.md); increments and the drift-equivalent form match a
// long-double reference.
#include <cmath>
#include <cstring>
#include <limits>
#include <utility>
#include <vector>

#include "fuzz_input.hpp"

namespace {

using fuzz::Reader;

constexpr int kBuf = 1536;  // doubles
constexpr int kMaxOps = 300;

void read_matrix(Reader &in, double A[9]) {
    const uint8_t kind = in.u8();
    switch (kind % 8) {
    case 0:
    case 1:
    case 2:  // near identity: what a real calibration looks like
        for (int i = 0; i < 9; ++i) A[i] = (i % 4 == 0 ? 1.0 : 0.0) + 1e-4 * in.i8();
        break;
    case 3:  // raw
        for (int i = 0; i < 9; ++i) A[i] = in.f64();
        break;
    case 4: {  // well conditioned, but scaled by a huge or tiny power of two
        const double scale = std::ldexp(1.0, in.i8() * 9);  // 2^-1152 .. 2^1143
        for (int i = 0; i < 9; ++i) A[i] = scale * ((i % 4 == 0 ? 1.0 : 0.0) + 1e-3 * in.i8());
        break;
    }
    case 5: {  // singular or nearly: row 2 = k row 0 + tiny
        for (int i = 0; i < 6; ++i) A[i] = in.i8() / 64.0;
        const double k = in.i8() / 16.0;
        const int e = in.u8() % 64;
        const double eps = std::ldexp(1.0, -e) * in.i8();
        for (int j = 0; j < 3; ++j) A[6 + j] = k * A[j] + eps * (j == 2);
        break;
    }
    case 6:  // random entries
        for (int i = 0; i < 9; ++i) A[i] = in.i8() / 32.0;
        break;
    default: {  // signed permutation
        static const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
        const int *p = perms[in.u8() % 6];
        const uint8_t signs = in.u8();
        for (int i = 0; i < 9; ++i) A[i] = 0.0;
        for (int i = 0; i < 3; ++i) A[3 * i + p[i]] = ((signs >> i) & 1) ? -1.0 : 1.0;
        break;
    }
    }
}

// Returns NULL, or b filled.
const double *read_bias(Reader &in, double b[3]) {
    const uint8_t kind = in.u8();
    switch (kind % 4) {
    case 0: return nullptr;
    case 1:
        for (int i = 0; i < 3; ++i) b[i] = 1e-5 * in.i8();
        return b;
    case 2:
        for (int i = 0; i < 3; ++i) b[i] = in.f64();
        return b;
    default:
        b[0] = b[1] = b[2] = 0.0;
        return b;
    }
}

bool all_finite(const double *p, int n) {
    for (int i = 0; i < n; ++i)
        if (!std::isfinite(p[i])) return false;
    return true;
}

struct Calibration {
    double C[9], M[9], b[3];
};

Calibration get(gyrocal_compensator *comp) {
    Calibration c;
    FUZZ_CHECK(gyrocal_compensator_get(comp, c.C, c.M, c.b) == GYROCAL_OK, "get");
    return c;
}

bool same(const Calibration &a, const Calibration &b) { return std::memcmp(&a, &b, sizeof a) == 0; }

// What a successful create/update must publish.
void check_published(gyrocal_compensator *comp, const double *given, bool is_model, const double *bias) {
    const Calibration c = get(comp);
    FUZZ_CHECK(std::memcmp(is_model ? c.M : c.C, given, 9 * sizeof(double)) == 0, "get returns the matrix given");
    const double zero[3] = {0.0, 0.0, 0.0};
    FUZZ_CHECK(std::memcmp(c.b, bias ? bias : zero, sizeof c.b) == 0, "get returns the bias given");
    FUZZ_CHECK(all_finite(c.C, 9) && all_finite(c.M, 9), "an accepted calibration has finite C and M");
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
            // Relative to the terms, plus what rounding an inverse entry into the subnormal
            // range (absolute error up to 2^-1075 ~ 2.5e-324) contributes through the other
            // factor of its products.
            long double s = 0.0L, mag = 0.0L, other = 0.0L;
            for (int k = 0; k < 3; ++k) {
                const long double ck = c.C[3 * i + k], mk = c.M[3 * k + j];
                s += ck * mk;
                mag += fabsl(ck * mk);
                other += fabsl(ck) + fabsl(mk);
            }
            FUZZ_CHECK(fabsl(s - (i == j ? 1.0L : 0.0L)) <= 1e-6L * mag + 1e-323L * other + 1e-300L, "C M = I");
        }
}

void check_failed(gyrocal_compensator *comp, gyrocal_status st, const Calibration &before) {
    FUZZ_CHECK(fuzz::is_message(gyrocal_compensator_last_error(comp)) && gyrocal_compensator_last_error(comp)[0] != '\0',
               "a failure has a message");
    (void)st;
    FUZZ_CHECK(same(get(comp), before), "a failed update changes nothing");
}

bool stride_ok(ptrdiff_t s) { return s >= 3 || s <= -3; }

ptrdiff_t read_stride(Reader &in) {
    static const ptrdiff_t table[16] = {3, 3, 3, 4, 5, 7, 12, -3, -4, -6, 0, 1, 2, -1, -2, 3};
    const uint8_t s = in.u8();
    if (s >= 250) return static_cast<ptrdiff_t>(in.i32());  // raw: only used when invalid
    return table[s % 16];
}

// Places n samples of stride s in [0, kBuf): returns the offset of sample 0 and shrinks n
// until it fits. Invalid strides get any offset (nothing must be touched).
int place(Reader &in, size_t &n, ptrdiff_t s) {
    if (!stride_ok(s)) return static_cast<int>(in.u16() % (kBuf - 3));
    const ptrdiff_t as = s < 0 ? -s : s;
    while (n > 0 && static_cast<ptrdiff_t>(n - 1) * as + 3 > kBuf) --n;
    const ptrdiff_t span = n > 0 ? static_cast<ptrdiff_t>(n - 1) * as + 3 : 3;
    const int slack = static_cast<int>(kBuf - span);
    const int base = slack > 0 ? static_cast<int>(in.u16() % (slack + 1)) : 0;
    return s > 0 ? base : base + static_cast<int>(span - 3);  // negative: sample 0 at the top
}

// Index set of a block (for the overlap test).
void mark(std::vector<unsigned char> &used, int off, ptrdiff_t s, size_t n) {
    for (size_t i = 0; i < n; ++i)
        for (int j = 0; j < 3; ++j) used[static_cast<size_t>(off + static_cast<ptrdiff_t>(i) * s + j)] = 1;
}

bool moderate(const double *x, int n) {
    for (int i = 0; i < n; ++i)
        if (!(std::fabs(x[i]) < 1e100)) return false;
    return true;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    Reader in(data, size);
    gyrocal_compensator *comp = nullptr;
    for (int attempt = 0; attempt < 4 && comp == nullptr && !in.done(); ++attempt) {
        double A[9], b[3];
        const bool is_model = in.u8() & 1;
        read_matrix(in, A);
        const double *bias = read_bias(in, b);
        gyrocal_compensator *out = reinterpret_cast<gyrocal_compensator *>(&in);  // must be cleared
        const gyrocal_status st = is_model ? gyrocal_compensator_create_from_model(A, bias, &out)
                                           : gyrocal_compensator_create_from_correction(A, bias, &out);
        if (st != GYROCAL_OK) {
            FUZZ_CHECK(fuzz::status_in(st, GYROCAL_E_INVALID_ARG, GYROCAL_E_SINGULAR), "create status");
            FUZZ_CHECK(out == nullptr, "no handle after a failed create");
            FUZZ_CHECK(gyrocal_create_error()[0] != '\0', "create failure message");
            const bool finite = all_finite(A, 9) && (bias == nullptr || all_finite(bias, 3));
            FUZZ_CHECK(finite == (st == GYROCAL_E_SINGULAR), "INVALID_ARG iff a non-finite entry");
            continue;
        }
        FUZZ_CHECK(all_finite(A, 9) && (bias == nullptr || all_finite(bias, 3)), "non-finite input accepted");
        comp = out;
        check_published(comp, A, is_model, bias);
    }
    if (comp == nullptr) return 0;

    std::vector<double> buf(kBuf), saved(kBuf), ref(3);
    std::vector<unsigned char> in_used(kBuf), out_used(kBuf);
    for (int i = 0; i < kBuf; ++i) buf[i] = std::sin(0.37 * i);

    for (int op_count = 0; op_count < kMaxOps && !in.done(); ++op_count) {
        const uint8_t op = in.u8();
        if (op < 120) {  // block functions
            const int which = op % 3;  // 0 rate, 1 increment, 2 drift-equivalent
            size_t n = in.u8() % 97;
            const ptrdiff_t is = read_stride(in);
            const uint8_t inplace = in.u8();
            const ptrdiff_t os = (inplace & 3) == 0 ? is : read_stride(in);
            size_t n_in = n, n_out = n;
            const int ioff = place(in, n_in, is);
            int ooff = (inplace & 3) == 0 ? ioff : place(in, n_out, os);
            n = n_in < n_out ? n_in : n_out;
            if ((inplace & 3) == 0) ooff = ioff;
            const double dt = (in.u8() < 220) ? 0.01 : in.f64();
            // Fill the input with plausible rates, sometimes raw values.
            if (stride_ok(is))
                for (size_t i = 0; i < n; ++i)
                    for (int j = 0; j < 3; ++j) {
                        const uint8_t v = in.u8();
                        buf[static_cast<size_t>(ioff + static_cast<ptrdiff_t>(i) * is + j)] = v < 240 ? (v - 120) * 1e-3 : in.f64();
                    }
            saved = buf;
            const double *ip = buf.data() + ioff;
            double *opp = buf.data() + ooff;
            // Partial overlap of the input and output blocks (their element extents meet, not
            // the exact in-place case) is refused since issue 14, as gyrocal.h documents.
            auto extent = [](int off, ptrdiff_t s, size_t rows) {
                const ptrdiff_t last = rows > 0 ? static_cast<ptrdiff_t>(rows - 1) * s : 0;
                return std::pair<ptrdiff_t, ptrdiff_t>(off + (last < 0 ? last : 0), off + (last > 0 ? last : 0) + 3);
            };
            const auto ei = extent(ioff, is, n), eo = extent(ooff, os, n);
            const bool partial = n > 0 && !(ip == opp && is == os) && ei.first < eo.second && eo.first < ei.second;
            const bool valid = stride_ok(is) && stride_ok(os) && !(ip == opp && is != os) && !partial &&
                               (which != 1 || (std::isfinite(dt) && dt > 0.0));
            const Calibration cal = get(comp);
            gyrocal_status st;
            if (which == 0) st = gyrocal_compensator_apply_rate(comp, n, ip, is, opp, os);
            else if (which == 1) st = gyrocal_compensator_apply_increment(comp, n, ip, is, opp, os, dt);
            else st = gyrocal_compensator_drift_equivalent(comp, n, ip, is, opp, os);
            if (!valid) {
                if (n > 0) FUZZ_CHECK(st == GYROCAL_E_INVALID_ARG, "invalid stride / in-place / dt rejected");
                else FUZZ_CHECK(st == GYROCAL_E_INVALID_ARG || st == GYROCAL_OK, "n = 0 with invalid arguments");
                if (st != GYROCAL_OK)
                    FUZZ_CHECK(gyrocal_compensator_last_error(comp)[0] != '\0', "block failure message");
                FUZZ_CHECK(std::memcmp(buf.data(), saved.data(), kBuf * sizeof(double)) == 0,
                           "a rejected call writes nothing");
                continue;
            }
            FUZZ_CHECK(st == GYROCAL_OK, "valid block call");
            // Nothing outside the output block is written.
            std::fill(in_used.begin(), in_used.end(), 0);
            std::fill(out_used.begin(), out_used.end(), 0);
            mark(in_used, ioff, is, n);
            mark(out_used, ooff, os, n);
            bool overlap = false;
            for (int i = 0; i < kBuf; ++i) {
                if (!out_used[i]) FUZZ_CHECK(std::memcmp(&buf[i], &saved[i], sizeof(double)) == 0, "write outside the block");
                overlap = overlap || (in_used[i] && out_used[i]);
            }
            const bool exact_inplace = ip == opp && is == os;
            if (overlap && !exact_inplace) continue;  // partial overlap: only "no crash" is promised
            for (size_t i = 0; i < n; ++i) {
                const double *x = saved.data() + ioff + static_cast<ptrdiff_t>(i) * is;
                const double *y = buf.data() + ooff + static_cast<ptrdiff_t>(i) * os;
                if (which == 0) {
                    double y1[3];
                    gyrocal_compensator_apply1(comp, x, y1);
                    for (int j = 0; j < 3; ++j) FUZZ_CHECK(fuzz::same_double(y[j], y1[j]), "block == apply1 bitwise");
                    continue;
                }
                if (!moderate(x, 3) || !moderate(cal.C, 9) || !moderate(cal.M, 9) || !moderate(cal.b, 3) ||
                    !(dt < 1e100))
                    continue;
                for (int r = 0; r < 3; ++r) {
                    // mag bounds every relative rounding the double evaluation can make: of b
                    // dt, of M - I (stored rounded once), and of the products and sums. A
                    // subnormal b dt is rounded by up to half the smallest subnormal, not
                    // relatively, and c multiplies that: sub bounds it (the fuzzer's b =
                    // 1.4e-309, dt = 0.01, c = 1.5e54: 3.8e-270 off, against 1e-14 mag =
                    // 2.1e-271; the compensator is right, the bound was not).
                    long double acc = 0.0L, mag = 0.0L, sub = 0.0L;
                    for (int j = 0; j < 3; ++j) {
                        const long double x_j = x[j];
                        if (which == 1) {
                            const long double c = cal.C[3 * r + j], beta = static_cast<long double>(cal.b[j]) * dt;
                            acc += c * (x_j - beta);
                            mag += fabsl(c) * (fabsl(x_j) + fabsl(beta));
                            sub += fabsl(c) * std::numeric_limits<double>::denorm_min();
                        } else {
                            const long double m = cal.M[3 * r + j], d = m - (r == j ? 1.0L : 0.0L);
                            acc += d * x_j;
                            mag += (fabsl(d) + fabsl(m)) * fabsl(x_j);
                        }
                    }
                    FUZZ_CHECK(fabsl(static_cast<long double>(y[r]) - acc) <= 1e-14L * mag + sub + 1e-300L,
                               which == 1 ? "increment vs reference" : "drift-equivalent vs reference");
                }
            }
        } else if (op < 170) {  // update
            double A[9], b[3];
            const bool is_model = op & 1;
            read_matrix(in, A);
            const double *bias = read_bias(in, b);
            const bool null_matrix = in.u8() >= 245;
            const Calibration before = get(comp);
            const gyrocal_status st =
                is_model ? gyrocal_compensator_update_model(comp, null_matrix ? nullptr : A, bias)
                         : gyrocal_compensator_update_correction(comp, null_matrix ? nullptr : A, bias);
            if (null_matrix) {
                FUZZ_CHECK(st == GYROCAL_E_NULL, "NULL matrix");
                check_failed(comp, st, before);
                continue;
            }
            const bool finite = all_finite(A, 9) && (bias == nullptr || all_finite(bias, 3));
            if (st != GYROCAL_OK) {
                FUZZ_CHECK(fuzz::status_in(st, GYROCAL_E_INVALID_ARG, GYROCAL_E_SINGULAR), "update status");
                FUZZ_CHECK(finite == (st == GYROCAL_E_SINGULAR), "INVALID_ARG iff a non-finite entry");
                check_failed(comp, st, before);
                continue;
            }
            FUZZ_CHECK(finite, "non-finite update accepted");
            check_published(comp, A, is_model, bias);
            // The applier picks the update up at its next call.
            const Calibration now = get(comp);
            double x[3] = {0.1, -0.2, 0.3}, y[3];
            gyrocal_compensator_apply1(comp, x, y);
            if (moderate(now.C, 9) && moderate(now.b, 3))
                for (int r = 0; r < 3; ++r) {
                    long double acc = 0.0L, mag = 0.0L;
                    for (int j = 0; j < 3; ++j) {
                        const long double t = static_cast<long double>(now.C[3 * r + j]) * (static_cast<long double>(x[j]) - now.b[j]);
                        acc += t;
                        mag += fabsl(t);
                    }
                    FUZZ_CHECK(fabsl(static_cast<long double>(y[r]) - acc) <= 1e-14L * mag + 1e-300L, "apply uses the update");
                }
        } else if (op < 190) {  // get with NULL combinations
            const uint8_t m = in.u8();
            double C[9], M[9], b[3];
            FUZZ_CHECK(gyrocal_compensator_get(comp, (m & 1) ? C : nullptr, (m & 2) ? M : nullptr,
                                               (m & 4) ? b : nullptr) == GYROCAL_OK,
                       "get with NULL outputs");
        } else if (op < 210) {  // apply1 in place inside the buffer
            const int off = in.u16() % (kBuf - 3);
            double y[3];
            gyrocal_compensator_apply1(comp, buf.data() + off, y);
            gyrocal_compensator_apply1(comp, buf.data() + off, buf.data() + off);
            for (int j = 0; j < 3; ++j) FUZZ_CHECK(fuzz::same_double(y[j], buf[static_cast<size_t>(off + j)]), "apply1 in place");
        } else if (op < 230) {  // NULL pointers
            const Calibration before = get(comp);
            double x[6] = {0, 0, 0, 0, 0, 0};
            FUZZ_CHECK(gyrocal_compensator_apply_rate(comp, 1, nullptr, 3, x, 3) == GYROCAL_E_NULL, "NULL in");
            FUZZ_CHECK(gyrocal_compensator_apply_rate(comp, 1, x, 3, nullptr, 3) == GYROCAL_E_NULL, "NULL out");
            FUZZ_CHECK(gyrocal_compensator_apply_increment(comp, 1, nullptr, 3, x, 3, 0.01) == GYROCAL_E_NULL, "NULL in");
            FUZZ_CHECK(gyrocal_compensator_drift_equivalent(comp, 1, x, 3, nullptr, 3) == GYROCAL_E_NULL, "NULL eps");
            FUZZ_CHECK(gyrocal_compensator_apply_rate(nullptr, 1, x, 3, x, 3) == GYROCAL_E_NULL, "NULL handle");
            FUZZ_CHECK(gyrocal_compensator_update_model(nullptr, x, nullptr) == GYROCAL_E_NULL, "NULL handle");
            FUZZ_CHECK(gyrocal_compensator_get(nullptr, nullptr, nullptr, nullptr) == GYROCAL_E_NULL, "NULL handle");
            FUZZ_CHECK(same(get(comp), before), "NULL calls change nothing");
        } else {
            // Refill part of the buffer with raw values (NaN, Inf, huge) for later blocks.
            const int off = in.u16() % (kBuf - 8);
            for (int j = 0; j < 8; ++j) buf[static_cast<size_t>(off + j)] = in.f64();
        }
    }
    gyrocal_compensator_destroy(comp);
    gyrocal_compensator_destroy(nullptr);
    return 0;
}

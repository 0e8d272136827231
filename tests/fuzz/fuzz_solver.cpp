// libFuzzer harness of the calibration solver.
//
// Input: a sequence of operations (front to back, see fuzz_input.hpp):
//   add      : dither axis (unit axes, diagonals, or raw doubles), psi (multiples of 45 deg
//              plus a small offset, or raw), couplings (the exact model of a near-identity M
//              built from the input, plus noise, or raw), stds (positive, 0, negative, NaN,
//              Inf, tiny, huge, raw);
//   solve    : checks the status set, the calibration's invariants, residuals, and that a
//              second solve is bitwise identical (solve is a pure function of the experiments);
//   residual : any index, including out of range; reset; NULL arguments.
#include <cmath>
#include <cstring>

#include "fuzz_input.hpp"

namespace {

using fuzz::Reader;

constexpr int kMaxOps = 200;

double axis_value(Reader &in, uint8_t s) { return s >= 224 ? in.f64() : (s % 5) - 2.0; }

void read_axis(Reader &in, double a[3]) {
    const uint8_t kind = in.u8();
    if (kind < 150) {  // one of the three gimbal axes
        a[0] = a[1] = a[2] = 0.0;
        a[kind % 3] = (kind & 8) ? -1.0 : 1.0;
    } else {
        for (int j = 0; j < 3; ++j) a[j] = axis_value(in, in.u8());
    }
}

double read_psi(Reader &in) {
    const uint8_t s = in.u8();
    if (s >= 240) return in.f64();
    return (s % 8) * M_PI / 4.0 + 1e-6 * in.i8();
}

double read_std(Reader &in) {
    const uint8_t s = in.u8();
    switch (s % 12) {
    case 0: return 0.0;
    case 1: return -1e-6;
    case 2: return NAN;
    case 3: return INFINITY;
    case 4: return 1e-300;
    case 5: return 1e300;
    case 6: return in.f64();
    default: return 1e-7 * (1 + s);
    }
}

// M = I + small off-diagonal terms and scale factors from the input.
void read_model(Reader &in, double M[9]) {
    for (int i = 0; i < 9; ++i) M[i] = (i % 4 == 0 ? 1.0 : 0.0) + 1e-5 * in.i8();
}

void couplings(const double M[9], const double a[3], double psi, double c[3]) {
    const double n = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    double u[3] = {a[0] / n, a[1] / n, a[2] / n};
    const double cs = std::cos(psi), sn = std::sin(psi);
    const double d[3] = {cs * u[0] + sn * u[1], -sn * u[0] + cs * u[1], u[2]};
    for (int i = 0; i < 3; ++i) c[i] = M[3 * i] * d[0] + M[3 * i + 1] * d[1] + M[3 * i + 2] * d[2];
}

// Field by field: the struct has padding, which the library need not write.
bool same_doubles(const double *a, const double *b, int n) {
    for (int i = 0; i < n; ++i)
        if (!fuzz::same_double(a[i], b[i])) return false;
    return true;
}

bool same_calibration(const gyrocal_calibration &a, const gyrocal_calibration &b) {
    return a.struct_size == b.struct_size && same_doubles(a.forward_model_M, b.forward_model_M, 9) &&
           same_doubles(a.correction_C, b.correction_C, 9) && same_doubles(a.misalignment_rad, b.misalignment_rad, 6) &&
           same_doubles(a.misalignment_std_rad, b.misalignment_std_rad, 6) &&
           same_doubles(a.scale_factor, b.scale_factor, 3) && same_doubles(a.scale_factor_std, b.scale_factor_std, 3) &&
           same_doubles(&a.row_covariance[0][0], &b.row_covariance[0][0], 27) && a.observable == b.observable &&
           a.n_experiments == b.n_experiments && a.n_observations == b.n_observations &&
           fuzz::same_double(a.chi2, b.chi2) && a.dof == b.dof;
}

void check_calibration(gyrocal_solver *s, gyrocal_status st, const gyrocal_calibration &cal) {
    FUZZ_CHECK(fuzz::status_in(st, GYROCAL_OK, GYROCAL_E_INSUFFICIENT_DATA, GYROCAL_E_UNOBSERVABLE,
                               GYROCAL_E_SINGULAR),
               "solve status");
    const size_t n = gyrocal_solver_experiments(s);
    const char *m = gyrocal_solver_last_error(s);
    FUZZ_CHECK(fuzz::is_message(m), "message is a string");
    if (st != GYROCAL_OK) FUZZ_CHECK(m[0] != '\0', "a failed solve has a message");
    if (n == 0) {
        FUZZ_CHECK(st == GYROCAL_E_INSUFFICIENT_DATA, "no experiments is insufficient");
        return;
    }
    FUZZ_CHECK(st != GYROCAL_E_INSUFFICIENT_DATA, "experiments present");
    FUZZ_CHECK(cal.struct_size == sizeof cal, "struct_size");
    FUZZ_CHECK((cal.observable & ~0x1FFu) == 0u, "unknown observability bits");
    FUZZ_CHECK(cal.n_experiments == static_cast<int>(n), "n_experiments");
    FUZZ_CHECK(cal.n_observations >= 0 && cal.n_observations <= 3 * static_cast<int>(n), "n_observations");
    FUZZ_CHECK(cal.dof >= 0 && cal.dof <= cal.n_observations, "dof");
    FUZZ_CHECK((st == GYROCAL_E_UNOBSERVABLE) == ((cal.observable & 0x3Fu) == 0u), "UNOBSERVABLE iff no angle");
    for (int p = 0; p < 6; ++p) {
        const bool obs = (cal.observable >> p) & 1u;
        if (!obs) FUZZ_CHECK(cal.misalignment_rad[p] == 0.0 && std::isnan(cal.misalignment_std_rad[p]),
                             "unobservable angle: 0 and NaN std");
    }
    for (int i = 0; i < 3; ++i) {
        const bool obs = (cal.observable >> (6 + i)) & 1u;
        if (!obs) FUZZ_CHECK(std::isnan(cal.scale_factor[i]) && std::isnan(cal.scale_factor_std[i]),
                             "unobservable scale factor: NaN");
    }
    if (st == GYROCAL_E_SINGULAR)
        for (double v : cal.correction_C) FUZZ_CHECK(std::isnan(v), "singular: C is NaN");
    // Residuals are available after any solve that reached the fit.
    double r[3];
    for (size_t e = 0; e < n; ++e) FUZZ_CHECK(gyrocal_solver_residual(s, e, r) == GYROCAL_OK, "residual after solve");
    FUZZ_CHECK(gyrocal_solver_residual(s, n, r) == GYROCAL_E_INVALID_ARG, "residual index out of range");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    Reader in(data, size);
    gyrocal_solver *s = nullptr;
    FUZZ_CHECK(gyrocal_solver_create(&s) == GYROCAL_OK && s != nullptr, "create");
    double M[9];
    read_model(in, M);
    bool fitted = false;  // a solve reached the fit since the last add/reset
    gyrocal_calibration cal, again;

    for (int op_count = 0; op_count < kMaxOps && !in.done(); ++op_count) {
        const uint8_t op = in.u8();
        if (op < 150) {
            double a[3], c[3], sd[3];
            read_axis(in, a);
            const double psi = read_psi(in);
            const uint8_t ck = in.u8();
            const bool finite_axis = std::isfinite(a[0]) && std::isfinite(a[1]) && std::isfinite(a[2]);
            if (ck < 200 && finite_axis && std::isfinite(psi) && (a[0] != 0.0 || a[1] != 0.0 || a[2] != 0.0)) {
                couplings(M, a, psi, c);
                for (double &v : c) v += 1e-7 * in.i8();
            } else {
                for (double &v : c) v = in.f64();
            }
            for (double &v : sd) v = read_std(in);
            const size_t before = gyrocal_solver_experiments(s);
            const gyrocal_status st = gyrocal_solver_add(s, a, psi, c, sd);
            FUZZ_CHECK(fuzz::status_in(st, GYROCAL_OK, GYROCAL_E_INVALID_ARG, GYROCAL_E_CAPACITY), "add status");
            const size_t after = gyrocal_solver_experiments(s);
            FUZZ_CHECK(after == before + (st == GYROCAL_OK ? 1u : 0u), "add counts only accepted experiments");
            if (st == GYROCAL_OK) fitted = false;
            if (st != GYROCAL_OK) FUZZ_CHECK(gyrocal_solver_last_error(s)[0] != '\0', "add failure message");
            if (st == GYROCAL_E_CAPACITY) FUZZ_CHECK(before == GYROCAL_SOLVER_MAX_EXPERIMENTS, "capacity");
            if (!finite_axis || !std::isfinite(psi)) FUZZ_CHECK(st != GYROCAL_OK, "non-finite axis or psi accepted");
        } else if (op < 200) {
            std::memset(&cal, 0xA5, sizeof cal);
            const gyrocal_status st = gyrocal_solver_solve(s, &cal);
            check_calibration(s, st, cal);
            fitted = st != GYROCAL_E_INSUFFICIENT_DATA;
            if (fitted) {
                std::memset(&again, 0x5A, sizeof again);
                const gyrocal_status st2 = gyrocal_solver_solve(s, &again);
                if (st2 != st || !same_calibration(cal, again)) {  // say what differs
                    for (int i = 0; i < 9; ++i)
                        if (!fuzz::same_double(cal.forward_model_M[i], again.forward_model_M[i]))
                            std::fprintf(stderr, "M[%d]: %.17g vs %.17g\n", i, cal.forward_model_M[i],
                                         again.forward_model_M[i]);
                    std::fprintf(stderr, "status %d vs %d, chi2 %.17g vs %.17g, dof %d vs %d, observable %x vs %x\n",
                                 st, st2, cal.chi2, again.chi2, cal.dof, again.dof, cal.observable, again.observable);
                }
                FUZZ_CHECK(st2 == st && same_calibration(cal, again), "solve is repeatable bitwise");
            }
        } else if (op < 220) {
            double r[3];
            const size_t idx = in.u8();
            const gyrocal_status st = gyrocal_solver_residual(s, idx, r);
            if (!fitted) FUZZ_CHECK(st == GYROCAL_E_INSUFFICIENT_DATA, "residual before a fit");
            else FUZZ_CHECK(st == (idx < gyrocal_solver_experiments(s) ? GYROCAL_OK : GYROCAL_E_INVALID_ARG),
                            "residual index");
        } else if (op < 230) {
            gyrocal_solver_reset(s);
            FUZZ_CHECK(gyrocal_solver_experiments(s) == 0, "reset empties");
            fitted = false;
        } else if (op < 240) {
            double a[3] = {1, 0, 0}, c[3] = {0, 0, 0}, sd[3] = {1e-6, 1e-6, 1e-6}, r[3];
            const size_t before = gyrocal_solver_experiments(s);
            FUZZ_CHECK(gyrocal_solver_add(s, nullptr, 0.0, c, sd) == GYROCAL_E_NULL, "NULL axis");
            FUZZ_CHECK(gyrocal_solver_add(s, a, 0.0, nullptr, sd) == GYROCAL_E_NULL, "NULL coupling");
            FUZZ_CHECK(gyrocal_solver_add(s, a, 0.0, c, nullptr) == GYROCAL_E_NULL, "NULL std");
            FUZZ_CHECK(gyrocal_solver_solve(s, nullptr) == GYROCAL_E_NULL, "NULL cal");
            FUZZ_CHECK(gyrocal_solver_residual(s, 0, nullptr) == GYROCAL_E_NULL, "NULL residual");
            FUZZ_CHECK(gyrocal_solver_experiments(s) == before, "NULL calls add nothing");
            (void)r;
        } else {
            read_model(in, M);
        }
    }
    gyrocal_solver_destroy(s);
    return 0;
}

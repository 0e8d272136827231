/* Calibration solver against independent truth: M built from known angles and scale factors,
 * couplings computed here from the model of SPEC section 2, noise-free and noisy. */
#include <gyrocal/gyrocal.h>

#include <math.h>
#include <stdint.h>
#include <string.h>

#include "testing.h"

#define PI 3.14159265358979323846
#define ARCSEC (PI / (180.0 * 3600.0))

/* ---- truth ---------------------------------------------------------------------------- */

/* Angles in GYROCAL_M_* order and scale-factor errors. */
static const double kAngles[6] = {62.0 * ARCSEC, -35.0 * ARCSEC, 48.0 * ARCSEC,
                                  -71.0 * ARCSEC, 23.0 * ARCSEC, 90.0 * ARCSEC};
static const double kScale[3] = {3e-4, -2e-4, 5e-4};

static int angle_index(int i, int j) { return 2 * i + (j < i ? j : j - 1); }

/* M[i][:] = (1 + k_i) u_i with u_i the exact unit vector with off-diagonal components m_ij. */
static void build_model(const double angles[6], const double scale[3], double M[9]) {
    int i, j;
    for (i = 0; i < 3; ++i) {
        double off2 = 0.0, u[3];
        for (j = 0; j < 3; ++j) {
            if (j == i) continue;
            u[j] = angles[angle_index(i, j)];
            off2 += u[j] * u[j];
        }
        u[i] = sqrt(1.0 - off2);
        for (j = 0; j < 3; ++j) M[3 * i + j] = (1.0 + scale[i]) * u[j];
    }
}

/* d = Rz(psi)^T a, written out from Rz = [[c, -s, 0], [s, c, 0], [0, 0, 1]]. */
static void rotation_axis(const double a[3], double psi, double d[3]) {
    double R[3][3];
    int i, j;
    R[0][0] = cos(psi); R[0][1] = -sin(psi); R[0][2] = 0.0;
    R[1][0] = sin(psi); R[1][1] = cos(psi);  R[1][2] = 0.0;
    R[2][0] = 0.0;      R[2][1] = 0.0;       R[2][2] = 1.0;
    for (i = 0; i < 3; ++i) {
        d[i] = 0.0;
        for (j = 0; j < 3; ++j) d[i] += R[j][i] * a[j]; /* transpose */
    }
}

static void couplings(const double M[9], const double a[3], double psi, double c[3]) {
    double d[3], n = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]), an[3];
    int i;
    for (i = 0; i < 3; ++i) an[i] = a[i] / n;
    rotation_axis(an, psi, d);
    for (i = 0; i < 3; ++i) c[i] = M[3 * i] * d[0] + M[3 * i + 1] * d[1] + M[3 * i + 2] * d[2];
}

/* ---- noise ---------------------------------------------------------------------------- */

static uint64_t rng_state = 0x9E3779B97F4A7C15ull;

static double uniform01(void) { /* xorshift64*, 53-bit mantissa in (0, 1) */
    uint64_t x = rng_state;
    x ^= x >> 12;
    x ^= x << 25;
    x ^= x >> 27;
    rng_state = x;
    return ((double)((x * 0x2545F4914F6CDD1Dull) >> 11) + 0.5) / 9007199254740992.0;
}

static double gauss(void) { /* Box-Muller, one value per call */
    double u1 = uniform01(), u2 = uniform01();
    return sqrt(-2.0 * log(u1)) * cos(2.0 * PI * u2);
}

/* ---- plans ---------------------------------------------------------------------------- */

typedef struct plan_entry {
    double axis[3];
    double psi;
} plan_entry;

static const plan_entry kRedundant[6] = {
    {{1, 0, 0}, 0.0},        {{1, 0, 0}, 0.5 * PI}, {{1, 0, 0}, PI},
    {{1, 0, 0}, 1.5 * PI},   {{0, 0, 1}, 0.0},      {{0, 0, 1}, 0.25 * PI},
};

static const plan_entry kRateTable[4] = {
    {{1, 0, 0}, 0.0}, {{0, 1, 0}, 0.0}, {{0, 0, 1}, 0.0}, {{1, 1, 1}, 0.0},
};

static void add_plan(gyrocal_solver *s, const plan_entry *plan, int n, const double M[9],
                     const double sigma[3]) {
    int e;
    for (e = 0; e < n; ++e) {
        double c[3];
        couplings(M, plan[e].axis, plan[e].psi, c);
        CHECK_STATUS(gyrocal_solver_add(s, plan[e].axis, plan[e].psi, c, sigma), GYROCAL_OK);
    }
}

static void check_exact(const gyrocal_calibration *cal, const double M[9], const char *what) {
    int p, i, j;
    char buf[96];
    for (p = 0; p < 6; ++p) {
        snprintf(buf, sizeof buf, "%s: angle %d", what, p);
        CHECK_CLOSE(cal->misalignment_rad[p], kAngles[p], 0.0, 1e-12, buf);
        CHECK(cal->misalignment_std_rad[p] > 0.0, "finite std where observable");
    }
    for (i = 0; i < 3; ++i) {
        snprintf(buf, sizeof buf, "%s: k_%d", what, i);
        CHECK_CLOSE(cal->scale_factor[i], kScale[i], 0.0, 1e-12, buf);
        CHECK(cal->scale_factor_std[i] > 0.0, "finite scale std");
    }
    for (i = 0; i < 9; ++i) {
        snprintf(buf, sizeof buf, "%s: M[%d]", what, i);
        CHECK_CLOSE(cal->forward_model_M[i], M[i], 0.0, 1e-12, buf);
    }
    CHECK(cal->observable == 0x1FFu, "everything observable");
    for (i = 0; i < 3; ++i) { /* C M = I */
        for (j = 0; j < 3; ++j) {
            double s = 0.0;
            int k;
            for (k = 0; k < 3; ++k) s += cal->correction_C[3 * i + k] * M[3 * k + j];
            snprintf(buf, sizeof buf, "%s: (C M)[%d][%d]", what, i, j);
            CHECK_CLOSE(s, i == j ? 1.0 : 0.0, 0.0, 1e-12, buf);
        }
    }
    CHECK(cal->struct_size == sizeof *cal, "struct_size");
}

/* ---- tests ---------------------------------------------------------------------------- */

static void test_paper_plan(void) {
    gyrocal_experiment_def plan[4];
    gyrocal_solver *s = NULL;
    gyrocal_calibration cal;
    double M[9], sigma[3] = {1e-6, 2e-6, 1.5e-6}, r[3];
    size_t e, n;
    int i;

    CHECK(gyrocal_plan_paper(NULL, 0) == 3, "paper plan size");
    memset(plan, 0, sizeof plan);
    n = gyrocal_plan_paper(plan, 4);
    CHECK(n == 3, "paper plan copies 3");
    CHECK(strcmp(plan[0].name, "east") == 0 && plan[0].dither_axis_g[0] == 1.0 &&
              plan[0].dither_axis_g[1] == 0.0 && plan[0].dither_axis_g[2] == 0.0 &&
              plan[0].psi_rad == PI / 2.0,
          "east: pitch dither at psi = 90 deg");
    CHECK(strcmp(plan[1].name, "north") == 0 && plan[1].dither_axis_g[0] == 1.0 &&
              plan[1].psi_rad == 0.0,
          "north: pitch dither at psi = 0");
    CHECK(strcmp(plan[2].name, "azimuth") == 0 && plan[2].dither_axis_g[2] == 1.0 &&
              plan[2].dither_axis_g[0] == 0.0 && plan[2].psi_rad == 0.0,
          "azimuth: azimuth dither at psi = 0");
    CHECK(plan[3].name == NULL, "nothing beyond the plan written");
    memset(plan, 0, sizeof plan);
    CHECK(gyrocal_plan_paper(plan, 2) == 3 && plan[1].name != NULL && plan[2].name == NULL,
          "copies at most max");

    build_model(kAngles, kScale, M);
    CHECK_STATUS(gyrocal_solver_create(&s), GYROCAL_OK);
    gyrocal_plan_paper(plan, 3);
    for (e = 0; e < 3; ++e) {
        double c[3];
        couplings(M, plan[e].dither_axis_g, plan[e].psi_rad, c);
        CHECK_STATUS(gyrocal_solver_add(s, plan[e].dither_axis_g, plan[e].psi_rad, c, sigma),
                     GYROCAL_OK);
    }
    CHECK(gyrocal_solver_experiments(s) == 3, "3 experiments");
    CHECK_STATUS(gyrocal_solver_solve(s, &cal), GYROCAL_OK);
    check_exact(&cal, M, "paper");
    CHECK(cal.n_experiments == 3 && cal.n_observations == 9 && cal.dof == 0, "counts");
    CHECK(cal.chi2 < 1e-12, "chi2 ~ 0 without noise");
    CHECK(strcmp(gyrocal_solver_last_error(s), "") == 0, "no note when all is observable");
    for (e = 0; e < 3; ++e) {
        CHECK_STATUS(gyrocal_solver_residual(s, e, r), GYROCAL_OK);
        for (i = 0; i < 3; ++i) CHECK_CLOSE(r[i], 0.0, 0.0, 1e-15, "residual ~ 0");
    }
    /* The east experiment alone gives c_y = -(1 + k_y) u_yy: the sign convention of SPEC 2. */
    {
        double c[3];
        couplings(M, plan[0].dither_axis_g, plan[0].psi_rad, c);
        CHECK_CLOSE(c[0], -M[1], 0.0, 1e-15, "east: c_x = -M_xy");
        CHECK_CLOSE(c[1], -M[4], 0.0, 1e-15, "east: c_y = -M_yy");
    }
    gyrocal_solver_destroy(s);
}

static void test_redundant_and_rate_table(void) {
    gyrocal_solver *s = NULL;
    gyrocal_calibration cal;
    double M[9], sigma[3] = {1e-6, 1e-6, 1e-6};
    build_model(kAngles, kScale, M);
    CHECK_STATUS(gyrocal_solver_create(&s), GYROCAL_OK);

    add_plan(s, kRedundant, 6, M, sigma);
    CHECK_STATUS(gyrocal_solver_solve(s, &cal), GYROCAL_OK);
    check_exact(&cal, M, "redundant");
    CHECK(cal.n_observations == 18 && cal.dof == 9, "redundant: 18 observations, 9 dof");
    CHECK(cal.chi2 < 1e-12, "redundant chi2");

    gyrocal_solver_reset(s);
    CHECK(gyrocal_solver_experiments(s) == 0, "reset empties");
    add_plan(s, kRateTable, 4, M, sigma);
    CHECK_STATUS(gyrocal_solver_solve(s, &cal), GYROCAL_OK);
    check_exact(&cal, M, "rate table");
    CHECK(cal.n_observations == 12 && cal.dof == 3, "rate table: 12 observations, 3 dof");
    gyrocal_solver_destroy(s);
}

static void test_east_only(void) {
    gyrocal_experiment_def plan[3];
    gyrocal_solver *s = NULL;
    gyrocal_calibration cal;
    double M[9], c[3], sigma[3] = {1e-6, 1e-6, 1e-6};
    const char *msg;
    const char *missing[6] = {"m_xz", "m_yx", "m_yz", "m_zx", "k_x", "k_z"};
    int p;

    build_model(kAngles, kScale, M);
    gyrocal_plan_paper(plan, 3);
    CHECK_STATUS(gyrocal_solver_create(&s), GYROCAL_OK);
    couplings(M, plan[0].dither_axis_g, plan[0].psi_rad, c);
    CHECK_STATUS(gyrocal_solver_add(s, plan[0].dither_axis_g, plan[0].psi_rad, c, sigma),
                 GYROCAL_OK);
    CHECK_STATUS(gyrocal_solver_solve(s, &cal), GYROCAL_OK);
    CHECK(cal.observable ==
              ((1u << GYROCAL_M_XY) | (1u << GYROCAL_M_ZY) | GYROCAL_OBS_SCALE_Y),
          "east alone observes exactly m_xy, m_zy, k_y");
    /* The x and z rows have unobservable diagonals: |M_i| is taken as 1, so m_xy = M_xy. */
    CHECK_CLOSE(cal.misalignment_rad[GYROCAL_M_XY], M[1], 0.0, 1e-12, "m_xy = M_xy");
    CHECK_CLOSE(cal.misalignment_rad[GYROCAL_M_ZY], M[7], 0.0, 1e-12, "m_zy = M_zy");
    CHECK_CLOSE(cal.misalignment_rad[GYROCAL_M_XY], kAngles[GYROCAL_M_XY], 0.0,
                fabs(kScale[0] * kAngles[GYROCAL_M_XY]) * 1.01, "m_xy within k_x m_xy");
    CHECK_CLOSE(cal.misalignment_rad[GYROCAL_M_ZY], kAngles[GYROCAL_M_ZY], 0.0,
                fabs(kScale[2] * kAngles[GYROCAL_M_ZY]) * 1.01, "m_zy within k_z m_zy");
    /* k_y = |reported row| - 1 = M_yy - 1 (the row's off-diagonals are held at 0). */
    CHECK_CLOSE(cal.scale_factor[1], M[4] - 1.0, 0.0, 1e-12, "k_y = M_yy - 1");
    CHECK_CLOSE(cal.scale_factor[1], kScale[1], 0.0, 1e-7, "k_y within m^2");
    CHECK_CLOSE(cal.misalignment_std_rad[GYROCAL_M_XY], sigma[0], 1e-12, 0.0, "std m_xy");
    CHECK(isnan(cal.scale_factor[0]) && isnan(cal.scale_factor[2]) &&
              isnan(cal.scale_factor_std[0]) && isnan(cal.scale_factor_std[2]),
          "k_x, k_z NaN");
    for (p = 0; p < 6; ++p) {
        if (p == GYROCAL_M_XY || p == GYROCAL_M_ZY) continue;
        CHECK(cal.misalignment_rad[p] == 0.0, "unobservable angle reported as 0");
        CHECK(isnan(cal.misalignment_std_rad[p]), "unobservable angle std NaN");
    }
    CHECK(cal.forward_model_M[0] == 1.0 && cal.forward_model_M[2] == 0.0 &&
              cal.forward_model_M[3] == 0.0 && cal.forward_model_M[5] == 0.0 &&
              cal.forward_model_M[6] == 0.0 && cal.forward_model_M[8] == 1.0,
          "unobservable components of M held at nominal");
    CHECK(cal.n_observations == 3 && cal.dof == 0, "east: 3 observations, 0 dof");
    msg = gyrocal_solver_last_error(s);
    for (p = 0; p < 6; ++p) CHECK(strstr(msg, missing[p]) != NULL, "note names the unobservable");
    CHECK(strstr(msg, "m_xy") == NULL && strstr(msg, "k_y") == NULL, "note lists only those");
    gyrocal_solver_destroy(s);
}

/* Observable components decoupled from unobservable ones come out right: dithers about z and
 * about the diagonal (1, 1, 0) leave the x and y components of each row mixed, yet the z
 * components (m_xz, m_yz, M_zz) are exact. */
static void test_mixed_row_space(void) {
    static const plan_entry plan[2] = {{{0, 0, 1}, 0.0}, {{1, 1, 0}, 0.0}};
    gyrocal_solver *s = NULL;
    gyrocal_calibration cal;
    double M[9], sigma[3] = {1e-6, 1e-6, 1e-6}, r[3];
    build_model(kAngles, kScale, M);
    CHECK_STATUS(gyrocal_solver_create(&s), GYROCAL_OK);
    add_plan(s, plan, 2, M, sigma);
    CHECK_STATUS(gyrocal_solver_solve(s, &cal), GYROCAL_OK);
    CHECK(cal.observable ==
              ((1u << GYROCAL_M_XZ) | (1u << GYROCAL_M_YZ) | GYROCAL_OBS_SCALE_Z),
          "mixed: m_xz, m_yz, k_z");
    CHECK_CLOSE(cal.misalignment_rad[GYROCAL_M_XZ], M[2], 0.0, 1e-12, "m_xz = M_xz");
    CHECK_CLOSE(cal.misalignment_rad[GYROCAL_M_YZ], M[5], 0.0, 1e-12, "m_yz = M_yz");
    CHECK_CLOSE(cal.scale_factor[2], M[8] - 1.0, 0.0, 1e-12, "k_z = M_zz - 1");
    /* two observations, two observed combinations per row: a perfect fit */
    CHECK(cal.n_observations == 6 && cal.dof == 0, "mixed: dof counts the rank");
    CHECK_STATUS(gyrocal_solver_residual(s, 1, r), GYROCAL_OK);
    CHECK(fabs(r[0]) < 1e-15 && fabs(r[1]) < 1e-15 && fabs(r[2]) < 1e-15,
          "the fitted rows reproduce the couplings");
    gyrocal_solver_destroy(s);
}

static void test_unobservable_and_unused(void) {
    gyrocal_solver *s = NULL;
    gyrocal_calibration cal;
    double M[9], c[3], r[3], a_z[3] = {0, 0, 1};
    double sigma_z_only[3];
    sigma_z_only[0] = NAN;
    sigma_z_only[1] = 0.0;
    sigma_z_only[2] = 1e-6;
    build_model(kAngles, kScale, M);
    CHECK_STATUS(gyrocal_solver_create(&s), GYROCAL_OK);
    couplings(M, a_z, 0.0, c);
    c[0] = NAN; /* not measured: a non-finite coupling is fine when its std marks it unused */
    CHECK_STATUS(gyrocal_solver_add(s, a_z, 0.0, c, sigma_z_only), GYROCAL_OK);
    CHECK_STATUS(gyrocal_solver_solve(s, &cal), GYROCAL_E_UNOBSERVABLE);
    CHECK(strstr(gyrocal_solver_last_error(s), "m_xy") != NULL &&
              strstr(gyrocal_solver_last_error(s), "m_zy") != NULL,
          "UNOBSERVABLE names what is missing");
    CHECK(cal.observable == GYROCAL_OBS_SCALE_Z, "only k_z is observable");
    CHECK(cal.n_observations == 1, "one coupling used");
    CHECK_STATUS(gyrocal_solver_residual(s, 0, r), GYROCAL_OK);
    CHECK(isnan(r[0]) && isnan(r[1]) && fabs(r[2]) < 1e-15, "NaN residuals for unused channels");
    gyrocal_solver_destroy(s);
}

/* Couplings that make the x and y rows of M equal: the fit succeeds, the inversion cannot. */
static void test_singular_model(void) {
    gyrocal_experiment_def plan[3];
    gyrocal_solver *s = NULL;
    gyrocal_calibration cal;
    double sd[3] = {1e-6, 1e-6, 1e-6};
    double c_east[3] = {-1.0, -1.0, 0.0}, c_north[3] = {1.0, 1.0, 0.0}, c_az[3] = {0.0, 0.0, 1.0};
    int i;
    gyrocal_plan_paper(plan, 3);
    CHECK_STATUS(gyrocal_solver_create(&s), GYROCAL_OK);
    gyrocal_solver_add(s, plan[0].dither_axis_g, plan[0].psi_rad, c_east, sd);
    gyrocal_solver_add(s, plan[1].dither_axis_g, plan[1].psi_rad, c_north, sd);
    gyrocal_solver_add(s, plan[2].dither_axis_g, plan[2].psi_rad, c_az, sd);
    CHECK_STATUS(gyrocal_solver_solve(s, &cal), GYROCAL_E_SINGULAR);
    CHECK(strstr(gyrocal_solver_last_error(s), "singular") != NULL, "singular message");
    for (i = 0; i < 9; ++i) CHECK(isnan(cal.correction_C[i]), "no C for a singular M");
    CHECK_CLOSE(cal.forward_model_M[1], 1.0, 0.0, 1e-15, "M still reported");
    gyrocal_solver_destroy(s);
}

static void test_errors(void) {
    gyrocal_solver *s = NULL;
    gyrocal_calibration cal;
    double a[3] = {1, 0, 0}, zero[3] = {0, 0, 0}, c[3] = {0, 0, 0}, sd[3] = {1e-6, 1e-6, 1e-6};
    double r[3], bad[3];
    int e;

    CHECK_STATUS(gyrocal_solver_create(NULL), GYROCAL_E_NULL);
    CHECK(strlen(gyrocal_create_error()) > 0, "create error message");
    CHECK_STATUS(gyrocal_solver_add(NULL, a, 0.0, c, sd), GYROCAL_E_NULL);
    CHECK_STATUS(gyrocal_solver_solve(NULL, &cal), GYROCAL_E_NULL);
    CHECK_STATUS(gyrocal_solver_residual(NULL, 0, r), GYROCAL_E_NULL);
    CHECK(gyrocal_solver_experiments(NULL) == 0, "experiments(NULL)");
    gyrocal_solver_reset(NULL);
    gyrocal_solver_destroy(NULL);
    CHECK(gyrocal_solver_last_error(NULL) != NULL, "last_error(NULL) is a string");

    CHECK_STATUS(gyrocal_solver_create(&s), GYROCAL_OK);
    CHECK_STATUS(gyrocal_solver_solve(s, &cal), GYROCAL_E_INSUFFICIENT_DATA);
    CHECK(strstr(gyrocal_solver_last_error(s), "no experiments") != NULL, "empty message");
    CHECK_STATUS(gyrocal_solver_residual(s, 0, r), GYROCAL_E_INSUFFICIENT_DATA);

    CHECK_STATUS(gyrocal_solver_add(s, NULL, 0.0, c, sd), GYROCAL_E_NULL);
    CHECK(strstr(gyrocal_solver_last_error(s), "dither_axis_g") != NULL, "names the axis");
    CHECK_STATUS(gyrocal_solver_add(s, a, 0.0, NULL, sd), GYROCAL_E_NULL);
    CHECK(strstr(gyrocal_solver_last_error(s), "coupling") != NULL, "names coupling");
    CHECK_STATUS(gyrocal_solver_add(s, a, 0.0, c, NULL), GYROCAL_E_NULL);
    CHECK(strstr(gyrocal_solver_last_error(s), "coupling_std") != NULL, "names coupling_std");

    CHECK_STATUS(gyrocal_solver_add(s, zero, 0.0, c, sd), GYROCAL_E_INVALID_ARG);
    CHECK(strstr(gyrocal_solver_last_error(s), "dither_axis_g") != NULL, "zero axis named");
    bad[0] = 1.0; bad[1] = NAN; bad[2] = 0.0;
    CHECK_STATUS(gyrocal_solver_add(s, bad, 0.0, c, sd), GYROCAL_E_INVALID_ARG);
    CHECK(strstr(gyrocal_solver_last_error(s), "dither_axis_g[1]") != NULL, "NaN axis named");
    bad[1] = INFINITY;
    CHECK_STATUS(gyrocal_solver_add(s, bad, 0.0, c, sd), GYROCAL_E_INVALID_ARG);
    CHECK_STATUS(gyrocal_solver_add(s, a, INFINITY, c, sd), GYROCAL_E_INVALID_ARG);
    CHECK(strstr(gyrocal_solver_last_error(s), "psi_rad") != NULL, "psi named");
    CHECK_STATUS(gyrocal_solver_add(s, a, NAN, c, sd), GYROCAL_E_INVALID_ARG);
    bad[0] = 0.0; bad[1] = 0.0; bad[2] = NAN;
    CHECK_STATUS(gyrocal_solver_add(s, a, 0.0, bad, sd), GYROCAL_E_INVALID_ARG);
    CHECK(strstr(gyrocal_solver_last_error(s), "coupling[2]") != NULL, "coupling named");
    CHECK(gyrocal_solver_experiments(s) == 0, "rejected experiments are not added");

    /* A non-unit axis is normalised. */
    {
        double a2[3] = {0, 0, 7.5}, a1[3] = {0, 0, 1}, M[9], cc[3];
        gyrocal_calibration c1, c2;
        build_model(kAngles, kScale, M);
        couplings(M, a1, 0.0, cc);
        CHECK_STATUS(gyrocal_solver_add(s, a2, 0.0, cc, sd), GYROCAL_OK);
        CHECK_STATUS(gyrocal_solver_solve(s, &c2), GYROCAL_OK);
        gyrocal_solver_reset(s);
        CHECK_STATUS(gyrocal_solver_add(s, a1, 0.0, cc, sd), GYROCAL_OK);
        CHECK_STATUS(gyrocal_solver_solve(s, &c1), GYROCAL_OK);
        CHECK(c1.misalignment_rad[GYROCAL_M_XZ] == c2.misalignment_rad[GYROCAL_M_XZ],
              "axis normalised");
        CHECK_STATUS(gyrocal_solver_residual(s, 1, r), GYROCAL_E_INVALID_ARG);
        CHECK(strstr(gyrocal_solver_last_error(s), "out of range") != NULL, "index message");
        CHECK_STATUS(gyrocal_solver_residual(s, 0, NULL), GYROCAL_E_NULL);
        CHECK_STATUS(gyrocal_solver_solve(s, NULL), GYROCAL_E_NULL);
        gyrocal_solver_reset(s);
    }

    for (e = 0; e < GYROCAL_SOLVER_MAX_EXPERIMENTS; ++e) {
        if (gyrocal_solver_add(s, a, 0.0, c, sd) != GYROCAL_OK) break;
    }
    CHECK(e == GYROCAL_SOLVER_MAX_EXPERIMENTS, "capacity experiments accepted");
    CHECK_STATUS(gyrocal_solver_add(s, a, 0.0, c, sd), GYROCAL_E_CAPACITY);
    CHECK(strlen(gyrocal_solver_last_error(s)) > 0, "capacity message");
    CHECK(gyrocal_solver_experiments(s) == GYROCAL_SOLVER_MAX_EXPERIMENTS, "full");
    gyrocal_solver_destroy(s);
}

/* Monte Carlo: the reported std must match the scatter of the estimates, and chi2 its dof. */
static void monte_carlo(const plan_entry *plan, int n_exp, const char *what) {
    enum { RUNS = 2000 };
    gyrocal_solver *s = NULL;
    gyrocal_calibration cal;
    double M[9], clean[16][3], sigma[16][3];
    double sum[9] = {0}, sum2[9] = {0}, reported[9] = {0}, chi2_sum = 0.0;
    int run, e, i, p, dof = 0;
    char buf[96];

    build_model(kAngles, kScale, M);
    for (e = 0; e < n_exp; ++e) {
        couplings(M, plan[e].axis, plan[e].psi, clean[e]);
        for (i = 0; i < 3; ++i) sigma[e][i] = (1.0 + 0.5 * ((e + i) % 3)) * 1e-6;
    }
    CHECK_STATUS(gyrocal_solver_create(&s), GYROCAL_OK);
    for (run = 0; run < RUNS; ++run) {
        gyrocal_solver_reset(s);
        for (e = 0; e < n_exp; ++e) {
            double c[3];
            for (i = 0; i < 3; ++i) c[i] = clean[e][i] + sigma[e][i] * gauss();
            gyrocal_solver_add(s, plan[e].axis, plan[e].psi, c, sigma[e]);
        }
        if (gyrocal_solver_solve(s, &cal) != GYROCAL_OK) {
            CHECK(0, "Monte Carlo solve failed");
            break;
        }
        for (p = 0; p < 9; ++p) {
            double v = p < 6 ? cal.misalignment_rad[p] - kAngles[p]
                             : cal.scale_factor[p - 6] - kScale[p - 6];
            double sd = p < 6 ? cal.misalignment_std_rad[p] : cal.scale_factor_std[p - 6];
            sum[p] += v;
            sum2[p] += v * v;
            reported[p] += sd;
        }
        chi2_sum += cal.chi2;
        dof = cal.dof;
    }
    for (p = 0; p < 9; ++p) {
        double mean = sum[p] / RUNS;
        double sd = sqrt((sum2[p] - RUNS * mean * mean) / (RUNS - 1));
        double rep = reported[p] / RUNS;
        snprintf(buf, sizeof buf, "%s: empirical std of parameter %d vs reported", what, p);
        CHECK_CLOSE(sd, rep, 0.10, 0.0, buf);
        snprintf(buf, sizeof buf, "%s: bias of parameter %d", what, p);
        CHECK_CLOSE(mean, 0.0, 0.0, 4.0 * rep / sqrt((double)RUNS), buf);
    }
    snprintf(buf, sizeof buf, "%s: mean chi2 vs dof", what);
    CHECK_CLOSE(chi2_sum / RUNS, (double)dof, 0.0, 4.0 * sqrt(2.0 * dof / RUNS) + 1e-9, buf);
    gyrocal_solver_destroy(s);
}

int main(void) {
    static const plan_entry kPaper[3] = {
        {{1, 0, 0}, 0.5 * PI}, {{1, 0, 0}, 0.0}, {{0, 0, 1}, 0.0}};
    test_paper_plan();
    test_redundant_and_rate_table();
    test_east_only();
    test_mixed_row_space();
    test_unobservable_and_unused();
    test_singular_model();
    test_errors();
    monte_carlo(kPaper, 3, "paper");
    monte_carlo(kRedundant, 6, "redundant");
    monte_carlo(kRateTable, 4, "rate table");
    return gyrocal_test_finish("test_solver");
}

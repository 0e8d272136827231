/* Observability at the edge (issue 14, mutation survivor: the tolerance 1e-9 -> 1e-3 passed,
 * because every tested plan was exactly observable or exactly not). Two pitch-gimbal
 * experiments at psi = 0 whose axes are x and y tilted by eps towards z span a plane whose
 * normal is (0, -sin eps, cos eps): e_y lies sin(eps) off it, e_z cos(eps). For eps = 1e-5
 * e_y is NOT observable (its estimate would carry a 1/eps = 1e5 noise gain), however close;
 * e_x is. So exactly the x-column angles m_yx, m_zx are observable and nothing else. */
#include <gyrocal/gyrocal.h>

#include <math.h>

#include "testing.h"

static void check_plan(double eps) {
    /* Truth: M = I + small misalignments; couplings c_i = M[i,:] . d exactly. */
    const double M[9] = {1.0, 2e-4, -1e-4, 3e-4, 1.0, 1.5e-4, -2e-4, 2.5e-4, 1.0};
    const double axes[2][3] = {{1.0, 0.0, 0.0}, {0.0, cos(eps), sin(eps)}};
    const double sd[3] = {1e-6, 1e-6, 1e-6};
    gyrocal_solver *s = NULL;
    CHECK_STATUS(gyrocal_solver_create(&s), GYROCAL_OK);
    for (int e = 0; e < 2; ++e) {
        double c[3];
        for (int i = 0; i < 3; ++i)
            c[i] = M[3 * i] * axes[e][0] + M[3 * i + 1] * axes[e][1] + M[3 * i + 2] * axes[e][2];
        CHECK_STATUS(gyrocal_solver_add(s, axes[e], 0.0, c, sd), GYROCAL_OK);
    }
    gyrocal_calibration cal;
    CHECK_STATUS(gyrocal_solver_solve(s, &cal), GYROCAL_OK);
    const unsigned expected = (1u << GYROCAL_M_YX) | (1u << GYROCAL_M_ZX);
    CHECK((cal.observable & 0x3Fu) == expected, "only the x-column angles are observable");
    if ((cal.observable & 0x3Fu) != expected)
        fprintf(stderr, "  eps %g: observable bits 0x%x, expected 0x%x\n", eps, cal.observable, expected);
    CHECK(isnan(cal.misalignment_std_rad[GYROCAL_M_XY]), "m_xy std NaN: unobservable");
    /* The observable ones are right (M is the truth, the model exact). */
    CHECK_CLOSE(cal.misalignment_rad[GYROCAL_M_YX], 3e-4, 1e-6, 1e-12, "m_yx");
    CHECK_CLOSE(cal.misalignment_rad[GYROCAL_M_ZX], -2e-4, 1e-6, 1e-12, "m_zx");
    gyrocal_solver_destroy(s);
}

int main(void) {
    check_plan(1e-5);
    check_plan(1e-4);
    check_plan(3e-2); /* far from observable too: the same answer */
    return gyrocal_test_finish("test_solver_near_unobservable");
}

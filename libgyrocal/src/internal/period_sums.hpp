// The data side of a period's normal equations: its blocks' local regressors times their
// means, summed in block order (AVX2+FMA where the CPU has it, chosen at run time).
#pragma once

namespace gyrocal {

// out[k * S + i] = sum_j c[j * S + i] y[j * ns + k] over the period's nb blocks, for the ns
// series (1 to 4) and S columns (a multiple of 4).
void period_sums(int ns, const double *c, int S, const double *y, int nb, double *out);

}  // namespace gyrocal

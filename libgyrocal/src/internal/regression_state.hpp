// The regression's and the period clock's part of the saved state (estimator_state.cpp,
// docs/estimators.md "Pickling"). Their fields are written in one fixed order that predates
// the split into units (blob layout version 1), so one class writes and reads them all.
#pragma once

#include "internal/period_clock.hpp"
#include "internal/regression.hpp"
#include "internal/state_io.hpp"

namespace gyrocal {

class RegressionState {
public:
    static void save(const Regression &g, const PeriodClock &clock, StateWriter &w);
    // Into a regression and clock configured from the same configuration: re-derives the
    // caches (kernels, local tables, the current table) from their saved lengths and refuses
    // (false, message in r) a state this configuration cannot reach.
    static bool load(Regression &g, PeriodClock &clock, StateReader &r);

private:
    static bool load_store(StateReader &r, PeriodStore &p, int n_series);
};

}  // namespace gyrocal

// The estimator handle's fields for the saved state (estimator_state.cpp): gyrocal_estimator
// is defined in estimator.cpp, which hands them out through estimator_parts() so the blob
// code lives apart from the push path.
#pragma once

#include <cstddef>
#include <cstdint>

#include "gyrocal/gyrocal.h"
#include "internal/block_lanes.hpp"
#include "internal/period_clock.hpp"
#include "internal/regression.hpp"
#include "internal/error.hpp"
#include "internal/estimator_setup.hpp"
#include "internal/lockin.hpp"
#include "internal/sea_record.hpp"
#include "internal/spike_filter.hpp"

namespace gyrocal {

// Every mutable field of a gyrocal_estimator, and the configuration it was made from. The
// sea solver's workspace and the solution of the last result() are not state: result()
// recomputes both from the record before reading them.
struct EstimatorParts {
    ErrorSlot *error;        // the handle's message (not state)
    const EstimatorSetup *setup;
    PeriodClock *clock;      // the period clock both feeders advance
    Regression *regression;
    LockIn *lockin;          // used with the paper method only
    SpikeFilter *spikes;
    SeaRecord *sea_record;   // used when setup->sea only
    BlockLanes *lanes;       // ls: the current block's running lane sums
    int64_t *n_total;
    double *t_first, *t_start;  // s
    int64_t *n_nonfinite, *n_saturated, *n_spikes;
};

EstimatorParts estimator_parts(gyrocal_estimator &e);

// Where the saved configuration lies in a state blob: [kStateConfigOffset, + bytes). For the
// fuzz harness, which edits the state behind it (docs/estimators.md "Pickling").
constexpr size_t kStateConfigOffset = 32;
size_t state_config_bytes();

// Sizes (bytes, x86-64 Linux) of the structures as their save()/load() know them: static
// asserts compare them, so adding a field without saving it fails the build (a missed field
// would break bitwise resumption silently).
constexpr size_t kSavedHandleSize = 125440;
constexpr size_t kSavedRegressionSize = 115264;
constexpr size_t kSavedClockSize = 88;
// The regression's part of the blob (regression_state.cpp) as the layout hash names it: the
// size of the one class that held the regression and its clock when blob version 1 was laid
// out. The units it was split into (regression.hpp, period_clock.hpp) save the same fields in
// the same order, so the number, the hash and every saved blob stay valid; change it when
// regression_state.cpp writes something else.
constexpr size_t kBlobRegressionLayout = 115040;
constexpr size_t kSavedLockInSize = 1536;
constexpr size_t kSavedSpikeFilterSize = 736;
constexpr size_t kSavedSeaRecordSize = 296;
constexpr size_t kSavedSetupSize = 576;

}  // namespace gyrocal

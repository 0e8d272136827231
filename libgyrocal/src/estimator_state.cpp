// The estimator's saved state (gyrocal_estimator_state_size/_save/_load; docs/estimators.md
// "Pickling"): the blob's framing, the configuration, and the order in which the handle's
// parts write themselves. Not a file format: a blob is read back by the same build only.
//
// Blob layout (host byte order; offsets in bytes):
//   0  magic "GCES"
//   4  u32 blob layout version (kBlobVersion)
//   8  u32 GYROCAL_VERSION_NUMBER of the writing library
//  12  u32 0 (reserved)
//  16  u64 layout hash: sizes of the saved structures and scalars, byte order, compiler and
//      compile-time instruction set (layout_hash())
//  24  u64 total size of the blob, trailer included
//  32  payload: the configuration field by field, the handle's counters, then the regression,
//      the lock-in (paper), the spike filter and the sea record (ls at sea)
// end-4 u32 CRC-32 of every byte before it
#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>

#include "internal/cpu_dispatch.hpp"  // GYROCAL_HAVE_DISPATCH, part of the layout hash
#include "internal/crc32.hpp"
#include "internal/error.hpp"
#include "internal/estimator_state.hpp"
#include "internal/regression_state.hpp"
#include "internal/state_io.hpp"

namespace gyrocal {

namespace {

#if defined(__x86_64__) && defined(__linux__)
// The reminder that every field is saved: a field added to one of these classes changes its
// size, and then save()/load() of that class need it too (then update the number here).
static_assert(sizeof(Regression) == kSavedRegressionSize, "Regression changed: save/load the new field (regression_state.cpp)");
static_assert(sizeof(PeriodClock) == kSavedClockSize, "PeriodClock changed: save/load the new field (regression_state.cpp)");
static_assert(sizeof(LockIn) == kSavedLockInSize, "LockIn changed: save/load the new field");
static_assert(sizeof(SpikeFilter) == kSavedSpikeFilterSize, "SpikeFilter changed: save/load the new field");
static_assert(sizeof(SeaRecord) == kSavedSeaRecordSize, "SeaRecord changed: save/load the new field");
static_assert(sizeof(EstimatorSetup) == kSavedSetupSize, "EstimatorSetup changed: is it still derived from the config?");
#endif

constexpr unsigned char kMagic[4] = {'G', 'C', 'E', 'S'};
constexpr std::uint32_t kBlobVersion = 1;
constexpr size_t kHeaderSize = kStateConfigOffset;
constexpr size_t kTrailerSize = 4;

// FNV-1a (64 bit) of everything that makes one build's bytes unreadable by another. Hashed
// piece by piece: no allocation (save must not allocate, gyrocal.h).
class LayoutHash {
public:
    void text(const char *t) {
        for (; *t != '\0'; ++t) byte(static_cast<unsigned char>(*t));
        byte(0);
    }
    void number(const char *name, unsigned long long v) {
        text(name);
        for (int i = 0; i < 8; ++i) byte(static_cast<unsigned char>((v >> (8 * i)) & 0xFFu));
    }
    std::uint64_t value() const { return h_; }

private:
    void byte(unsigned char b) {
        h_ ^= b;
        h_ *= 0x100000001b3ull;
    }
    std::uint64_t h_ = 0xcbf29ce484222325ull;
};

std::uint64_t layout_hash() {
    LayoutHash h;
    h.text("gyrocal estimator state");
    h.number("double", sizeof(double));
    h.number("pointer", sizeof(void *));
    h.number("size_t", sizeof(size_t));
    h.number("int", sizeof(int));
    h.number("long", sizeof(long));
    h.number("config", sizeof(gyrocal_estimator_config));
    h.number("setup", sizeof(EstimatorSetup));
    h.number("regression", kBlobRegressionLayout);
    h.number("lockin", sizeof(LockIn));
    h.number("spikes", sizeof(SpikeFilter));
    h.number("sea_record", sizeof(SeaRecord));
    h.number("max_series", kMaxSeries);
    h.number("max_regressors", kMaxRegressors);
    h.number("noise_levels", kNoiseLevels);
    h.number("batches_kept", kBatchesKept);
    h.number("lockin_lanes", kLockInPadded);
    h.number("butter_sections", kButterMaxSections);
    h.number("spike_entries", SpikeFilter::kEntries);
    h.number("lanes", sizeof(BlockLanes));
    const std::uint16_t probe = 0x0102;
    unsigned char first;
    std::memcpy(&first, &probe, 1);
    h.number("little_endian", first == 0x02);
#if defined(__VERSION__)
    h.text("compiler " __VERSION__);
#endif
#if defined(__x86_64__)
    h.text("x86_64");
#endif
#if defined(__aarch64__)
    h.text("aarch64");
#endif
#if defined(__AVX2__)
    h.text("avx2");
#endif
#if defined(__FMA__)
    h.text("fma");
#endif
#if defined(__AVX512F__)
    h.text("avx512f");
#endif
#if defined(__FAST_MATH__)
    h.text("fast-math");
#endif
    h.number("dispatch", GYROCAL_HAVE_DISPATCH);
    return h.value();
}

std::uint64_t cached_layout_hash() {
    static const std::uint64_t h = layout_hash();  // once, thread-safe
    return h;
}

// The configuration field by field (no padding bytes), in the header's order.
template <class IO, class Config, class Method>
void config_fields(IO &io, Config &c, Method &method) {
    io(c.struct_size);
    io(c.sample_rate_hz);
    io(c.channels);
    io(c.dither_amplitude_rad);
    io(c.dither_period_s);
    io(method);
    io(c.settle_s);
    io(c.dither_start_s);
    io(c.lpf_order);
    io(c.lpf_cutoff_hz);
    io(c.lpf_settle_s);
    io(c.harmonics);
    io(c.drift_order);
    io(c.n_disturbances);
    for (auto &f : c.disturbance_hz) io(f);
    io(c.disturbance_sidebands);
    io(c.taper_periods);
    io(c.block_s);
    io(c.saturation_rad_s);
    io(c.amplitude_tol);
    io(c.frequency_tol);
    io(c.min_periods);
    io(c.time_tol);
    io(c.kinematic_regressors);
    io(c.max_lines);
    io(c.line_false_alarm);
    io(c.max_record_s);
    for (auto &v : c.coupling_prior) io(v);
    for (auto &v : c.coupling_prior_std) io(v);
    io(c.gyro_aperture_s);
    io(c.gyro_aperture_end_s);
}

// The handle's counters and parts, in payload order after the configuration.
void save_payload(const EstimatorParts &p, StateWriter &w) {
    const gyrocal_estimator_config &cfg = p.setup->cfg;
    int method = static_cast<int>(cfg.method);
    auto put = [&w](const auto &v) { w.put(v); };
    config_fields(put, cfg, method);
    w.put(*p.n_total);
    w.put(*p.t_first);
    w.put(*p.t_start);
    w.put(*p.n_nonfinite);
    w.put(*p.n_saturated);
    w.put(*p.n_spikes);
    w.put_array(&p.lanes->s[0][0], static_cast<size_t>(kLaneSeries) * kLanes);
    RegressionState::save(*p.regression, *p.clock, w);
    if (cfg.method == GYROCAL_METHOD_PAPER) p.lockin->save(w);
    p.spikes->save(w);
    if (p.setup->sea) p.sea_record->save(w);
}

// The sea record's blocks lie on the regression's block grid: one per closed block, in
// order, each inside one period (what append() receives from the push loop).
bool check_sea_layout(const SeaRecord &rec, const EstimatorSetup &s, const PeriodClock &clock, StateReader &r) {
    const double n0 = s.samples_per_period;
    const int64_t D = s.block_length;
    int64_t k = 0, p_end = round_half_away(n0), m = 0;
    for (int64_t b = 0; b < rec.n; ++b) {
        const size_t i = static_cast<size_t>(b);
        if (m >= p_end) {
            ++k;
            p_end = round_half_away(static_cast<double>(k + 1) * n0);
        }
        const int64_t len = std::min<int64_t>(D, p_end - m);
        if (rec.m[i] != m || rec.length[i] != len || rec.good[i] > 1)
            return r.fail("sea record: a block is off the regression's block grid");
        m += len;
    }
    // Every closed block is recorded until the record is full.
    if (m > clock.block_start() || (!rec.overflow && m != clock.block_start()))
        return r.fail("sea record: its blocks disagree with the regression's closed blocks");
    return true;
}

bool load_payload(const EstimatorParts &p, StateReader &r) {
    const EstimatorSetup &s = *p.setup;
    r.get(*p.n_total);
    r.get(*p.t_first);
    r.get(*p.t_start);
    r.get(*p.n_nonfinite);
    r.get(*p.n_saturated);
    r.get(*p.n_spikes);
    r.get_array(&p.lanes->s[0][0], static_cast<size_t>(kLaneSeries) * kLanes);
    if (!r.ok()) return false;
    const int64_t n_total = *p.n_total;
    if (n_total < 0 || n_total > (int64_t{1} << 62)) return r.fail("sample count out of range");
    const int64_t used = n_total > s.settle_samples ? n_total - s.settle_samples : 0;
    if (n_total > 0) {
        // push() sets both from the first sample, in this order and arithmetic.
        const double t_start = *p.t_first + static_cast<double>(s.settle_samples) * s.dt;
        if (!std::isfinite(*p.t_first) || std::memcmp(p.t_start, &t_start, sizeof t_start) != 0)
            return r.fail("first sample time or settle end inconsistent");
    }
    if (*p.n_nonfinite < 0 || *p.n_saturated < 0 || *p.n_spikes < 0 ||
        *p.n_nonfinite > used || *p.n_saturated > used - *p.n_nonfinite ||
        *p.n_spikes > used - *p.n_nonfinite - *p.n_saturated)
        return r.fail("skipped-sample counts out of range");
    if (!RegressionState::load(*p.regression, *p.clock, r)) return false;
    if (p.clock->used_samples() != used)
        return r.fail("regression: used samples disagree with the sample count");
    const bool paper = s.cfg.method == GYROCAL_METHOD_PAPER;
    if (paper && !p.lockin->load(r, p.clock->period_index(), p.clock->period_start(), used))
        return false;
    if (!p.spikes->load(r, used)) return false;
    if (s.sea) {
        if (!p.sea_record->load(r)) return false;
        if (!check_sea_layout(*p.sea_record, s, *p.clock, r)) return false;
    }
    return r.ok();
}

void put_u32(unsigned char *p, std::uint32_t v) { std::memcpy(p, &v, sizeof v); }
void put_u64(unsigned char *p, std::uint64_t v) { std::memcpy(p, &v, sizeof v); }
std::uint32_t get_u32(const unsigned char *p) {
    std::uint32_t v;
    std::memcpy(&v, p, sizeof v);
    return v;
}
std::uint64_t get_u64(const unsigned char *p) {
    std::uint64_t v;
    std::memcpy(&v, p, sizeof v);
    return v;
}

// Field by field (the struct has padding), NaN == NaN.
bool same_config(const gyrocal_estimator_config &a, const gyrocal_estimator_config &b) {
    unsigned char ba[512], bb[512];
    StateWriter wa(ba, sizeof ba), wb(bb, sizeof bb);
    int ma = static_cast<int>(a.method), mb = static_cast<int>(b.method);
    auto pa = [&wa](const auto &v) { wa.put(v); };
    auto pb = [&wb](const auto &v) { wb.put(v); };
    config_fields(pa, a, ma);
    config_fields(pb, b, mb);
    return !wa.overflowed() && wa.size() == wb.size() && std::memcmp(ba, bb, wa.size()) == 0;
}

}  // namespace

size_t state_config_bytes() {
    gyrocal_estimator_config cfg;
    gyrocal_estimator_config_init(&cfg);
    int method = 0;
    StateWriter w(nullptr, 0);
    auto put = [&w](const auto &v) { w.put(v); };
    config_fields(put, cfg, method);
    return w.size();
}

namespace {

size_t blob_size(const EstimatorParts &p) {
    StateWriter counter(nullptr, 0);
    save_payload(p, counter);
    return kHeaderSize + counter.size() + kTrailerSize;
}

}  // namespace

}  // namespace gyrocal

extern "C" {

size_t gyrocal_estimator_state_size(const gyrocal_estimator *est) {
    if (!est) return 0;
    return gyrocal::blob_size(gyrocal::estimator_parts(const_cast<gyrocal_estimator &>(*est)));
}

gyrocal_status gyrocal_estimator_state_save(const gyrocal_estimator *est, void *buf, size_t cap) {
    if (!est) return GYROCAL_E_NULL;
    // Only reads: the parts are handed out non-const because load fills the same list.
    auto &e = const_cast<gyrocal_estimator &>(*est);
    gyrocal::ErrorSlot &slot = *gyrocal::estimator_parts(e).error;
    if (!buf) return slot.set(GYROCAL_E_NULL, "gyrocal_estimator_state_save: buf is NULL");
    const gyrocal::EstimatorParts parts = gyrocal::estimator_parts(e);
    const size_t total = gyrocal::blob_size(parts);
    if (cap < total)
        return slot.set(GYROCAL_E_CAPACITY,
                        "gyrocal_estimator_state_save: the state needs %zu bytes, the buffer holds %zu "
                        "(gyrocal_estimator_state_size() gives the size)",
                        total, cap);
    auto *out = static_cast<unsigned char *>(buf);
    std::memcpy(out, gyrocal::kMagic, 4);
    gyrocal::put_u32(out + 4, gyrocal::kBlobVersion);
    gyrocal::put_u32(out + 8, static_cast<std::uint32_t>(GYROCAL_VERSION_NUMBER));
    gyrocal::put_u32(out + 12, 0);
    gyrocal::put_u64(out + 16, gyrocal::cached_layout_hash());
    gyrocal::put_u64(out + 24, static_cast<std::uint64_t>(total));
    gyrocal::StateWriter w(out + gyrocal::kHeaderSize, total - gyrocal::kHeaderSize - gyrocal::kTrailerSize);
    gyrocal::save_payload(parts, w);
    if (w.overflowed() || w.size() != total - gyrocal::kHeaderSize - gyrocal::kTrailerSize)
        return slot.set(GYROCAL_E_INTERNAL, "gyrocal_estimator_state_save: the state changed size while written");
    gyrocal::put_u32(out + total - gyrocal::kTrailerSize, gyrocal::crc32(out, total - gyrocal::kTrailerSize));
    return GYROCAL_OK;
}

gyrocal_status gyrocal_estimator_state_load(const void *buf, size_t size, gyrocal_estimator **out) {
    gyrocal::ErrorSlot &slot = gyrocal::create_error_slot();
    return gyrocal::guarded(slot, [&]() -> gyrocal_status {
        using namespace gyrocal;
        if (!out) return slot.set(GYROCAL_E_NULL, "gyrocal_estimator_state_load: out is NULL");
        *out = nullptr;
        if (!buf) return slot.set(GYROCAL_E_NULL, "gyrocal_estimator_state_load: buf is NULL");
        const auto *p = static_cast<const unsigned char *>(buf);
        const char *fn = "gyrocal_estimator_state_load";
        if (size < kHeaderSize + kTrailerSize)
            return slot.set(GYROCAL_E_INVALID_ARG, "%s: %zu bytes is shorter than a state header", fn, size);
        if (std::memcmp(p, kMagic, 4) != 0)
            return slot.set(GYROCAL_E_INVALID_ARG, "%s: not an estimator state (bad magic)", fn);
        if (get_u32(p + 4) != kBlobVersion)
            return slot.set(GYROCAL_E_INVALID_ARG, "%s: state layout version %lu, this library reads %lu only",
                            fn, static_cast<unsigned long>(get_u32(p + 4)), static_cast<unsigned long>(kBlobVersion));
        if (get_u32(p + 8) != static_cast<std::uint32_t>(GYROCAL_VERSION_NUMBER))
            return slot.set(GYROCAL_E_INVALID_ARG,
                            "%s: state written by libgyrocal version number %lu, this is %d: a state is "
                            "read by the same library build only",
                            fn, static_cast<unsigned long>(get_u32(p + 8)), GYROCAL_VERSION_NUMBER);
        if (get_u32(p + 12) != 0) return slot.set(GYROCAL_E_INVALID_ARG, "%s: reserved header field is not 0", fn);
        if (get_u64(p + 16) != cached_layout_hash())
            return slot.set(GYROCAL_E_INVALID_ARG,
                            "%s: state written by another build of libgyrocal (layout hash differs): a state "
                            "is read by the same library build only",
                            fn);
        if (get_u64(p + 24) != static_cast<std::uint64_t>(size))
            return slot.set(GYROCAL_E_INVALID_ARG, "%s: the header says %llu bytes, the buffer has %zu (truncated?)",
                            fn, static_cast<unsigned long long>(get_u64(p + 24)), size);
        const std::uint32_t stored = get_u32(p + size - kTrailerSize), actual = crc32(p, size - kTrailerSize);
        if (stored != actual)
            return slot.set(GYROCAL_E_INVALID_ARG, "%s: CRC-32 mismatch (state says 0x%08lx, bytes give 0x%08lx): corrupted",
                            fn, static_cast<unsigned long>(stored), static_cast<unsigned long>(actual));

        StateReader r(p + kHeaderSize, size - kHeaderSize - kTrailerSize);
        gyrocal_estimator_config cfg;
        gyrocal_estimator_config_init(&cfg);
        int method = 0;
        auto get = [&r](auto &v) { r.get(v); };
        config_fields(get, cfg, method);
        if (!r.ok()) return slot.set(GYROCAL_E_INVALID_ARG, "%s: %s", fn, r.error());
        if (method != GYROCAL_METHOD_LS && method != GYROCAL_METHOD_PAPER)
            return slot.set(GYROCAL_E_INVALID_ARG, "%s: configuration method %d is neither LS nor PAPER", fn, method);
        cfg.method = static_cast<gyrocal_method>(method);
        gyrocal_estimator *e = nullptr;
        const gyrocal_status created = gyrocal_estimator_create(&cfg, &e);
        if (created != GYROCAL_OK) {
            // create left its message in this slot; keep its text behind ours. Out of memory
            // stays itself: the blob may be fine.
            char why[sizeof slot.message];
            std::memcpy(why, slot.message, sizeof why);
            return slot.set(created == GYROCAL_E_NO_MEMORY ? GYROCAL_E_NO_MEMORY : GYROCAL_E_INVALID_ARG,
                            "%s: the saved configuration is refused: %s", fn, why);
        }
        // Owned until handed out: whatever fails (or throws) below destroys it.
        std::unique_ptr<gyrocal_estimator, void (*)(gyrocal_estimator *)> owned(e, gyrocal_estimator_destroy);
        const EstimatorParts parts = estimator_parts(*e);
        // The configuration as create resolved it (defaults filled in) must be the saved one,
        // which save writes resolved: so a loaded state saves back to the same bytes.
        if (!same_config(parts.setup->cfg, cfg))
            return slot.set(GYROCAL_E_INVALID_ARG, "%s: the saved configuration is not in resolved form", fn);
        if (!load_payload(parts, r) || !r.at_end()) {
            const char *why = r.ok() ? "bytes left after the state" : r.error();
            return slot.set(GYROCAL_E_INVALID_ARG, "%s: invalid state: %s", fn, why);
        }
        *out = owned.release();
        slot.clear();
        return GYROCAL_OK;
    });
}

gyrocal_status gyrocal_estimator_get_config(const gyrocal_estimator *est, gyrocal_estimator_config *cfg) {
    if (!est) return GYROCAL_E_NULL;
    auto &e = const_cast<gyrocal_estimator &>(*est);
    if (!cfg) return gyrocal::estimator_parts(e).error->set(GYROCAL_E_NULL, "gyrocal_estimator_get_config: cfg is NULL");
    *cfg = gyrocal::estimator_parts(e).setup->cfg;
    return GYROCAL_OK;
}

}  // extern "C"

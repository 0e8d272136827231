// Single-reader triple buffer: one reader thread gets the newest fully written value without
// ever blocking or seeing a half-written one; writers (serialised by the caller, e.g. under a
// mutex) fill the back slot and publish it.
//
// Three slots: the reader owns `front_`, the writer owns `back_`, and `state_` holds the
// third ("middle") index plus a FRESH bit meaning "the middle slot is newer than front".
//  - publish(): writer swaps its fully written back slot into the middle (setting FRESH) and
//    takes the old middle as its new back slot.
//  - read(): if FRESH is set, the reader swaps its front slot into the middle (clearing FRESH)
//    and takes the fresh middle as its new front. The slot returned is then never written
//    until the reader gives it back at a later read().
// Both exchanges are acq_rel: the writer's release / reader's acquire make the slot contents
// visible to the reader; the reader's release / writer's acquire order the reader's last
// reads of a slot before the writer reuses that slot.
#pragma once

#include <atomic>

#if defined(__GNUC__)
#define GYROCAL_TB_UNLIKELY(x) __builtin_expect(!!(x), 0)
#else
#define GYROCAL_TB_UNLIKELY(x) (x)
#endif

namespace gyrocal {

template <class T>
class TripleBuffer {
public:
    explicit TripleBuffer(const T &initial) noexcept {
        for (Slot &s : slots_) s.value = initial;
    }
    TripleBuffer(const TripleBuffer &) = delete;
    TripleBuffer &operator=(const TripleBuffer &) = delete;

    // Reader only (one thread at a time). Lock-free, wait-free, no allocation.
    const T &read() noexcept {
        if (GYROCAL_TB_UNLIKELY((state_.load(std::memory_order_relaxed) & kFresh) != 0u)) {
            // Only the reader clears FRESH, so the middle slot is still fresh here (a writer
            // may have replaced it by an even fresher one, which is what we want).
            const unsigned previous = state_.exchange(front_, std::memory_order_acq_rel);
            front_ = previous & kIndexMask;
        }
        return slots_[front_].value;
    }

    // Writer only, serialised by the caller: fill back(), then publish().
    T &back() noexcept { return slots_[back_].value; }
    void publish() noexcept {
        const unsigned previous = state_.exchange(back_ | kFresh, std::memory_order_acq_rel);
        back_ = previous & kIndexMask;
    }

private:
    static constexpr unsigned kIndexMask = 3u;
    static constexpr unsigned kFresh = 4u;

    struct alignas(64) Slot {
        T value;
    };

    Slot slots_[3];
    alignas(64) std::atomic<unsigned> state_{1u};  // middle = slot 1, not fresh
    alignas(64) unsigned front_ = 0u;              // reader-owned
    alignas(64) unsigned back_ = 2u;               // writer-owned
};

}  // namespace gyrocal

/* Timing and CPU pinning shared by the C benchmarks. */
#ifndef GYROCAL_BENCH_UTIL_H
#define GYROCAL_BENCH_UTIL_H

#include <sched.h>
#include <time.h>

static inline double now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

/* Pins the process to the lowest CPU of its current affinity mask (so `taskset -c K` picks
 * the CPU); returns that CPU or -1. */
static inline int pin_to_one_cpu(void) {
    cpu_set_t set;
    if (sched_getaffinity(0, sizeof set, &set) != 0) return -1;
    for (int cpu = 0; cpu < CPU_SETSIZE; ++cpu) {
        if (CPU_ISSET(cpu, &set)) {
            cpu_set_t one;
            CPU_ZERO(&one);
            CPU_SET(cpu, &one);
            return sched_setaffinity(0, sizeof one, &one) == 0 ? cpu : -1;
        }
    }
    return -1;
}

#endif

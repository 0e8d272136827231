/* An allocation that fails inside gyrocal_estimator_create() or _state_load() (std::bad_alloc
 * in the C++ inside) gives GYROCAL_E_NO_MEMORY with a message naming what was asked for, no
 * handle, nothing leaked, and leaves the library usable: never a crash. The process's address
 * space is limited (RLIMIT_AS) below what the largest allowed record (GYROCAL_MAX_RECORD_S at
 * the default block rate, about 1 GB) needs.
 *
 * Skipped where the limit cannot work: under ASan/TSan (they reserve terabytes of shadow
 * memory and abort on a failed allocation instead of throwing), off Linux/glibc, and where the
 * limit is not enforced (qemu-user ignores it: checked by a probe allocation). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "gyrocal/gyrocal.h"
#include "signals.h"
#include "testing.h"

#if defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || __has_feature(memory_sanitizer)
#define GYROCAL_TEST_SANITIZED 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define GYROCAL_TEST_SANITIZED 1
#endif

#if defined(__linux__) && defined(__GLIBC__) && !defined(GYROCAL_TEST_SANITIZED)
#include <malloc.h>
#include <sys/resource.h>

enum { kHeadroomMB = 256 }; /* above the process's size now: far below the 1 GB asked for */
enum { kCacheSlack = 1024 }; /* bytes, see below */

/* Bytes the C heap holds now (small blocks and mmapped ones): what a leak leaves behind. */
static size_t heap_in_use(void) {
    const struct mallinfo2 m = mallinfo2();
    return m.uordblks + m.hblkhd;
}

static size_t address_space_now(void) {
    FILE *f = fopen("/proc/self/statm", "r");
    unsigned long pages = 0;
    if (f) {
        if (fscanf(f, "%lu", &pages) != 1) pages = 0;
        fclose(f);
    }
    return (size_t)pages * 4096u;
}

static gyrocal_estimator_config largest_record(void) {
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS); /* 100 Hz, 10 blocks/s */
    cfg.max_record_s = GYROCAL_MAX_RECORD_S;
    return cfg;
}

/* A saved state whose configuration is the largest record: small until loaded. */
static unsigned char *largest_record_blob(size_t *size) {
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    cfg.max_record_s = 60.0;
    gyrocal_estimator *e = NULL;
    if (gyrocal_estimator_create(&cfg, &e) != GYROCAL_OK) return NULL;
    *size = gyrocal_estimator_state_size(e);
    unsigned char *blob = malloc(*size);
    gyrocal_status st = gyrocal_estimator_state_save(e, blob, *size);
    gyrocal_estimator_destroy(e);
    if (st != GYROCAL_OK) {
        free(blob);
        return NULL;
    }
    /* max_record_s is the last double of the saved configuration's first part: find 60.0 */
    const double was = 60.0, now = GYROCAL_MAX_RECORD_S;
    int found = 0;
    for (size_t i = 32; i + sizeof was <= *size - 4; ++i)
        if (memcmp(blob + i, &was, sizeof was) == 0) {
            memcpy(blob + i, &now, sizeof now);
            ++found;
        }
    if (found != 1) { /* ambiguous: the test would not know what it changed */
        free(blob);
        return NULL;
    }
    gyrocal_test_restamp(blob, *size);
    return blob;
}

int main(void) {
    size_t blob_size = 0;
    unsigned char *blob = largest_record_blob(&blob_size);
    CHECK(blob != NULL, "a blob of the largest record");

    struct rlimit old;
    CHECK(getrlimit(RLIMIT_AS, &old) == 0, "getrlimit");
    struct rlimit lim = old;
    lim.rlim_cur = (rlim_t)(address_space_now() + (size_t)kHeadroomMB * 1024u * 1024u);
    if (old.rlim_cur != RLIM_INFINITY && old.rlim_cur < lim.rlim_cur) lim.rlim_cur = old.rlim_cur;
    CHECK(setrlimit(RLIMIT_AS, &lim) == 0, "setrlimit");
    void *probe = malloc((size_t)2 * kHeadroomMB * 1024u * 1024u);
    if (probe != NULL) { /* the limit is not enforced here (qemu-user): nothing to test */
        free(probe);
        setrlimit(RLIMIT_AS, &old);
        free(blob);
        printf("test_estimator_no_memory: skipped (RLIMIT_AS not enforced)\n");
        return gyrocal_test_finish("test_estimator_no_memory");
    }

    /* create: the largest allowed record passes validation and its allocation fails */
    const gyrocal_estimator_config cfg = largest_record();
    gyrocal_estimator *e = NULL;
    CHECK_STATUS(gyrocal_estimator_create(&cfg, &e), GYROCAL_E_NO_MEMORY);
    /* The first failure may make one-time allocations of the runtime; the second must not
     * grow the heap beyond glibc's per-thread cache of small freed blocks (mallinfo counts
     * them in use: about 100 bytes per create here, successful ones too). What a failed
     * create used to leak is the handle and the parts allocated before the failure: tens of
     * KB at least, megabytes here. */
    const size_t before = heap_in_use();
    e = (gyrocal_estimator *)&e;
    CHECK_STATUS(gyrocal_estimator_create(&cfg, &e), GYROCAL_E_NO_MEMORY);
    CHECK(e == NULL, "no handle");
    const char *msg = gyrocal_create_error();
    CHECK(strstr(msg, "gyrocal_estimator_create: out of memory") != NULL, msg);
    CHECK(strstr(msg, "max_record_s 43200 s") != NULL, msg);
    CHECK(heap_in_use() <= before + kCacheSlack, "a failed create frees what it made");

    /* state load of a blob whose configuration is that record: the same, named by load */
    if (blob) {
        const size_t before_load = heap_in_use();
        e = (gyrocal_estimator *)&e;
        CHECK_STATUS(gyrocal_estimator_state_load(blob, blob_size, &e), GYROCAL_E_NO_MEMORY);
        CHECK(e == NULL, "no handle");
        msg = gyrocal_create_error();
        CHECK(strstr(msg, "gyrocal_estimator_state_load") != NULL && strstr(msg, "out of memory") != NULL,
              msg);
        CHECK(heap_in_use() <= before_load + kCacheSlack, "a failed load frees what it made");
    }

    /* and the library goes on: a small estimator runs to the signal's truth */
    signal_spec spec;
    signal_default(&spec);
    spec.duration_s = 300.0;
    spec.coupling[0] = 1.0;
    spec.coupling[1] = 2e-4;
    signal_data d = signal_make(&spec);
    gyrocal_estimator_config small = signal_config(GYROCAL_METHOD_LS);
    small.max_record_s = 600.0;
    gyrocal_dither_result r;
    CHECK_STATUS(signal_run(&small, &d, &r), GYROCAL_OK);
    CHECK_CLOSE(r.coupling[0], 1.0, 0.0, 1e-6, "coupling after the failures");
    CHECK_CLOSE(r.coupling[1], 2e-4, 0.0, 1e-6, "coupling after the failures");
    signal_free(&d);

    CHECK(setrlimit(RLIMIT_AS, &old) == 0, "restore the limit");
    free(blob);
    return gyrocal_test_finish("test_estimator_no_memory");
}

#else

int main(void) {
    printf("test_estimator_no_memory: skipped (needs Linux/glibc without ASan/TSan)\n");
    return gyrocal_test_finish("test_estimator_no_memory");
}

#endif

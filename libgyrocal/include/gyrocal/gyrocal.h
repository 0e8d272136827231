/*
 * libgyrocal: measurement and compensation of gyro installation (misalignment) errors of
 * inertial navigation systems by the gyro-axis dither technique.
 *
 * C99 public interface. Conventions (frames, signs, units) are in docs/conventions.md; the
 * estimators are defined exactly in docs/estimators.md.
 *
 * General rules
 *  - Every function is prefixed gyrocal_. Objects are opaque handles with create / reset /
 *    destroy; destroy(NULL) is a no-op.
 *  - Functions that can fail return a gyrocal_status. A failing call on a handle stores a
 *    message naming the problem, read with the handle's *_last_error(). A failing call
 *    without a handle -- every *_create(), gyrocal_butter_sos(), the calibration image
 *    read/write -- stores it in one per-thread slot read with gyrocal_create_error(); a
 *    success of any of these clears it.
 *  - Every *_last_error(NULL) returns gyrocal_create_error(): the handle of a failed create
 *    is NULL, so `if (create(&h) != GYROCAL_OK) puts(x_last_error(h));` prints why.
 *  - Units are SI and stated on every argument: s, rad, rad/s, Hz. Angles in arcsec exist only
 *    in file formats and in the Python layer, never here.
 *  - Array strides are in elements (doubles), not bytes, and may be any non-zero value.
 *  - No allocation after create, no locks on the hot paths (push, apply). No C++ exception
 *    crosses this interface.
 *  - Thread safety: one handle is used by one thread at a time, except the compensator, whose
 *    update functions may be called from other threads while one thread applies.
 */
#ifndef GYROCAL_GYROCAL_H
#define GYROCAL_GYROCAL_H

#include <stddef.h>
#include <stdint.h>

#define GYROCAL_VERSION_MAJOR 0
#define GYROCAL_VERSION_MINOR 1
#define GYROCAL_VERSION_PATCH 0
/** MAJOR * 10000 + MINOR * 100 + PATCH, compare with gyrocal_version_number(). */
#define GYROCAL_VERSION_NUMBER \
    (GYROCAL_VERSION_MAJOR * 10000 + GYROCAL_VERSION_MINOR * 100 + GYROCAL_VERSION_PATCH)

#if defined(GYROCAL_STATIC_DEFINE)
#define GYROCAL_API
#elif defined(_WIN32) || defined(__CYGWIN__)
#if defined(GYROCAL_BUILDING)
#define GYROCAL_API __declspec(dllexport)
#else
#define GYROCAL_API __declspec(dllimport)
#endif
#elif defined(__GNUC__) && __GNUC__ >= 4
#define GYROCAL_API __attribute__((visibility("default")))
#else
#define GYROCAL_API
#endif

#ifdef __cplusplus
extern "C" {
#endif

/* ---------------------------------------------------------------------------------------- */
/* Status, version                                                                           */
/* ---------------------------------------------------------------------------------------- */

typedef enum gyrocal_status {
    GYROCAL_OK = 0,
    GYROCAL_E_NULL = 1,              /**< a required pointer argument is NULL */
    GYROCAL_E_INVALID_ARG = 2,       /**< an argument or configuration value is out of range */
    GYROCAL_E_NO_MEMORY = 3,         /**< allocation failed (create only) */
    GYROCAL_E_TIME = 4,              /**< timestamp off the nominal grid: gap, duplicate,
                                          backwards, or a rate that contradicts the config */
    GYROCAL_E_INSUFFICIENT_DATA = 5, /**< fewer than two whole dither periods, or regressors
                                          not separable over the data so far */
    GYROCAL_E_NO_DITHER = 6,         /**< the measured dither is absent (< 5 % of nominal) */
    GYROCAL_E_SINGULAR = 7,          /**< a matrix that must be inverted is singular */
    GYROCAL_E_UNOBSERVABLE = 8,      /**< the experiment plan observes none of the angles */
    GYROCAL_E_CAPACITY = 9,          /**< a fixed capacity (e.g. experiments) is exhausted */
    GYROCAL_E_INTERNAL = 10,         /**< a bug in libgyrocal; please report it */
    /* Calibration image (gyrocal_calibration_image_read/_write), docs/file-formats.md: */
    GYROCAL_E_IMAGE_SIZE = 11,       /**< buffer length is not the image size (or too small) */
    GYROCAL_E_IMAGE_MAGIC = 12,      /**< not a calibration image: bad magic */
    GYROCAL_E_IMAGE_BYTE_ORDER = 13, /**< byte order marker is not the layout's little endian */
    GYROCAL_E_IMAGE_VERSION = 14,    /**< unknown image layout version */
    GYROCAL_E_IMAGE_CRC = 15,        /**< CRC-32 does not match the image bytes */
    GYROCAL_E_IMAGE_MATRIX = 16,     /**< M or C non-finite or singular */
    GYROCAL_E_IMAGE_NOT_INVERSE = 17, /**< M C differs from I by more than the tolerance */
    GYROCAL_E_IMAGE_FIELD = 18       /**< another field out of range (angle, scale factor,
                                          bias, observability bits, reserved, source text) */
} gyrocal_status;

/** Static English description of a status code (never NULL). */
GYROCAL_API const char *gyrocal_strerror(gyrocal_status status);

/** GYROCAL_VERSION_NUMBER of the library actually linked. */
GYROCAL_API int gyrocal_version_number(void);

/** "MAJOR.MINOR.PATCH" of the library actually linked. */
GYROCAL_API const char *gyrocal_version_string(void);

/**
 * Message of the last failed call on the calling thread that has no handle to hold one:
 * every *_create(), gyrocal_butter_sos(), gyrocal_calibration_image_read/_write() ("" if
 * the last of these calls succeeded). Every *_last_error(NULL) returns this text, so
 * passing the NULL handle of a failed create gives its message, for every handle type.
 */
GYROCAL_API const char *gyrocal_create_error(void);

/* ---------------------------------------------------------------------------------------- */
/* Butterworth low-pass design and second-order-section filtering                           */
/* ---------------------------------------------------------------------------------------- */

#define GYROCAL_BUTTER_MAX_ORDER 8

/** Number of second-order sections of an order-N design: (N + 1) / 2. */
GYROCAL_API size_t gyrocal_butter_sections(int order);

/**
 * Digital Butterworth low-pass of order 1..GYROCAL_BUTTER_MAX_ORDER, cutoff_hz (-3 dB) with
 * 0 < cutoff_hz < sample_rate_hz / 2, by analog prototype and prewarped bilinear transform.
 * Writes gyrocal_butter_sections(order) rows of 6 coefficients [b0 b1 b2 1 a1 a2] to sos
 * (row-major), the layout and values of scipy.signal.butter(order, cutoff_hz,
 * fs=sample_rate_hz, output='sos'). max_sections is the capacity of sos in rows. No handle:
 * a failure's message is read with gyrocal_create_error().
 */
GYROCAL_API gyrocal_status gyrocal_butter_sos(int order, double cutoff_hz, double sample_rate_hz,
                                              double *sos, size_t max_sections,
                                              size_t *n_sections);

typedef struct gyrocal_sosfilt gyrocal_sosfilt;

/** Streaming cascade of second-order sections (transposed direct form II, zero state). */
GYROCAL_API gyrocal_status gyrocal_sosfilt_create(const double *sos, size_t n_sections,
                                                  gyrocal_sosfilt **out);
/** Filters n samples x[i * x_stride] into y[i * y_stride]; x == y (same stride) is allowed. */
GYROCAL_API gyrocal_status gyrocal_sosfilt_process(gyrocal_sosfilt *filter, const double *x,
                                                   ptrdiff_t x_stride, double *y,
                                                   ptrdiff_t y_stride, size_t n);
GYROCAL_API void gyrocal_sosfilt_reset(gyrocal_sosfilt *filter);
GYROCAL_API void gyrocal_sosfilt_destroy(gyrocal_sosfilt *filter);
GYROCAL_API const char *gyrocal_sosfilt_last_error(const gyrocal_sosfilt *filter);

/* ---------------------------------------------------------------------------------------- */
/* Dither estimator                                                                          */
/* ---------------------------------------------------------------------------------------- */

#define GYROCAL_MAX_CHANNELS 3
#define GYROCAL_MAX_DISTURBANCES 4

typedef enum gyrocal_method {
    GYROCAL_METHOD_LS = 0,   /**< least squares over whole periods (default, efficient) */
    GYROCAL_METHOD_PAPER = 1 /**< the paper's lock-in with a Butterworth low-pass */
} gyrocal_method;

/* Result quality flags (gyrocal_dither_result.flags), see docs/estimators.md. */
#define GYROCAL_FLAG_NOT_SETTLED 0x01u   /**< paper: no whole period after lpf_settle_s */
#define GYROCAL_FLAG_FEW_PERIODS 0x02u   /**< fewer whole periods than min_periods */
#define GYROCAL_FLAG_AMPLITUDE_OFF 0x04u /**< measured dither amplitude off nominal */
#define GYROCAL_FLAG_FREQUENCY_OFF 0x08u /**< measured dither frequency off nominal */
#define GYROCAL_FLAG_NONFINITE 0x10u     /**< non-finite samples were seen (and skipped) */
#define GYROCAL_FLAG_SATURATED 0x20u     /**< saturated gyro samples were seen (and skipped) */
#define GYROCAL_FLAG_NO_DITHER 0x40u     /**< the dither is absent */
#define GYROCAL_FLAG_SEA_OFF 0x80u       /**< ls: the record outgrew max_record_s, so the result
                                              is the plain ls fit (no kinematic regressors, no
                                              line search; declared lines only) */
#define GYROCAL_FLAG_SPIKES 0x100u       /**< isolated spikes were seen (and skipped) */

/** Lines the ls line search finds at most per channel (gyrocal_estimator_config.max_lines). */
#define GYROCAL_MAX_FOUND_LINES 16

/** Largest gyrocal_estimator_config.max_record_s, s (12 h; create then allocates about
    770 MB at the default 10 blocks/s, measured at 100 Hz, T0 = 20 s). */
#define GYROCAL_MAX_RECORD_S 43200.0
/** Most blocks the ls at sea record may hold at max_record_s (2^19, about 1 GB of workspace;
    14.5 h at the default 10 blocks/s, so GYROCAL_MAX_RECORD_S binds first unless blocks are
    shorter than 0.08 s: a short block_s or dither period, or a high disturbance line). */
#define GYROCAL_MAX_RECORD_BLOCKS 524288

/** Estimator configuration. Always fill with gyrocal_estimator_config_init() first. */
typedef struct gyrocal_estimator_config {
    size_t struct_size;          /**< sizeof(gyrocal_estimator_config), set by _init */
    double sample_rate_hz;       /**< Hz, > 0 (required) */
    int channels;                /**< gyro channels 1..GYROCAL_MAX_CHANNELS (default 3) */
    double dither_amplitude_rad; /**< nominal dither amplitude theta0, rad, > 0 (required) */
    double dither_period_s;      /**< nominal dither period T0, s, > 0 (required) */
    gyrocal_method method;       /**< default GYROCAL_METHOD_LS */
    double settle_s;             /**< coarse-alignment time skipped, s, >= 0 (default 20) */
    double dither_start_s;       /**< log time of dither phase 0, s; NaN = first used sample */
    int lpf_order;               /**< paper: Butterworth order 1..8 (default 3) */
    double lpf_cutoff_hz;        /**< paper: cutoff, Hz; 0 = f0/10 (default) */
    double lpf_settle_s;         /**< paper: time before the DC level is read, s; NaN = default */
    int harmonics;               /**< ls: dither harmonics 2..H regressed, H in 1..4 (default 3) */
    int drift_order;             /**< ls: polynomial nuisance degree 0..2 (default 1) */
    int n_disturbances;          /**< ls: number of entries of disturbance_hz used, 0..4 */
    double disturbance_hz[GYROCAL_MAX_DISTURBANCES]; /**< ls: base disturbance lines, Hz */
    int disturbance_sidebands;   /**< ls: sidebands |f +- s f0| regressed, s in 0..3 (default 3) */
    int taper_periods;           /**< ls: raised-cosine ramps at both ends, periods 0..8 (default 3) */
    double block_s;              /**< ls: longest block, s (default 0.1): longer blocks are faster
                                      but alias content near multiples of 1/block_s */
    double saturation_rad_s;     /**< |gyro| >= this is saturated, rad/s; 0 = off (default) */
    double amplitude_tol;        /**< relative, AMPLITUDE_OFF threshold (default 0.1) */
    double frequency_tol;        /**< relative, FREQUENCY_OFF threshold (default 0.01) */
    int min_periods;             /**< FEW_PERIODS below this many whole periods (default 10) */
    double time_tol;             /**< allowed timestamp deviation, in samples (default 0.25) */
    /* ls at sea (docs/estimators.md, "Method ls at sea"): nothing about the ship's motion
       needs to be declared. On when kinematic_regressors != 0 or max_lines > 0. */
    int kinematic_regressors;    /**< ls: the other channels' rates and their products with
                                      tan(dither angle) as nuisance regressors, 0/1 (default 1) */
    int max_lines;               /**< ls: narrow lines the search may add per channel,
                                      0..GYROCAL_MAX_FOUND_LINES (default 16; 0 = no search) */
    double line_false_alarm;     /**< ls: probability that one search step adds a line to
                                      white noise, (0, 1) (default 0.01) */
    double max_record_s;         /**< ls: longest record of whole periods the sea stage keeps,
                                      s, in (0, GYROCAL_MAX_RECORD_S = 43200] (default 1800);
                                      create allocates about 2 KB per block (10 blocks/s by
                                      default: about 36 MB at 1800 s) for it, at most
                                      GYROCAL_MAX_RECORD_BLOCKS blocks. Beyond either limit
                                      create and state_load give GYROCAL_E_INVALID_ARG
                                      naming it, and allocate nothing */
    /* ls at sea, references (docs/estimators.md, "References"): what the experiment plan says
       of each channel's coupling before the data. A channel whose own coupling the data
       determine worse than this prior (the vertical gyro in swell, whose heading motion at
       f0 no other gyro measures) lends the other channels its rate and the angle it measures
       as regressors, and their couplings are composed with the prior. */
    double coupling_prior[GYROCAL_MAX_CHANNELS];     /**< ls: nominal coupling of each channel,
                                                          (-): the ideal gyro's input axis . the
                                                          dither axis, e.g. 1, 0, 0 (default 0) */
    double coupling_prior_std[GYROCAL_MAX_CHANNELS]; /**< ls: its 1-sigma, (-), finite, >= 0;
                                                          0 = no prior: the channel lends no
                                                          reference columns, and its lent
                                                          columns (the second pass) are
                                                          composed with its own estimate
                                                          (default 0, every channel) */
    /* Gyro sampling aperture (docs/estimators.md, "Sampling aperture"), both methods: each gyro
       sample is the mean rate over [t_n + gyro_aperture_end_s - gyro_aperture_s,
       t_n + gyro_aperture_end_s], t_n its time stamp; the encoder angle is read at t_n. The
       couplings are divided by that interval's response at the dither frequency,
       sinc(pi f a) exp(i 2 pi f (end - a/2)). Nothing in the data tells an interval mean from
       an instantaneous rate: the user declares it. */
    double gyro_aperture_s;      /**< its length a, s, in [0, dither_period_s / 4]; 0 = the
                                      samples are instantaneous rates (default). An
                                      angle-increment gyro: a = 1/sample_rate_hz */
    double gyro_aperture_end_s;  /**< where it ends relative to the stamp, s, in
                                      [-dither_period_s / 4, dither_period_s / 4]: 0 = ends at
                                      the stamp (an increment since the previous sample, stamped
                                      at its end; default), a/2 = centred on the stamp */
} gyrocal_estimator_config;

/** Estimator result. Couplings are dimensionless (gyro rad/s per rad/s of dither rate). */
typedef struct gyrocal_dither_result {
    size_t struct_size;                       /**< sizeof(gyrocal_dither_result), set by _result */
    int channels;
    double coupling[GYROCAL_MAX_CHANNELS];    /**< in-phase coupling c (-), see estimators.md */
    double quadrature[GYROCAL_MAX_CHANNELS];  /**< quadrature q (-): g = c dtheta/dt + q w theta */
    double coupling_std[GYROCAL_MAX_CHANNELS];   /**< 1-sigma of coupling (-) */
    double quadrature_std[GYROCAL_MAX_CHANNELS]; /**< 1-sigma of quadrature (-) */
    double noise_rad_s[GYROCAL_MAX_CHANNELS]; /**< ls: white-equivalent per-sample noise at the
                                                   dither frequency, rad/s; NaN for paper */
    double bias_rad_s[GYROCAL_MAX_CHANNELS];  /**< ls: gyro bias at the record centre, rad/s;
                                                   NaN for paper */
    int64_t periods;                          /**< whole dither periods used */
    int64_t samples_used;                     /**< samples in those periods */
    double dither_amplitude_rad;              /**< measured dither amplitude, rad */
    double dither_frequency_hz;               /**< measured dither frequency, Hz */
    double dither_phase_rad;                  /**< measured phase vs dither_start_s, rad */
    uint32_t flags;                           /**< GYROCAL_FLAG_* */
    int64_t n_nonfinite;                      /**< samples skipped as non-finite */
    int64_t n_saturated;                      /**< samples skipped as saturated */
    int n_lines[GYROCAL_MAX_CHANNELS];        /**< ls at sea: lines found per channel (its
                                                   own search, the first pass) */
    double lines_hz[GYROCAL_MAX_CHANNELS][GYROCAL_MAX_FOUND_LINES]; /**< their frequencies, Hz */
    int64_t n_spikes;                         /**< samples skipped as isolated spikes (finite,
                                                   unsaturated, far off their neighbours'
                                                   trend: docs/estimators.md, "Spikes") */
} gyrocal_dither_result;

typedef struct gyrocal_estimator gyrocal_estimator;

/** Fills cfg with the defaults above; required fields are set to 0 (invalid until set). */
GYROCAL_API void gyrocal_estimator_config_init(gyrocal_estimator_config *cfg);

/** Validates cfg and allocates everything the estimator will ever need. */
GYROCAL_API gyrocal_status gyrocal_estimator_create(const gyrocal_estimator_config *cfg,
                                                    gyrocal_estimator **out);

/**
 * Pushes n samples (any n, any number of calls). Sample i has time t_s[i * t_stride] (s),
 * measured dither angle dither_rad[i * dither_stride] (rad) and gyro channel c rate
 * gyro_rad_s[i * gyro_row_stride + c * gyro_channel_stride] (rad/s). On GYROCAL_E_TIME the
 * samples before the offending one are kept and the estimator stays usable.
 */
GYROCAL_API gyrocal_status gyrocal_estimator_push(gyrocal_estimator *est, size_t n,
                                                  const double *t_s, ptrdiff_t t_stride,
                                                  const double *dither_rad,
                                                  ptrdiff_t dither_stride,
                                                  const double *gyro_rad_s,
                                                  ptrdiff_t gyro_row_stride,
                                                  ptrdiff_t gyro_channel_stride);

/**
 * The estimate over the whole periods pushed so far (available at any time). On
 * GYROCAL_E_INSUFFICIENT_DATA or GYROCAL_E_NO_DITHER the result is still filled: counts and
 * flags are valid, the estimates are NaN. Allocates nothing (its workspace is made by
 * create) and needs at most ~100 KB of the calling thread's stack (90 KB measured at the
 * largest regression; push needs ~21 KB), whatever the record length.
 */
GYROCAL_API gyrocal_status gyrocal_estimator_result(gyrocal_estimator *est,
                                                    gyrocal_dither_result *result);

/** Total samples accepted by push since create or reset. */
GYROCAL_API int64_t gyrocal_estimator_samples(const gyrocal_estimator *est);
GYROCAL_API void gyrocal_estimator_reset(gyrocal_estimator *est);
GYROCAL_API void gyrocal_estimator_destroy(gyrocal_estimator *est);
GYROCAL_API const char *gyrocal_estimator_last_error(const gyrocal_estimator *est);

/**
 * The configuration an estimator runs with, defaults resolved (lpf_cutoff_hz and lpf_settle_s
 * as computed, never 0 / NaN). Creating an estimator from it gives the same estimator.
 */
GYROCAL_API gyrocal_status gyrocal_estimator_get_config(const gyrocal_estimator *est,
                                                        gyrocal_estimator_config *cfg);

/*
 * Saved state (docs/estimators.md, "Pickling"): the whole state of an estimator at any point
 * of a record (configuration, counters, block sums, period stores, noise batches, filter
 * states, the sea record) as one byte string, from which _load makes a new estimator that
 * continues exactly where the saved one was: the same pushes then give bitwise the same
 * results. For sending an estimator to another process or keeping it across a restart of the
 * same program.
 *
 * NOT a file format: a state is read back only by the same build of libgyrocal (same
 * version, compiler, target and layout; the blob's header checks all of them) and in the
 * host's byte order. Keep logs, not states, for the long term. Bitwise resumption also needs
 * the same CPU dispatch (GYROCAL_MAX_ISA, docs/performance.md) in the loading process: on
 * another instruction set the rest of the record is computed as that machine computes it.
 *
 * The size is fixed by the configuration up to the ls at sea record, which grows with the
 * record up to max_record_s (about 80 bytes per block), so it is bounded.
 */

/** Bytes that gyrocal_estimator_state_save() writes now (0 for est NULL). */
GYROCAL_API size_t gyrocal_estimator_state_size(const gyrocal_estimator *est);

/**
 * Writes the state into buf[0 .. cap) (any alignment). GYROCAL_E_CAPACITY, with nothing
 * written, if cap < gyrocal_estimator_state_size(est). The estimator is not changed.
 */
GYROCAL_API gyrocal_status gyrocal_estimator_state_save(const gyrocal_estimator *est, void *buf,
                                                        size_t cap);

/**
 * A new estimator (*out, destroy it as any other) from the size bytes at buf (any alignment),
 * written by gyrocal_estimator_state_save() of this build. Any other byte string -- empty,
 * truncated, extended, corrupted (CRC-32), from another version or build, or a well-formed
 * one whose state this configuration cannot reach -- gives GYROCAL_E_INVALID_ARG and *out =
 * NULL, with the reason in gyrocal_create_error() (as for *_create()); never a crash.
 * GYROCAL_E_NO_MEMORY when the estimator of the saved configuration cannot be allocated.
 */
GYROCAL_API gyrocal_status gyrocal_estimator_state_load(const void *buf, size_t size,
                                                        gyrocal_estimator **out);

/* ---------------------------------------------------------------------------------------- */
/* Calibration solver                                                                        */
/* ---------------------------------------------------------------------------------------- */

#define GYROCAL_SOLVER_MAX_EXPERIMENTS 64

/* Parameter order used by misalignment arrays and observability bits. */
enum {
    GYROCAL_M_XY = 0, /**< m_xy = u_x . e_y */
    GYROCAL_M_XZ = 1,
    GYROCAL_M_YX = 2,
    GYROCAL_M_YZ = 3,
    GYROCAL_M_ZX = 4,
    GYROCAL_M_ZY = 5
};
/* Observability bits (gyrocal_calibration.observable): 1 << GYROCAL_M_* for the angles and
 * these for the scale-factor errors. */
#define GYROCAL_OBS_SCALE_X (1u << 6)
#define GYROCAL_OBS_SCALE_Y (1u << 7)
#define GYROCAL_OBS_SCALE_Z (1u << 8)

/** One experiment of a plan: dither axis in the gimbal frame G and the azimuth lock angle. */
typedef struct gyrocal_experiment_def {
    const char *name;          /**< static name, e.g. "east" */
    double dither_axis_g[3];   /**< unit vector in G (x = pitch gimbal, z = azimuth) */
    double psi_rad;            /**< nominal azimuth lock angle, rad, CCW positive from above */
} gyrocal_experiment_def;

/**
 * The paper's plan: "east" (psi = 90 deg, pitch dither), "north" (psi = 0, pitch dither),
 * "azimuth" (psi = 0, azimuth dither). Copies up to max entries; returns the plan's size (3).
 */
GYROCAL_API size_t gyrocal_plan_paper(gyrocal_experiment_def *plan, size_t max);

/** Bytes of gyrocal_calibration.source, terminating NUL included. */
#define GYROCAL_CALIBRATION_SOURCE_SIZE 128

/**
 * A calibration: solved (gyrocal_solver_solve) or decoded from a calibration image
 * (gyrocal_calibration_image_read). M is the forward model, C = M^-1 the correction
 * (row-major 3x3). A plain struct: copy it, keep it in static storage, fill it by hand.
 */
typedef struct gyrocal_calibration {
    size_t struct_size;              /**< sizeof(gyrocal_calibration), set by _solve */
    double forward_model_M[9];       /**< omega_meas = M omega_P + b (-), row-major */
    double correction_C[9];          /**< omega_corrected = C (omega_meas - b) (-), row-major */
    double misalignment_rad[6];      /**< m_ij, rad, order GYROCAL_M_*; unobservable: 0 */
    double misalignment_std_rad[6];  /**< 1-sigma, rad; NaN where unobservable */
    double scale_factor[3];          /**< k_i (-); NaN where unobservable */
    double scale_factor_std[3];      /**< 1-sigma (-); NaN where unobservable */
    double row_covariance[3][9];     /**< covariance of row i of M, row-major 3x3 (-) */
    uint32_t observable;             /**< bits 1 << GYROCAL_M_*, GYROCAL_OBS_SCALE_* */
    int n_experiments;
    int n_observations;              /**< couplings used (channels with finite std > 0) */
    double chi2;                     /**< sum of squared normalised residuals */
    int dof;                         /**< n_observations - observable row components */
    double bias_rad_s[3];            /**< gyro bias b, rad/s; NaN (all three) when not estimated
                                          (the dither procedure does not estimate it) */
    int64_t created_unix_us;         /**< creation time, microseconds since 1970-01-01 UTC;
                                          0 = unknown (the solver leaves it 0) */
    char source[GYROCAL_CALIBRATION_SOURCE_SIZE]; /**< provenance, UTF-8, NUL-terminated,
                                          at most GYROCAL_CALIBRATION_SOURCE_SIZE - 1 bytes */
} gyrocal_calibration;

typedef struct gyrocal_solver gyrocal_solver;

GYROCAL_API gyrocal_status gyrocal_solver_create(gyrocal_solver **out);

/**
 * Adds one experiment: dither axis (unit vector in G, normalised here), the azimuth lock
 * angle psi_rad (use the encoder-measured value when logged), and the measured couplings of
 * the three gyros (-) with their 1-sigma (-). A channel whose std is NaN, infinite or <= 0
 * is ignored (not measured).
 */
GYROCAL_API gyrocal_status gyrocal_solver_add(gyrocal_solver *solver,
                                              const double dither_axis_g[3], double psi_rad,
                                              const double coupling[3],
                                              const double coupling_std[3]);

/** Weighted least squares on the exact model; fills cal. See docs/solver.md. */
GYROCAL_API gyrocal_status gyrocal_solver_solve(gyrocal_solver *solver,
                                                gyrocal_calibration *cal);

/** After a successful solve: residual (measured - predicted coupling, -) of experiment i. */
GYROCAL_API gyrocal_status gyrocal_solver_residual(const gyrocal_solver *solver,
                                                   size_t experiment, double residual[3]);
GYROCAL_API size_t gyrocal_solver_experiments(const gyrocal_solver *solver);
GYROCAL_API void gyrocal_solver_reset(gyrocal_solver *solver);
GYROCAL_API void gyrocal_solver_destroy(gyrocal_solver *solver);
GYROCAL_API const char *gyrocal_solver_last_error(const gyrocal_solver *solver);

/* ---------------------------------------------------------------------------------------- */
/* Compensation (the navigation computer's hot path)                                        */
/* ---------------------------------------------------------------------------------------- */

typedef struct gyrocal_compensator gyrocal_compensator;

/** From the correction C (row-major, -) and bias (rad/s, NULL = zero). */
GYROCAL_API gyrocal_status gyrocal_compensator_create_from_correction(
    const double correction_C[9], const double bias_rad_s[3], gyrocal_compensator **out);
/** From the forward model M (row-major, -), inverted here; GYROCAL_E_SINGULAR if singular. */
GYROCAL_API gyrocal_status gyrocal_compensator_create_from_model(const double forward_model_M[9],
                                                                 const double bias_rad_s[3],
                                                                 gyrocal_compensator **out);

/**
 * Replace the calibration. May be called from any thread while one other thread applies:
 * the applying thread never blocks and never sees a torn (mixed) calibration; it picks the
 * new one up at its next apply call. Updaters are serialised among themselves.
 */
GYROCAL_API gyrocal_status gyrocal_compensator_update_correction(gyrocal_compensator *comp,
                                                                 const double correction_C[9],
                                                                 const double bias_rad_s[3]);
GYROCAL_API gyrocal_status gyrocal_compensator_update_model(gyrocal_compensator *comp,
                                                            const double forward_model_M[9],
                                                            const double bias_rad_s[3]);

/**
 * Rates: out = C (in - b) for n samples of 3 contiguous values (rad/s); sample i starts at
 * in[i * in_stride] and out[i * out_stride] (strides in doubles, |stride| >= 3). in == out is
 * allowed with equal strides; blocks that overlap otherwise (their min/max byte extents
 * intersect, e.g. out = in + 3) are refused with GYROCAL_E_INVALID_ARG, nothing written. One
 * applying thread per compensator. The same rules hold for apply_increment and
 * drift_equivalent.
 */
GYROCAL_API gyrocal_status gyrocal_compensator_apply_rate(gyrocal_compensator *comp, size_t n,
                                                          const double *in, ptrdiff_t in_stride,
                                                          double *out, ptrdiff_t out_stride);
/** Angle increments over dt_s each (rad, dt_s in s, > 0): out = C (in - b dt_s). */
GYROCAL_API gyrocal_status gyrocal_compensator_apply_increment(gyrocal_compensator *comp,
                                                               size_t n, const double *in,
                                                               ptrdiff_t in_stride, double *out,
                                                               ptrdiff_t out_stride,
                                                               double dt_s);
/** One rate sample (rad/s), no checks: the lowest-latency path. comp, in, out non-NULL. */
GYROCAL_API void gyrocal_compensator_apply1(gyrocal_compensator *comp, const double in[3],
                                            double out[3]);
/**
 * Platform-INS form: the drift-equivalent correction eps = (M - I) omega_cmd (rad/s) of
 * platform torquing commands omega_cmd (rad/s), same layout as apply_rate.
 */
GYROCAL_API gyrocal_status gyrocal_compensator_drift_equivalent(gyrocal_compensator *comp,
                                                                size_t n, const double *cmd,
                                                                ptrdiff_t cmd_stride,
                                                                double *eps,
                                                                ptrdiff_t eps_stride);
/** The latest calibration given to create or update (any pointer may be NULL). */
GYROCAL_API gyrocal_status gyrocal_compensator_get(gyrocal_compensator *comp,
                                                   double correction_C[9],
                                                   double forward_model_M[9],
                                                   double bias_rad_s[3]);
GYROCAL_API void gyrocal_compensator_destroy(gyrocal_compensator *comp);
GYROCAL_API const char *gyrocal_compensator_last_error(const gyrocal_compensator *comp);

/* ---------------------------------------------------------------------------------------- */
/* Calibration image for firmware (byte layout: docs/file-formats.md)                        */
/* ---------------------------------------------------------------------------------------- */

/** Bytes of a calibration image of layout version GYROCAL_CALIBRATION_IMAGE_VERSION. */
#define GYROCAL_CALIBRATION_IMAGE_SIZE 480
/** Layout version written by _write and the only one _read accepts. */
#define GYROCAL_CALIBRATION_IMAGE_VERSION 1
/** Largest allowed max |(M C - I)_ij| (-) of an image (read and write). */
#define GYROCAL_CALIBRATION_INVERSE_TOL 1e-9

/**
 * Decodes the image in buf[0 .. len) into cal: len must be GYROCAL_CALIBRATION_IMAGE_SIZE.
 * Checked in this order, each with its own status: size, magic, byte order marker, layout
 * version, CRC-32, then the content (M and C finite and non-singular, M C = I within
 * GYROCAL_CALIBRATION_INVERSE_TOL, angles and scale factors finite or NaN where the image
 * says unobservable, bias all finite or all NaN, reserved bytes zero, source NUL-terminated).
 * Fields the image does not hold (row_covariance, chi2, counts) are NaN or 0. Works on any
 * host byte order and alignment of buf; no file system, no allocation. On failure cal is
 * untouched and gyrocal_create_error() names the problem.
 */
GYROCAL_API gyrocal_status gyrocal_calibration_image_read(const void *buf, size_t len,
                                                          gyrocal_calibration *cal);

/**
 * Encodes cal into buf (capacity len bytes, at least GYROCAL_CALIBRATION_IMAGE_SIZE) and sets
 * *written (may be NULL) to the image size. cal is checked as _read checks an image, so an
 * image that is written always reads back; on failure nothing is written to buf, *written is
 * 0 and gyrocal_create_error() names the problem.
 */
GYROCAL_API gyrocal_status gyrocal_calibration_image_write(const gyrocal_calibration *cal,
                                                           void *buf, size_t len,
                                                           size_t *written);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* GYROCAL_GYROCAL_H */

// gyrocal._core: a thin pybind11 layer over the C API. It converts arrays without copying
// when they are float64 with element-aligned strides, releases the GIL around every call that
// touches sample data, and turns status codes into the exception classes of gyrocal._errors.
// The documented, typed Python API lives in the gyrocal package on top of this module.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "gyrocal/gyrocal.h"

namespace py = pybind11;

namespace {

// Raises the gyrocal._errors class that corresponds to status, with message.
[[noreturn]] void raise_status(gyrocal_status status, const std::string &message) {
    static const char *names[] = {
        "GyrocalError",          "InvalidInputError",  "InvalidInputError",
        "GyrocalError",          "TimeError",          "InsufficientDataError",
        "NoDitherError",         "SingularMatrixError", "UnobservableError",
        "CapacityError",         "GyrocalError"};
    if (status == GYROCAL_E_NO_MEMORY) throw std::bad_alloc();
    const int index = (status >= 0 && status <= GYROCAL_E_INTERNAL) ? static_cast<int>(status) : 10;
    py::object cls = py::module_::import("gyrocal._errors").attr(names[index]);
    PyErr_SetString(cls.ptr(), message.c_str());
    throw py::error_already_set();
}

// One handle, one thread at a time (gyrocal.h): the C library has no lock on push, result or
// apply, and the GIL is released around those calls, so two Python threads on one handle would
// race inside the library (a push spinning forever or wrong couplings were seen). Every method
// that touches the handle claims this flag first, with the GIL held; a second thread finding it
// taken gets gyrocal.ConcurrentUseError at once. No lock: nobody waits, nothing serialises
// silently, and a method that raised did nothing to the handle.
class BusyFlag {
public:
    class Claim {
    public:
        Claim(BusyFlag &flag, const char *what) : flag_(flag) {
            if (flag_.busy_.exchange(true, std::memory_order_acquire)) {
                py::object cls = py::module_::import("gyrocal._errors").attr("ConcurrentUseError");
                const std::string message =
                    std::string(what) +
                    ": this object is in use by another thread; one object (estimator, solver, "
                    "compensator's apply side) serves one thread at a time — give each thread "
                    "its own object, or serialise the calls";
                PyErr_SetString(cls.ptr(), message.c_str());
                throw py::error_already_set();
            }
        }
        ~Claim() { flag_.busy_.store(false, std::memory_order_release); }
        Claim(const Claim &) = delete;
        Claim &operator=(const Claim &) = delete;

    private:
        BusyFlag &flag_;
    };

private:
    std::atomic<bool> busy_{false};
};

// Raises gyrocal._errors.TimeError carrying the offending sample's index: since create/reset
// (the estimator keeps the samples before it, so that is gyrocal_estimator_samples() after the
// failed push) and within the chunk just pushed.
[[noreturn]] void raise_time_error(const std::string &message, int64_t sample_index, int64_t chunk_index) {
    py::object cls = py::module_::import("gyrocal._errors").attr("TimeError");
    py::object exc = cls(message, sample_index, chunk_index);
    PyErr_SetObject(cls.ptr(), exc.ptr());
    throw py::error_already_set();
}

// A configuration under the option names Estimator accepts (NaN or 0 "use the derived default"
// values as None), so Python never restates the C defaults. The priors are None when every
// channel's nominal and std are 0 (no prior: the default), else one value per channel each.
py::dict config_dict(const gyrocal_estimator_config &cfg) {
    auto nan_none = [](double v) -> py::object { return std::isnan(v) ? py::object(py::none()) : py::float_(v); };
    py::dict d;
    d["channels"] = cfg.channels;
    d["method"] = cfg.method == GYROCAL_METHOD_PAPER ? "paper" : "ls";
    d["settle_s"] = cfg.settle_s;
    d["dither_start_s"] = nan_none(cfg.dither_start_s);
    d["lpf_order"] = cfg.lpf_order;
    d["lpf_cutoff_hz"] = cfg.lpf_cutoff_hz == 0.0 ? py::object(py::none()) : py::float_(cfg.lpf_cutoff_hz);
    d["lpf_settle_s"] = nan_none(cfg.lpf_settle_s);
    d["harmonics"] = cfg.harmonics;
    d["drift_order"] = cfg.drift_order;
    py::list lines;
    for (int i = 0; i < cfg.n_disturbances; ++i) lines.append(cfg.disturbance_hz[i]);
    d["disturbance_hz"] = py::tuple(lines);
    d["disturbance_sidebands"] = cfg.disturbance_sidebands;
    d["taper_periods"] = cfg.taper_periods;
    d["block_s"] = cfg.block_s;
    d["saturation_rad_s"] = cfg.saturation_rad_s;
    d["amplitude_tol"] = cfg.amplitude_tol;
    d["frequency_tol"] = cfg.frequency_tol;
    d["min_periods"] = cfg.min_periods;
    d["time_tol"] = cfg.time_tol;
    d["kinematic_regressors"] = cfg.kinematic_regressors != 0;
    d["max_lines"] = cfg.max_lines;
    d["line_false_alarm"] = cfg.line_false_alarm;
    d["max_record_s"] = cfg.max_record_s;
    d["gyro_aperture_s"] = cfg.gyro_aperture_s;
    d["gyro_aperture_end_s"] = cfg.gyro_aperture_end_s;
    const int n = cfg.channels >= 1 && cfg.channels <= GYROCAL_MAX_CHANNELS ? cfg.channels : 0;
    bool any_prior = false;
    for (int i = 0; i < n; ++i) any_prior = any_prior || cfg.coupling_prior[i] != 0.0 || cfg.coupling_prior_std[i] != 0.0;
    py::list prior, prior_std;
    for (int i = 0; i < n; ++i) {
        prior.append(cfg.coupling_prior[i]);
        prior_std.append(cfg.coupling_prior_std[i]);
    }
    d["coupling_prior"] = any_prior ? py::object(py::tuple(prior)) : py::object(py::none());
    d["coupling_prior_std"] = any_prior ? py::object(py::tuple(prior_std)) : py::object(py::none());
    return d;
}

// The defaults of gyrocal_estimator_config_init() (without the three values every caller
// gives: sample rate, dither period and amplitude).
py::dict estimator_defaults() {
    gyrocal_estimator_config cfg;
    gyrocal_estimator_config_init(&cfg);
    return config_dict(cfg);
}

void check_create(gyrocal_status status) {
    if (status != GYROCAL_OK) raise_status(status, gyrocal_create_error());
}

using Array = py::array;

// A float64 view of obj: the array itself when it already is float64, else a converted copy.
py::array_t<double> as_float64(const py::handle &obj) {
    return py::array_t<double>::ensure(obj);
}

// Element stride of axis, or 0 when the byte stride is not a whole number of doubles.
ptrdiff_t element_stride(const py::array &a, int axis) {
    const ptrdiff_t bytes = a.strides(axis);
    return bytes % static_cast<ptrdiff_t>(sizeof(double)) == 0 ? bytes / static_cast<ptrdiff_t>(sizeof(double)) : 0;
}

py::array_t<double> vector3(const py::handle &obj, const char *what) {
    auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(obj);
    if (!a || a.ndim() != 1 || a.shape(0) != 3) throw py::value_error(std::string(what) + " must have shape (3,)");
    return a;
}

py::array_t<double> matrix3(const py::handle &obj, const char *what) {
    auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(obj);
    if (!a || a.ndim() != 2 || a.shape(0) != 3 || a.shape(1) != 3)
        throw py::value_error(std::string(what) + " must have shape (3, 3)");
    return a;
}

py::array_t<double> copy_matrix(const double *m) {
    py::array_t<double> out({3, 3});
    std::copy(m, m + 9, out.mutable_data());
    return out;
}

py::array_t<double> copy_vector(const double *v, int n) {
    py::array_t<double> out(n);
    std::copy(v, v + n, out.mutable_data());
    return out;
}

// ----------------------------------------------------------------------------- estimator

// A per-channel prior option (coupling_prior, coupling_prior_std): None or a sequence of
// numbers; anything else is an InvalidInputError naming the key. The values themselves (finite,
// std >= 0) are the C library's to check: its message names the key and the channel.
std::vector<double> prior_values(const py::handle &v, const std::string &key) {
    if (v.is_none()) return {};
    try {
        return v.cast<std::vector<double>>();
    } catch (const py::cast_error &) {
        raise_status(GYROCAL_E_INVALID_ARG, key + " must be a sequence of numbers, one per channel");
    }
}

// Copies values into out (GYROCAL_MAX_CHANNELS doubles, left at 0 when values is empty): one
// value per channel of cfg or none, so that a prior meant for three gyros is not silently cut.
void set_prior(const gyrocal_estimator_config &cfg, const std::vector<double> &values, const char *key,
               double *out) {
    // A bad channel count is the C library's to report (its message names channels).
    if (values.empty() || cfg.channels < 1 || cfg.channels > GYROCAL_MAX_CHANNELS) return;
    if (static_cast<int>(values.size()) != cfg.channels)
        raise_status(GYROCAL_E_INVALID_ARG, std::string(key) + " has " + std::to_string(values.size()) +
                                                " values, expected one per channel (" +
                                                std::to_string(cfg.channels) + ") or none");
    std::copy(values.begin(), values.end(), out);
}

class Estimator {
public:
    explicit Estimator(const py::dict &options) {
        gyrocal_estimator_config cfg;
        gyrocal_estimator_config_init(&cfg);
        std::vector<double> prior, prior_std;  // empty: no prior (the defaults, all 0)
        for (auto item : options) {
            const std::string key = py::str(item.first);
            py::handle v = item.second;
            if (key == "sample_rate_hz") cfg.sample_rate_hz = v.cast<double>();
            else if (key == "channels") cfg.channels = v.cast<int>();
            else if (key == "dither_amplitude_rad") cfg.dither_amplitude_rad = v.cast<double>();
            else if (key == "dither_period_s") cfg.dither_period_s = v.cast<double>();
            else if (key == "method") {
                const std::string m = py::str(v);
                if (m == "ls") cfg.method = GYROCAL_METHOD_LS;
                else if (m == "paper") cfg.method = GYROCAL_METHOD_PAPER;
                else raise_status(GYROCAL_E_INVALID_ARG, "method must be 'ls' or 'paper', got '" + m + "'");
            } else if (key == "settle_s") cfg.settle_s = v.cast<double>();
            else if (key == "dither_start_s") cfg.dither_start_s = v.is_none() ? NAN : v.cast<double>();
            else if (key == "lpf_order") cfg.lpf_order = v.cast<int>();
            else if (key == "lpf_cutoff_hz") cfg.lpf_cutoff_hz = v.is_none() ? 0.0 : v.cast<double>();
            else if (key == "lpf_settle_s") cfg.lpf_settle_s = v.is_none() ? NAN : v.cast<double>();
            else if (key == "harmonics") cfg.harmonics = v.cast<int>();
            else if (key == "drift_order") cfg.drift_order = v.cast<int>();
            else if (key == "disturbance_hz") {
                auto list = v.cast<std::vector<double>>();
                if (list.size() > GYROCAL_MAX_DISTURBANCES)
                    raise_status(GYROCAL_E_INVALID_ARG, "disturbance_hz: at most " +
                                                            std::to_string(GYROCAL_MAX_DISTURBANCES) + " lines");
                cfg.n_disturbances = static_cast<int>(list.size());
                for (size_t i = 0; i < list.size(); ++i) cfg.disturbance_hz[i] = list[i];
            } else if (key == "disturbance_sidebands") cfg.disturbance_sidebands = v.cast<int>();
            else if (key == "taper_periods") cfg.taper_periods = v.cast<int>();
            else if (key == "block_s") cfg.block_s = v.cast<double>();
            else if (key == "saturation_rad_s") cfg.saturation_rad_s = v.cast<double>();
            else if (key == "amplitude_tol") cfg.amplitude_tol = v.cast<double>();
            else if (key == "frequency_tol") cfg.frequency_tol = v.cast<double>();
            else if (key == "min_periods") cfg.min_periods = v.cast<int>();
            else if (key == "time_tol") cfg.time_tol = v.cast<double>();
            else if (key == "kinematic_regressors") cfg.kinematic_regressors = v.cast<bool>() ? 1 : 0;
            else if (key == "max_lines") cfg.max_lines = v.cast<int>();
            else if (key == "line_false_alarm") cfg.line_false_alarm = v.cast<double>();
            else if (key == "max_record_s") cfg.max_record_s = v.cast<double>();
            else if (key == "gyro_aperture_s") cfg.gyro_aperture_s = v.cast<double>();
            else if (key == "gyro_aperture_end_s") cfg.gyro_aperture_end_s = v.cast<double>();
            else if (key == "coupling_prior") prior = prior_values(v, key);
            else if (key == "coupling_prior_std") prior_std = prior_values(v, key);
            else raise_status(GYROCAL_E_INVALID_ARG, "unknown estimator option '" + key + "'");
        }
        // After the loop: their length is checked against channels whatever the keys' order.
        set_prior(cfg, prior, "coupling_prior", cfg.coupling_prior);
        set_prior(cfg, prior_std, "coupling_prior_std", cfg.coupling_prior_std);
        channels_ = cfg.channels;
        check_create(gyrocal_estimator_create(&cfg, &handle_));
    }
    // From a saved state (Estimator.state()): gyrocal_estimator_state_load, GIL released (it
    // allocates the estimator and checks the whole blob). A bad blob: InvalidInputError.
    static std::unique_ptr<Estimator> from_state(const py::bytes &state) {
        std::unique_ptr<Estimator> out(new Estimator());
        const std::string_view view = state;  // the bytes object stays alive for the call
        gyrocal_status st;
        {
            py::gil_scoped_release release;
            st = gyrocal_estimator_state_load(view.data(), view.size(), &out->handle_);
        }
        check_create(st);
        gyrocal_estimator_config cfg;
        gyrocal_estimator_get_config(out->handle_, &cfg);
        out->channels_ = cfg.channels;
        return out;
    }
    ~Estimator() { gyrocal_estimator_destroy(handle_); }
    Estimator(const Estimator &) = delete;
    Estimator &operator=(const Estimator &) = delete;

    void push(const py::handle &t_obj, const py::handle &dither_obj, const py::handle &gyro_obj) {
        auto t = as_float64(t_obj);
        auto dither = as_float64(dither_obj);
        auto gyro = as_float64(gyro_obj);
        if (!t || !dither || !gyro) raise_status(GYROCAL_E_INVALID_ARG, "t, dither and gyro must be numeric arrays");
        if (t.ndim() != 1 || dither.ndim() != 1)
            raise_status(GYROCAL_E_INVALID_ARG, "t and dither must be 1-D arrays");
        const ptrdiff_t n = t.shape(0);
        if (dither.shape(0) != n)
            raise_status(GYROCAL_E_INVALID_ARG, "dither has " + std::to_string(dither.shape(0)) +
                                                    " samples but t has " + std::to_string(n));
        ptrdiff_t row_stride, channel_stride = 1;
        if (gyro.ndim() == 1 && channels_ == 1) {
            row_stride = element_stride(gyro, 0);
        } else if (gyro.ndim() == 2 && gyro.shape(1) == channels_) {
            row_stride = element_stride(gyro, 0);
            channel_stride = element_stride(gyro, 1);
        } else {
            raise_status(GYROCAL_E_INVALID_ARG, "gyro must have shape (n, " + std::to_string(channels_) + ")");
        }
        if (gyro.shape(0) != n)
            raise_status(GYROCAL_E_INVALID_ARG, "gyro has " + std::to_string(gyro.shape(0)) +
                                                    " samples but t has " + std::to_string(n));
        ptrdiff_t ts = element_stride(t, 0), ds = element_stride(dither, 0);
        // Zero strides (broadcast views) or misaligned strides: fall back to a compact copy.
        if (n > 1 && (ts == 0 || ds == 0 || row_stride == 0 || (channels_ > 1 && channel_stride == 0))) {
            t = py::array_t<double, py::array::c_style>::ensure(py::module_::import("numpy").attr("ascontiguousarray")(t));
            dither = py::array_t<double, py::array::c_style>::ensure(py::module_::import("numpy").attr("ascontiguousarray")(dither));
            gyro = py::array_t<double, py::array::c_style>::ensure(py::module_::import("numpy").attr("ascontiguousarray")(gyro));
            ts = ds = 1;
            row_stride = channels_;
            channel_stride = 1;
        }
        if (n == 0) return;
        BusyFlag::Claim claim(busy_, "DitherEstimator.push");
        const int64_t before = gyrocal_estimator_samples(handle_);
        gyrocal_status st;
        {
            py::gil_scoped_release release;
            st = gyrocal_estimator_push(handle_, static_cast<size_t>(n), t.data(), ts, dither.data(), ds,
                                        gyro.data(), row_stride, channel_stride);
        }
        if (st == GYROCAL_E_TIME) {
            const int64_t bad = gyrocal_estimator_samples(handle_);
            raise_time_error(gyrocal_estimator_last_error(handle_), bad, bad - before);
        }
        if (st != GYROCAL_OK) raise_status(st, gyrocal_estimator_last_error(handle_));
    }

    // (status, message, fields): the Python layer decides what to raise.
    py::tuple result() {
        BusyFlag::Claim claim(busy_, "DitherEstimator.result");
        gyrocal_dither_result r;
        gyrocal_status st;
        {
            py::gil_scoped_release release;
            st = gyrocal_estimator_result(handle_, &r);
        }
        if (st != GYROCAL_OK && st != GYROCAL_E_INSUFFICIENT_DATA && st != GYROCAL_E_NO_DITHER)
            raise_status(st, gyrocal_estimator_last_error(handle_));
        py::dict d;
        const int c = r.channels;
        d["coupling"] = copy_vector(r.coupling, c);
        d["quadrature"] = copy_vector(r.quadrature, c);
        d["coupling_std"] = copy_vector(r.coupling_std, c);
        d["quadrature_std"] = copy_vector(r.quadrature_std, c);
        d["noise_rad_s"] = copy_vector(r.noise_rad_s, c);
        d["bias_rad_s"] = copy_vector(r.bias_rad_s, c);
        d["periods"] = r.periods;
        d["samples_used"] = r.samples_used;
        d["dither_amplitude_rad"] = r.dither_amplitude_rad;
        d["dither_frequency_hz"] = r.dither_frequency_hz;
        d["dither_phase_rad"] = r.dither_phase_rad;
        d["flags"] = r.flags;
        d["n_nonfinite"] = r.n_nonfinite;
        d["n_saturated"] = r.n_saturated;
        d["n_spikes"] = r.n_spikes;
        py::list lines;
        for (int i = 0; i < c; ++i) {
            py::list one;
            for (int l = 0; l < r.n_lines[i]; ++l) one.append(r.lines_hz[i][l]);
            lines.append(one);
        }
        d["lines_hz"] = lines;
        const std::string message = st == GYROCAL_OK ? "" : gyrocal_estimator_last_error(handle_);
        return py::make_tuple(static_cast<int>(st), message, d);
    }

    // The handle's configuration (gyrocal_estimator_get_config: derived defaults resolved)
    // under the option names: Estimator(config()) configures the same estimator again.
    py::dict config() {
        BusyFlag::Claim claim(busy_, "DitherEstimator.config");
        gyrocal_estimator_config cfg;
        const gyrocal_status st = gyrocal_estimator_get_config(handle_, &cfg);
        if (st != GYROCAL_OK) raise_status(st, gyrocal_estimator_last_error(handle_));
        py::dict d = config_dict(cfg);
        d["sample_rate_hz"] = cfg.sample_rate_hz;
        d["dither_period_s"] = cfg.dither_period_s;
        d["dither_amplitude_rad"] = cfg.dither_amplitude_rad;
        return d;
    }

    // The whole state as bytes (gyrocal_estimator_state_save), GIL released while it is written.
    py::bytes state() {
        BusyFlag::Claim claim(busy_, "DitherEstimator.state");
        const size_t size = gyrocal_estimator_state_size(handle_);
        // Written in place into a new bytes object (no one else can see it yet).
        PyObject *raw = PyBytes_FromStringAndSize(nullptr, static_cast<Py_ssize_t>(size));
        if (!raw) throw py::error_already_set();
        auto out = py::reinterpret_steal<py::bytes>(raw);
        char *buf = PyBytes_AS_STRING(raw);
        gyrocal_status st;
        {
            py::gil_scoped_release release;
            st = gyrocal_estimator_state_save(handle_, buf, size);
        }
        if (st != GYROCAL_OK) raise_status(st, gyrocal_estimator_last_error(handle_));
        return out;
    }

    void reset() {
        BusyFlag::Claim claim(busy_, "DitherEstimator.reset");
        gyrocal_estimator_reset(handle_);
    }
    int64_t samples() {
        BusyFlag::Claim claim(busy_, "DitherEstimator.samples");
        return gyrocal_estimator_samples(handle_);
    }

private:
    Estimator() = default;  // from_state() only
    gyrocal_estimator *handle_ = nullptr;
    int channels_ = 3;
    BusyFlag busy_;
};

// ----------------------------------------------------------------------------- solver

class Solver {
public:
    Solver() { check_create(gyrocal_solver_create(&handle_)); }
    ~Solver() { gyrocal_solver_destroy(handle_); }
    Solver(const Solver &) = delete;
    Solver &operator=(const Solver &) = delete;

    void add(const py::handle &axis, double psi_rad, const py::handle &coupling, const py::handle &std) {
        auto a = vector3(axis, "dither_axis");
        auto c = vector3(coupling, "coupling");
        auto s = vector3(std, "coupling_std");
        BusyFlag::Claim claim(busy_, "Solver.add");
        const gyrocal_status st = gyrocal_solver_add(handle_, a.data(), psi_rad, c.data(), s.data());
        if (st != GYROCAL_OK) raise_status(st, gyrocal_solver_last_error(handle_));
    }

    py::dict solve() {
        BusyFlag::Claim claim(busy_, "Solver.solve");
        gyrocal_calibration cal;
        gyrocal_status st;
        {
            // The solve is the solver's only long call (a few microseconds to a millisecond).
            py::gil_scoped_release release;
            st = gyrocal_solver_solve(handle_, &cal);
        }
        if (st != GYROCAL_OK) raise_status(st, gyrocal_solver_last_error(handle_));
        py::dict d;
        d["M"] = copy_matrix(cal.forward_model_M);
        d["C"] = copy_matrix(cal.correction_C);
        d["misalignment_rad"] = copy_vector(cal.misalignment_rad, 6);
        d["misalignment_std_rad"] = copy_vector(cal.misalignment_std_rad, 6);
        d["scale_factor"] = copy_vector(cal.scale_factor, 3);
        d["scale_factor_std"] = copy_vector(cal.scale_factor_std, 3);
        py::array_t<double> cov({3, 3, 3});
        std::copy(&cal.row_covariance[0][0], &cal.row_covariance[0][0] + 27, cov.mutable_data());
        d["row_covariance"] = cov;
        d["observable"] = cal.observable;
        d["n_experiments"] = cal.n_experiments;
        d["n_observations"] = cal.n_observations;
        d["chi2"] = cal.chi2;
        d["dof"] = cal.dof;
        const size_t n = gyrocal_solver_experiments(handle_);
        py::array_t<double> residuals({static_cast<py::ssize_t>(n), static_cast<py::ssize_t>(3)});
        for (size_t i = 0; i < n; ++i) gyrocal_solver_residual(handle_, i, residuals.mutable_data(static_cast<py::ssize_t>(i), 0));
        d["residuals"] = residuals;
        return d;
    }

    void reset() {
        BusyFlag::Claim claim(busy_, "Solver.reset");
        gyrocal_solver_reset(handle_);
    }
    size_t experiments() {
        BusyFlag::Claim claim(busy_, "Solver.experiments");
        return gyrocal_solver_experiments(handle_);
    }

private:
    gyrocal_solver *handle_ = nullptr;
    BusyFlag busy_;
};

// ----------------------------------------------------------------------------- compensator

class Compensator {
public:
    static Compensator *from_correction(const py::handle &c, const py::handle &bias) {
        auto m = matrix3(c, "correction");
        py::array_t<double> b;
        if (!bias.is_none()) b = vector3(bias, "bias");
        auto *self = new Compensator();
        const gyrocal_status st = gyrocal_compensator_create_from_correction(m.data(), bias.is_none() ? nullptr : b.data(), &self->handle_);
        if (st != GYROCAL_OK) {
            delete self;
            check_create(st);
        }
        return self;
    }
    static Compensator *from_model(const py::handle &model, const py::handle &bias) {
        auto m = matrix3(model, "model");
        py::array_t<double> b;
        if (!bias.is_none()) b = vector3(bias, "bias");
        auto *self = new Compensator();
        const gyrocal_status st = gyrocal_compensator_create_from_model(m.data(), bias.is_none() ? nullptr : b.data(), &self->handle_);
        if (st != GYROCAL_OK) {
            delete self;
            check_create(st);
        }
        return self;
    }
    ~Compensator() { gyrocal_compensator_destroy(handle_); }
    Compensator(const Compensator &) = delete;
    Compensator &operator=(const Compensator &) = delete;

    void update(const py::handle &matrix, const py::handle &bias, bool is_model) {
        auto m = matrix3(matrix, is_model ? "model" : "correction");
        py::array_t<double> b;
        if (!bias.is_none()) b = vector3(bias, "bias");
        const double *bp = bias.is_none() ? nullptr : b.data();
        gyrocal_status st;
        {
            py::gil_scoped_release release;
            st = is_model ? gyrocal_compensator_update_model(handle_, m.data(), bp)
                          : gyrocal_compensator_update_correction(handle_, m.data(), bp);
        }
        if (st != GYROCAL_OK) raise_status(st, gyrocal_compensator_last_error(handle_));
    }

    // kind: 0 rate, 1 increment, 2 drift equivalent.
    py::array apply(const py::handle &x_obj, const py::handle &out_obj, int kind, double dt_s) {
        auto x = as_float64(x_obj);
        if (!x || x.ndim() != 2 || x.shape(1) != 3)
            raise_status(GYROCAL_E_INVALID_ARG, "input must have shape (n, 3)");
        if (x.shape(0) > 1 && (element_stride(x, 1) != 1 || element_stride(x, 0) == 0 ||
                               std::abs(element_stride(x, 0)) < 3))
            x = py::array_t<double, py::array::c_style>::ensure(py::module_::import("numpy").attr("ascontiguousarray")(x));
        else if (x.shape(0) == 1 && element_stride(x, 1) != 1)
            x = py::array_t<double, py::array::c_style>::ensure(py::module_::import("numpy").attr("ascontiguousarray")(x));
        const ptrdiff_t n = x.shape(0);
        py::array_t<double> out;
        if (out_obj.is_none()) {
            out = py::array_t<double>({n, static_cast<ptrdiff_t>(3)});
        } else {
            if (!py::isinstance<py::array_t<double>>(out_obj))
                raise_status(GYROCAL_E_INVALID_ARG, "out must be a float64 array of shape (n, 3)");
            out = py::reinterpret_borrow<py::array_t<double>>(out_obj);
            if (out.ndim() != 2 || out.shape(0) != n || out.shape(1) != 3 || !out.writeable() ||
                (n > 0 && (element_stride(out, 1) != 1 || std::abs(element_stride(out, 0)) < 3)))
                raise_status(GYROCAL_E_INVALID_ARG,
                             "out must be a writable float64 array of shape (" + std::to_string(n) +
                                 ", 3) with contiguous rows");
        }
        if (n == 0) return out;
        const ptrdiff_t xs = n > 1 ? element_stride(x, 0) : 3, os = n > 1 ? element_stride(out, 0) : 3;
        const double *xp = x.data();
        double *op = out.mutable_data();
        // The applying side is single-threaded (update and get may run on any thread).
        BusyFlag::Claim claim(apply_busy_, "Compensator.apply");
        gyrocal_status st;
        {
            py::gil_scoped_release release;
            if (kind == 0) st = gyrocal_compensator_apply_rate(handle_, static_cast<size_t>(n), xp, xs, op, os);
            else if (kind == 1) st = gyrocal_compensator_apply_increment(handle_, static_cast<size_t>(n), xp, xs, op, os, dt_s);
            else st = gyrocal_compensator_drift_equivalent(handle_, static_cast<size_t>(n), xp, xs, op, os);
        }
        if (st != GYROCAL_OK) raise_status(st, gyrocal_compensator_last_error(handle_));
        return out;
    }

    py::tuple get() {
        double c[9], m[9], b[3];
        const gyrocal_status st = gyrocal_compensator_get(handle_, c, m, b);
        if (st != GYROCAL_OK) raise_status(st, gyrocal_compensator_last_error(handle_));
        return py::make_tuple(copy_matrix(c), copy_matrix(m), copy_vector(b, 3));
    }

private:
    Compensator() = default;
    gyrocal_compensator *handle_ = nullptr;
    BusyFlag apply_busy_;
};

// ----------------------------------------------------------------------------- calibration image

// gyrocal.files.calibration_image.CalibrationImageError with the C message; kind by status.
[[noreturn]] void raise_image_error(gyrocal_status status) {
    const char *kind = "field";
    switch (status) {
    case GYROCAL_E_IMAGE_SIZE: kind = "size"; break;
    case GYROCAL_E_IMAGE_MAGIC: kind = "magic"; break;
    case GYROCAL_E_IMAGE_BYTE_ORDER: kind = "byte_order"; break;
    case GYROCAL_E_IMAGE_VERSION: kind = "version"; break;
    case GYROCAL_E_IMAGE_CRC: kind = "crc"; break;
    case GYROCAL_E_IMAGE_MATRIX: kind = "matrix"; break;
    case GYROCAL_E_IMAGE_NOT_INVERSE: kind = "not_inverse"; break;
    case GYROCAL_E_IMAGE_FIELD: kind = "field"; break;
    default: raise_status(status, gyrocal_create_error());
    }
    py::object cls = py::module_::import("gyrocal.files.calibration_image").attr("CalibrationImageError");
    py::object err = cls("<buffer>", kind, std::string(gyrocal_create_error()));
    PyErr_SetObject(cls.ptr(), err.ptr());
    throw py::error_already_set();
}

void fill(const py::dict &d, const char *key, double *out, py::ssize_t n) {
    auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(d[key]);
    if (!a || a.size() != n) throw py::value_error(std::string(key) + " has the wrong size");
    std::copy(a.data(), a.data() + n, out);
}

// dict (keys of gyrocal.files.calibration_image.CalibrationImage) -> the C writer's bytes.
py::bytes image_write(const py::dict &d) {
    gyrocal_calibration cal;
    std::memset(&cal, 0, sizeof cal);
    cal.struct_size = sizeof cal;
    fill(d, "M", cal.forward_model_M, 9);
    fill(d, "C", cal.correction_C, 9);
    fill(d, "bias_rad_s", cal.bias_rad_s, 3);
    fill(d, "misalignment_rad", cal.misalignment_rad, 6);
    fill(d, "misalignment_std_rad", cal.misalignment_std_rad, 6);
    fill(d, "scale_factor", cal.scale_factor, 3);
    fill(d, "scale_factor_std", cal.scale_factor_std, 3);
    cal.observable = d["observable"].cast<uint32_t>();
    cal.created_unix_us = d["created_unix_us"].cast<int64_t>();
    const std::string source = d["source"].cast<std::string>();
    if (source.size() >= sizeof cal.source || source.find('\0') != std::string::npos) {
        raise_image_error(GYROCAL_E_IMAGE_FIELD);
    }
    std::memcpy(cal.source, source.data(), source.size());
    char buf[GYROCAL_CALIBRATION_IMAGE_SIZE];
    size_t written = 0;
    const gyrocal_status st = gyrocal_calibration_image_write(&cal, buf, sizeof buf, &written);
    if (st != GYROCAL_OK) raise_image_error(st);
    return py::bytes(buf, written);
}

// bytes -> dict of what the C reader decoded.
py::dict image_read(const py::bytes &data) {
    const std::string raw = data;
    gyrocal_calibration cal;
    const gyrocal_status st = gyrocal_calibration_image_read(raw.data(), raw.size(), &cal);
    if (st != GYROCAL_OK) raise_image_error(st);
    py::dict d;
    d["M"] = copy_matrix(cal.forward_model_M);
    d["C"] = copy_matrix(cal.correction_C);
    d["bias_rad_s"] = copy_vector(cal.bias_rad_s, 3);
    d["misalignment_rad"] = copy_vector(cal.misalignment_rad, 6);
    d["misalignment_std_rad"] = copy_vector(cal.misalignment_std_rad, 6);
    d["scale_factor"] = copy_vector(cal.scale_factor, 3);
    d["scale_factor_std"] = copy_vector(cal.scale_factor_std, 3);
    d["observable"] = cal.observable;
    d["created_unix_us"] = cal.created_unix_us;
    d["source"] = py::bytes(cal.source, std::strlen(cal.source));
    return d;
}

}  // namespace

PYBIND11_MODULE(_core, m) {
    m.doc() = "Low-level bindings of libgyrocal; use the gyrocal package instead.";
    m.attr("VERSION_NUMBER") = gyrocal_version_number();
    m.def("version", &gyrocal_version_string);

    // The header's constants, exported so that Python copies none of them.
    py::dict status;
    for (int code = GYROCAL_OK; code <= GYROCAL_E_IMAGE_FIELD; ++code) {
        static const char *names[] = {"OK", "E_NULL", "E_INVALID_ARG", "E_NO_MEMORY", "E_TIME",
                                      "E_INSUFFICIENT_DATA", "E_NO_DITHER", "E_SINGULAR",
                                      "E_UNOBSERVABLE", "E_CAPACITY", "E_INTERNAL",
                                      "E_IMAGE_SIZE", "E_IMAGE_MAGIC", "E_IMAGE_BYTE_ORDER",
                                      "E_IMAGE_VERSION", "E_IMAGE_CRC", "E_IMAGE_MATRIX",
                                      "E_IMAGE_NOT_INVERSE", "E_IMAGE_FIELD"};
        static_assert(sizeof names / sizeof names[0] == GYROCAL_E_IMAGE_FIELD + 1, "one name per status");
        status[names[code]] = code;
        m.attr(names[code]) = code;
    }
    m.attr("STATUS") = status;
    m.def("strerror", [](int code) { return std::string(gyrocal_strerror(static_cast<gyrocal_status>(code))); });
    py::dict flags;  // in bit order
    flags["NOT_SETTLED"] = GYROCAL_FLAG_NOT_SETTLED;
    flags["FEW_PERIODS"] = GYROCAL_FLAG_FEW_PERIODS;
    flags["AMPLITUDE_OFF"] = GYROCAL_FLAG_AMPLITUDE_OFF;
    flags["FREQUENCY_OFF"] = GYROCAL_FLAG_FREQUENCY_OFF;
    flags["NONFINITE"] = GYROCAL_FLAG_NONFINITE;
    flags["SATURATED"] = GYROCAL_FLAG_SATURATED;
    flags["NO_DITHER"] = GYROCAL_FLAG_NO_DITHER;
    flags["SEA_OFF"] = GYROCAL_FLAG_SEA_OFF;
    flags["SPIKES"] = GYROCAL_FLAG_SPIKES;
    m.attr("FLAGS") = flags;
    py::dict methods;
    methods["ls"] = static_cast<int>(GYROCAL_METHOD_LS);
    methods["paper"] = static_cast<int>(GYROCAL_METHOD_PAPER);
    m.attr("METHODS") = methods;
    m.attr("MAX_CHANNELS") = GYROCAL_MAX_CHANNELS;
    m.attr("MAX_DISTURBANCES") = GYROCAL_MAX_DISTURBANCES;
    m.attr("MAX_FOUND_LINES") = GYROCAL_MAX_FOUND_LINES;
    m.attr("BUTTER_MAX_ORDER") = GYROCAL_BUTTER_MAX_ORDER;
    m.def("estimator_defaults", &estimator_defaults,
          "gyrocal_estimator_config_init()'s defaults under Estimator's option names.");
    m.def(
        "butter_sos",
        [](int order, double cutoff_hz, double sample_rate_hz) {
            py::array_t<double> sos({static_cast<ptrdiff_t>(GYROCAL_BUTTER_MAX_ORDER / 2), static_cast<ptrdiff_t>(6)});
            size_t n = 0;
            const gyrocal_status st = gyrocal_butter_sos(order, cutoff_hz, sample_rate_hz, sos.mutable_data(),
                                                         GYROCAL_BUTTER_MAX_ORDER / 2, &n);
            if (st != GYROCAL_OK) raise_status(st, gyrocal_create_error());
            return py::array_t<double>(py::module_::import("numpy").attr("array")(sos[py::slice(0, static_cast<py::ssize_t>(n), 1)]));
        },
        py::arg("order"), py::arg("cutoff_hz"), py::arg("sample_rate_hz"));
    m.def("calibration_image_write", &image_write, py::arg("fields"));
    m.def("calibration_image_read", &image_read, py::arg("data"));
    m.attr("CALIBRATION_IMAGE_SIZE") = GYROCAL_CALIBRATION_IMAGE_SIZE;
    m.def("plan_paper", []() {
        gyrocal_experiment_def plan[8];
        const size_t n = gyrocal_plan_paper(plan, 8);
        py::list out;
        for (size_t i = 0; i < n && i < 8; ++i)
            out.append(py::make_tuple(plan[i].name, copy_vector(plan[i].dither_axis_g, 3), plan[i].psi_rad));
        return out;
    });

    py::class_<Estimator>(m, "Estimator")
        .def(py::init<const py::dict &>())
        .def("push", &Estimator::push)
        .def("result", &Estimator::result)
        .def("reset", &Estimator::reset)
        .def("state", &Estimator::state)
        .def("config", &Estimator::config)
        .def_static("from_state", &Estimator::from_state, py::arg("state"))
        .def_property_readonly("samples", &Estimator::samples);

    py::class_<Solver>(m, "Solver")
        .def(py::init<>())
        .def("add", &Solver::add)
        .def("solve", &Solver::solve)
        .def("reset", &Solver::reset)
        .def_property_readonly("experiments", &Solver::experiments);

    py::class_<Compensator>(m, "Compensator")
        .def_static("from_correction", &Compensator::from_correction, py::return_value_policy::take_ownership)
        .def_static("from_model", &Compensator::from_model, py::return_value_policy::take_ownership)
        .def("update", &Compensator::update)
        .def("apply", &Compensator::apply)
        .def("get", &Compensator::get);
}

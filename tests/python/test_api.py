"""Python API conventions (issue 11): Calibration.from_solution, DataFrame in -> DataFrame out,
__repr__ of the handle classes, the error classes' bases."""
from __future__ import annotations

import math

import numpy as np
import pytest

import gyrocal
from gyrocal import Calibration, Compensator, DitherEstimator, Solver, plan_paper
from gyrocal.cli import main
from gyrocal.files import read_log, write_log

ARCSEC = math.pi / 648000.0
# A true model: six misalignments (arcsec) and three scale-factor errors (ppm).
TRUE_ARCSEC = {"xy": 62.0, "xz": -35.0, "yx": 18.0, "yz": 44.0, "zx": -27.0, "zy": 9.0}
TRUE_PPM = {"x": 120.0, "y": -80.0, "z": 45.0}


def true_model() -> np.ndarray:
    """M[i, :] = (1 + k_i) u_i with u_i the unit IA of gyro i (SPEC §2), built independently
    of the library from the angles m_ij = u_i . e_j."""
    M = np.eye(3)
    names = "xyz"
    for i, a in enumerate(names):
        u = np.zeros(3)
        for j, b in enumerate(names):
            if i != j:
                u[j] = TRUE_ARCSEC[a + b] * ARCSEC
        u[i] = math.sqrt(1.0 - u @ u)
        M[i] = (1.0 + TRUE_PPM[a] * 1e-6) * u
    return M


def rz(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def solution():
    """Exact couplings of the paper's plan plus a 180 deg position (so the scale factors are
    observable too): c_i = M[i, :] . d with d = Rz(psi)^T a (SPEC §2)."""
    M = true_model()
    s = Solver()
    plan = plan_paper() + [{"name": "east180", "dither_axis": "x", "psi_rad": -math.pi / 2},
                           {"name": "az90", "dither_axis": "z", "psi_rad": math.pi / 2}]
    for e in plan:
        d = rz(e["psi_rad"]).T @ gyrocal.solver.gimbal_axis(e["dither_axis"])
        s.add(e["dither_axis"], e["psi_rad"], M @ d, np.full(3, 1e-7))
    return s.solve()


def test_from_solution_carries_the_solved_model(solution):
    cal = Calibration.from_solution(solution)
    np.testing.assert_array_equal(cal.M, solution.M)
    np.testing.assert_array_equal(cal.C, solution.C)
    for k, v in TRUE_ARCSEC.items():
        # exact couplings: the solved angles are the truth to round-off
        assert cal.misalignment_arcsec[k] == pytest.approx(v, abs=1e-6)
        if cal.observable[k]:
            assert cal.misalignment_sigma_arcsec[k] > 0
    for a, v in TRUE_PPM.items():
        if cal.observable[f"scale_{a}"]:
            assert cal.scale_factor_ppm[a] == pytest.approx(v, abs=1e-3)
        else:
            assert cal.scale_factor_ppm[a] is None
    assert cal.method == "ls" and cal.experiments == [] and cal.bias_rad_s is None
    assert cal.provenance["library_version"] == gyrocal.__version__
    assert cal.provenance["source"] == {"kind": "solution"}
    assert cal.solver["dof"] == solution.dof


def test_from_solution_solver_extras_are_merged_and_reported(tmp_path):
    """calibrate() builds through from_solution and adds solver["unmeasured"]: the extras join
    the diagnostics taken from the solution, survive save/load, and the report tells the
    parameters lost to the data from the ones the plan cannot observe."""
    M = true_model()
    s = Solver()
    for e in plan_paper()[:2]:     # east and north only: m_xz, m_yz and k_z are not observable
        d = rz(e["psi_rad"]).T @ gyrocal.solver.gimbal_axis(e["dither_axis"])
        s.add(e["dither_axis"], e["psi_rad"], M @ d, np.full(3, 1e-7))
    sol = s.solve()
    assert sorted(k for k, v in sol.observable.items() if not v) == ["scale_z", "xz", "yz"]
    lost = {"k_z": "observable with this plan but not measured: test"}
    cal = Calibration.from_solution(sol, solver={"unmeasured": lost})
    assert cal.solver["dof"] == sol.dof and cal.solver["chi2"] == sol.chi2
    assert cal.solver["unmeasured"] == lost
    back = Calibration.load(cal.save(tmp_path / "cal.json"))
    assert back.solver["unmeasured"] == lost
    report = back.report()
    assert "k_z observable with this plan but not measured: test" in report.splitlines()
    assert "not observable with this plan: m_xz, m_yz" in report.splitlines()


def test_from_solution_round_trips_through_save_load_and_compensates(solution, tmp_path):
    bias = np.array([1e-5, -2e-5, 3e-6])
    cal = Calibration.from_solution(solution, method="paper", bias_rad_s=bias,
                                    provenance={"unit": "SN-42"})
    back = Calibration.load(cal.save(tmp_path / "cal.json"))
    assert back.to_json() == cal.to_json()
    assert back.provenance["unit"] == "SN-42" and back.method == "paper"
    np.testing.assert_array_equal(back.bias_rad_s, bias)
    # the compensator undoes the true model: C (M w + b - b) = w
    rng = np.random.default_rng(1)
    w = rng.normal(scale=0.01, size=(1000, 3))
    meas = w @ true_model().T + bias
    np.testing.assert_allclose(Compensator(back).apply(meas), w, rtol=0, atol=1e-13)
    np.testing.assert_allclose(back.compensator().apply(meas), w, rtol=0, atol=1e-13)


def test_from_solution_file_is_used_by_gyrocal_apply(solution, tmp_path, capsys):
    cal_path = Calibration.from_solution(solution).save(tmp_path / "cal.json")
    t = np.arange(200) * 0.01
    w = np.column_stack([np.sin(t), np.cos(3 * t), 0.1 * t]) * 1e-3
    write_log(tmp_path / "in.csv", {"t": t, "dither": np.zeros_like(t), "gyro": w @ true_model().T})
    code = main(["apply", "--cal", str(cal_path), str(tmp_path / "in.csv"), "-o",
                 str(tmp_path / "out.csv")])
    assert code == 0, capsys.readouterr().err
    np.testing.assert_allclose(read_log(tmp_path / "out.csv").gyro, w, rtol=0, atol=1e-15)


def test_from_solution_rejects_bad_arguments(solution):
    with pytest.raises(gyrocal.InvalidInputError, match="method"):
        Calibration.from_solution(solution, method="kalman")
    with pytest.raises(gyrocal.InvalidInputError, match="shape"):
        Calibration.from_solution(solution, bias_rad_s=[1.0, 2.0])


# ------------------------------------------------------------------------------ pandas

def test_dataframe_in_gives_dataframe_out_with_index_and_columns():
    pd = pytest.importorskip("pandas")
    M = true_model()
    comp = Compensator.from_model(M, [1e-4, 0.0, -1e-4])
    rng = np.random.default_rng(2)
    x = rng.normal(size=(50, 3))
    idx = pd.date_range("2026-01-01", periods=50, freq="10ms", name="time")
    df = pd.DataFrame(x, index=idx, columns=["gx", "gy", "gz"])
    expect = comp.apply(x)
    for got, want in ((comp.apply(df), expect),
                      (comp.apply_increment(df, 0.01), comp.apply_increment(x, 0.01)),
                      (comp.drift_equivalent(df), comp.drift_equivalent(x))):
        assert isinstance(got, pd.DataFrame)
        assert got.index.equals(df.index) and list(got.columns) == ["gx", "gy", "gz"]
        np.testing.assert_array_equal(got.to_numpy(), want)
    # an integer DataFrame is converted, a wrong number of columns is an InvalidInputError
    ints = pd.DataFrame(np.arange(9).reshape(3, 3), columns=list("abc"))
    np.testing.assert_array_equal(comp.apply(ints).to_numpy(), comp.apply(np.arange(9.0).reshape(3, 3)))
    with pytest.raises(gyrocal.InvalidInputError):
        comp.apply(df[["gx", "gy"]])


def test_arrays_stay_arrays():
    comp = Compensator(np.eye(3))
    out = comp.apply(np.ones((4, 3)))
    assert type(out) is np.ndarray


# ------------------------------------------------------------------------------ repr

def test_compensator_repr_reconstructs_it():
    comp = Compensator.from_model(true_model(), [1e-5, 2e-5, -3e-5])
    text = repr(comp)
    assert text.startswith("Compensator(correction=[[")
    again = eval(text, {"Compensator": Compensator})  # noqa: S307 - our own repr
    np.testing.assert_array_equal(again.correction, comp.correction)
    np.testing.assert_array_equal(again.bias, comp.bias)


def test_estimator_solver_calibration_reprs(solution):
    est = DitherEstimator(100.0, 20.0, math.radians(5.0), method="paper")
    est.push(np.arange(10) * 0.01, np.zeros(10), np.zeros((10, 3)))
    assert repr(est) == ("DitherEstimator(sample_rate_hz=100.0, dither_period_s=20.0, "
                         f"dither_amplitude_rad={math.radians(5.0)!r}, method='paper', "
                         "channels=3, samples=10)")
    s = Solver()
    assert repr(s) == "Solver(experiments=0)"
    s.add("x", math.pi / 2, [0.0, -1.0, 0.0], [1e-6] * 3)
    assert repr(s) == "Solver(experiments=1)"
    text = repr(Calibration.from_solution(solution))
    assert text.startswith("Calibration(method='ls', misalignment_arcsec={xy=+62.000")
    assert "experiments=0" in text and len(text) < 400


# ------------------------------------------------------------------------------ errors

@pytest.mark.parametrize("cls", [gyrocal.InvalidInputError, gyrocal.TimeError,
                                 gyrocal.InsufficientDataError, gyrocal.NoDitherError,
                                 gyrocal.SingularMatrixError, gyrocal.UnobservableError,
                                 gyrocal.CapacityError])
def test_every_data_error_is_a_value_error(cls):
    assert issubclass(cls, ValueError) and issubclass(cls, gyrocal.GyrocalError)


def test_except_value_error_catches_the_library_errors():
    est = DitherEstimator(100.0, 20.0, math.radians(5.0), settle_s=0.0)
    t = np.arange(500) * 0.01
    est.push(t, 0.087 * np.sin(2 * math.pi * t / 20.0), np.zeros((500, 3)))
    with pytest.raises(ValueError) as info:      # 5 s: not two whole periods
        est.result()
    assert type(info.value) is gyrocal.InsufficientDataError
    with pytest.raises(ValueError) as info:      # no experiment: nothing observable
        Solver().solve()
    assert isinstance(info.value, gyrocal.GyrocalError)

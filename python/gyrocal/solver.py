"""Calibration solver (C implementation): all six misalignment angles and the observable
scale-factor errors from the couplings of a plan of dither experiments. See docs/solver.md."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._errors import InvalidInputError
from ._names import ANGLE_NAMES, AXES, GIMBAL_AXES

__all__ = ["Solver", "Solution", "plan_paper", "ANGLE_NAMES", "gimbal_axis"]

_SCALE_NAMES = AXES


def gimbal_axis(axis: str | ArrayLike) -> NDArray[np.float64]:
    """A dither axis in the gimbal frame G from ``"x"``, ``"y"``, ``"z"`` or a 3-vector."""
    if isinstance(axis, str):
        try:
            return np.array(GIMBAL_AXES[axis.lower()])
        except KeyError:
            raise InvalidInputError(f"dither axis '{axis}' is not x, y, z or a 3-vector") from None
    a = np.asarray(axis, dtype=float)
    if a.shape != (3,):
        raise InvalidInputError(f"dither axis must be x, y, z or a 3-vector, got shape {a.shape}")
    return a


def plan_paper() -> list[dict]:
    """The paper's plan: east (psi = 90 deg, pitch dither), north (psi = 0, pitch dither),
    azimuth (psi = 0, azimuth dither), as ``{"name", "dither_axis", "psi_rad"}`` dicts."""
    return [{"name": n, "dither_axis": a, "psi_rad": p} for n, a, p in _core.plan_paper()]


@dataclass(frozen=True)
class Solution:
    """Solved calibration. ``M`` is the forward model (``omega_meas = M omega_P + b``), ``C`` the
    correction (``omega_corrected = C (omega_meas - b)``). Angles in rad, keyed ``xy`` ... ``zy``;
    NaN std / scale factor where the plan cannot observe them."""

    M: NDArray[np.float64]
    C: NDArray[np.float64]
    misalignment_rad: dict[str, float]
    misalignment_std_rad: dict[str, float]
    scale_factor: dict[str, float]
    scale_factor_std: dict[str, float]
    observable: dict[str, bool]
    row_covariance: NDArray[np.float64]
    chi2: float
    dof: int
    residuals: NDArray[np.float64]

    @property
    def unobservable(self) -> list[str]:
        """Names of the parameters the plan cannot observe."""
        return [k for k, v in self.observable.items() if not v]


class Solver:
    """Weighted least squares on the exact measurement model, row by row of M.

    Examples
    --------
    >>> s = Solver()
    >>> for exp, (c, sd) in zip(plan_paper(), measured):  # doctest: +SKIP
    ...     s.add(exp["dither_axis"], exp["psi_rad"], c, sd)
    >>> sol = s.solve()  # doctest: +SKIP

    Notes
    -----
    One solver serves one thread at a time; a call made while another thread is inside a
    call of the same solver raises :class:`~gyrocal.ConcurrentUseError` and does nothing.

    A solver pickles (multiprocessing, Dask) with the experiments it holds: the copy solves
    to bitwise the same solution.
    """

    def __init__(self) -> None:
        self._core = _core.Solver()
        # The experiments the C solver holds, as the exact doubles it was given: the C handle
        # cannot be pickled, so pickling (multiprocessing, Dask) adds them again to a new one.
        self._added: list[tuple[NDArray[np.float64], float, NDArray[np.float64], NDArray[np.float64]]] = []

    def add(self, dither_axis: str | ArrayLike, psi_rad: float, coupling: ArrayLike,
            coupling_std: ArrayLike) -> None:
        """Add one experiment: dither axis in G, azimuth lock angle (rad), the three gyros'
        couplings and their 1-sigma (NaN std: that gyro was not measured)."""
        # Copies: the caller may change its arrays after the call.
        entry = (np.array(gimbal_axis(dither_axis), dtype=float), float(psi_rad),
                 np.array(coupling, dtype=float), np.array(coupling_std, dtype=float))
        self._core.add(*entry)
        self._added.append(entry)  # only what the C solver accepted

    def solve(self) -> Solution:
        """Solve; raises UnobservableError, InsufficientDataError or InvalidInputError."""
        d = self._core.solve()
        bits = int(d["observable"])
        observable = {n: bool(bits >> i & 1) for i, n in enumerate(ANGLE_NAMES)}
        observable.update({f"scale_{n}": bool(bits >> (6 + i) & 1) for i, n in enumerate(_SCALE_NAMES)})
        m, ms = d["misalignment_rad"], d["misalignment_std_rad"]
        k, ks = d["scale_factor"], d["scale_factor_std"]
        return Solution(
            M=d["M"], C=d["C"],
            misalignment_rad={n: float(m[i]) for i, n in enumerate(ANGLE_NAMES)},
            misalignment_std_rad={n: float(ms[i]) for i, n in enumerate(ANGLE_NAMES)},
            scale_factor={n: float(k[i]) for i, n in enumerate(_SCALE_NAMES)},
            scale_factor_std={n: float(ks[i]) for i, n in enumerate(_SCALE_NAMES)},
            observable=observable, row_covariance=d["row_covariance"], chi2=float(d["chi2"]),
            dof=int(d["dof"]), residuals=d["residuals"])

    def reset(self) -> None:
        """Remove every experiment."""
        self._core.reset()
        self._added.clear()

    def __reduce__(self):
        # A new solver given the same experiments in the same order: solve() then gives
        # bitwise the same solution. Attributes set on the object travel too.
        attributes = {k: v for k, v in self.__dict__.items() if k not in ("_core", "_added")}
        return (_rebuild, (type(self), list(self._added), attributes))

    def __repr__(self) -> str:
        return f"Solver(experiments={self.experiments})"

    @property
    def experiments(self) -> int:
        """Number of experiments added."""
        return int(self._core.experiments)


def _rebuild(cls: type, added: list, attributes: dict) -> Solver:
    """Unpickle a :class:`Solver`: a new one given the pickled experiments again."""
    solver = cls.__new__(cls)
    Solver.__init__(solver)
    for entry in added:
        Solver.add(solver, *entry)  # not an override: the same checks and record as the original
    solver.__dict__.update(attributes)
    return solver

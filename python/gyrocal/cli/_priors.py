"""The coupling-prior options of ``gyrocal calibrate`` and ``gyrocal montecarlo``: the plan's
bound on the installation errors, from which calibrate() gives every ``ls`` estimator its
couplings' priors (docs/cli.md "Coupling priors"). Shared by the parser and the subcommands,
with no heavy import (the parser must stay light, ``--help`` included)."""
from __future__ import annotations

import argparse

from .._names import ARCSEC_PER_RAD, PRIOR_MISALIGNMENT_RAD, PRIOR_SCALE_FACTOR

__all__ = ["add_prior_options", "prior_arguments"]


def _nonneg_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not v >= 0 or v == float("inf"):     # NaN fails the first test
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return v


def add_prior_options(p: argparse.ArgumentParser) -> None:
    """Adds --prior-misalignment-arcsec and --prior-scale-factor-ppm to ``p``."""
    p.add_argument("--prior-misalignment-arcsec", type=_nonneg_float, metavar="X",
                   default=PRIOR_MISALIGNMENT_RAD * ARCSEC_PER_RAD,
                   help="ls: 1-sigma of every misalignment angle before the data, arcsec "
                   f"(default {PRIOR_MISALIGNMENT_RAD * ARCSEC_PER_RAD:.4g}); 0 for both "
                   "prior options: no coupling priors")
    p.add_argument("--prior-scale-factor-ppm", type=_nonneg_float, metavar="Y",
                   default=PRIOR_SCALE_FACTOR * 1e6,
                   help="ls: 1-sigma of every scale-factor error before the data, ppm "
                   f"(default {PRIOR_SCALE_FACTOR * 1e6:g})")


def prior_arguments(args: argparse.Namespace) -> dict:
    """calibrate()'s prior keywords from the parsed options (arcsec -> rad, ppm -> 1)."""
    return {"prior_misalignment_rad": args.prior_misalignment_arcsec / ARCSEC_PER_RAD,
            "prior_scale_factor": args.prior_scale_factor_ppm * 1e-6}

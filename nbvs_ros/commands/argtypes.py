"""argparse ``type=`` functions with ranges: bad values are refused at parse time.

Each returns a converter that raises ``argparse.ArgumentTypeError`` with the value and the
allowed range; argparse prefixes the flag (``argument --iterations: ...``) and exits with
status 2 before anything is launched.  The ranges come from where the values are used
(the Prony fit's order limit, DDS domain ids, uint32 seeds).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

from ..ids import InvalidIdError, check_session_id

#: Highest DDS domain id ROS 2 accepts with the default port mapping.
MAX_DOMAIN_ID = 232


def int_in(lo: int, hi: int, what: str = "an integer") -> Callable[[str], int]:
    """Converter to an int in ``lo..hi`` (both included)."""

    def convert(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not {what}; allowed: {lo}..{hi}"
            ) from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{value} is out of range; allowed: {lo}..{hi}")
        return value

    convert.__name__ = "integer"  # argparse's fallback message says 'invalid integer value'
    return convert


def float_in(lo: float, hi: float, unit: str = "") -> Callable[[str], float]:
    """Converter to a finite float in ``[lo, hi]``."""
    suffix = f" {unit}" if unit else ""

    def convert(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not a number; allowed: {lo:g}..{hi:g}{suffix}"
            ) from None
        if not math.isfinite(value) or not lo <= value <= hi:
            raise argparse.ArgumentTypeError(
                f"{value:g}{suffix} is out of range; allowed: {lo:g}..{hi:g}{suffix}"
            )
        return value

    convert.__name__ = "number"
    return convert


def stderr_value(unit: str = "") -> Callable[[str], float]:
    """Converter to a standard error: a finite float >= 0 (0 = exactly known)."""
    suffix = f" {unit}" if unit else ""

    def convert(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not a number; a standard error must be finite and >= 0{suffix}"
            ) from None
        if not math.isfinite(value) or value < 0:
            raise argparse.ArgumentTypeError(
                f"{value:g} is not a standard error; allowed: finite and >= 0{suffix}"
            )
        return value

    convert.__name__ = "number"
    return convert


def session_id(text: str) -> str:
    """A session id that is safe as a directory name (:func:`nbvs_ros.ids.check_session_id`)."""
    try:
        return check_session_id(text, "session id")
    except InvalidIdError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


iterations = int_in(1, 100)
prony_order = int_in(0, 12)  # 0 = choose by BIC; core.identification.prony_fit.MAX_ORDER
seed = int_in(0, 2**32 - 1)
domain_id = int_in(0, MAX_DOMAIN_ID)
target_e2_percent = float_in(0.0, 100.0, "%")


#: The ``--kind`` names of the CLI (each maps to a core kind through
#: :func:`nbvs_ros.core.control.trajectory.canonical_kind`, the one alias table).
TRAJECTORY_KIND_NAMES = ("white_noise", "multisine", "chirp")


def trajectory_kind(text: str) -> str:
    """A trajectory kind: its canonical core name ('chirp' -> 'log_chirp')."""
    from ..core.control.trajectory import TRAJECTORY_KINDS, canonical_kind

    kind = canonical_kind(text)
    if kind not in TRAJECTORY_KINDS:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a trajectory kind; allowed: {', '.join(TRAJECTORY_KIND_NAMES)}"
        )
    return kind


def positive(unit: str, hi: float = 1e300) -> Callable[[str], float]:
    """Converter to a finite float in (0, hi]."""
    suffix = f" {unit}" if unit else ""

    def convert(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not a number; allowed: > 0{suffix}"
            ) from None
        if not math.isfinite(value) or not 0 < value <= hi:
            raise argparse.ArgumentTypeError(
                f"{value:g}{suffix} is out of range; allowed: > 0 and <= {hi:g}{suffix}"
            )
        return value

    convert.__name__ = "number"
    return convert


force_N = positive("N", 1e-3)
duration_s = positive("s", 1e5)
frequency_Hz = positive("Hz", 1e8)

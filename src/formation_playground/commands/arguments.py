"""argparse types for numbers: finite and within a range, or argparse says which flag is bad.

``type=float`` accepts "nan", "inf" and 1e999; these do not.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def finite(lo: float = -math.inf, hi: float = math.inf, *, open_lo: bool = False) -> Callable:
    """A float in [lo, hi] (or (lo, hi] with ``open_lo``), never NaN or infinite."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text!r}: give a finite number")
        if value < lo or value > hi or (open_lo and value == lo):
            left = "(" if open_lo else "["
            raise argparse.ArgumentTypeError(f"{text!r} is outside {left}{lo:g}, {hi:g}]")
        return value

    parse.__name__ = "number"  # argparse names the type in its messages
    return parse


positive = finite(0.0, math.inf, open_lo=True)
non_negative = finite(0.0)


def integer(lo: int, hi: int) -> Callable:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{text!r} is outside [{lo}, {hi}]")
        return value

    parse.__name__ = "integer"
    return parse

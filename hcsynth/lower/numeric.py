"""The numeric type a controller is lowered to: one object per precision.

It knows everything a consumer needs about the type: its name in the spec, its C type
and literal suffix, how the Python reference represents its values, and the
tolerance ``verify`` allows (relative to the command range; the C and Eigen targets
agree to the last bit, so this is a guard, not a budget).
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Numeric:
    name: str  # codegen.precision: "double" | "float"
    c_type: str
    suffix: str  # C literal suffix
    dtype: type  # numpy dtype of a batch
    ctype: type  # the ctypes type of a compiled controller's arguments
    tolerance: float

    def scalar(self, v):
        """``v`` rounded to this type: a Python float (double) or numpy.float32 (float)."""
        return float(v) if self.dtype is np.float64 else np.float32(v)

    def array(self, v) -> np.ndarray:
        return np.asarray(v, dtype=self.dtype)

    def problem(self, v: float) -> str | None:
        """Why ``v`` cannot be a constant of this type (None when it can): it overflows to
        infinity, underflows to zero, or is subnormal."""
        with np.errstate(over="ignore", under="ignore"):
            x = self.dtype(v)
        if not np.isfinite(x):
            return f"{float(v)!r} overflows {self.name} (largest {float(np.finfo(self.dtype).max):.4g})"
        if v != 0 and (x == 0 or abs(x) < np.finfo(self.dtype).tiny):
            return (f"{float(v)!r} underflows {self.name} (smallest normal {float(np.finfo(self.dtype).tiny):.4g})")
        return None

    def literal(self, v: float) -> str:
        """A C literal that round-trips ``v`` in this type (float: ``f`` suffix)."""
        why = self.problem(v)
        if why is not None:
            raise ValueError(why)
        s = str(np.float32(v)) if self.dtype is np.float32 else repr(float(v))
        if "e" not in s and "." not in s:
            s += ".0"
        return s + self.suffix


DOUBLE = Numeric("double", "double", "", np.float64, ctypes.c_double, 1e-12)
FLOAT = Numeric("float", "float", "f", np.float32, ctypes.c_float, 1e-4)
NUMERICS = {t.name: t for t in (DOUBLE, FLOAT)}


def numeric(precision: "str | Numeric") -> Numeric:
    """The Numeric of ``precision`` ("double", "float" or a Numeric)."""
    if isinstance(precision, Numeric):
        return precision
    try:
        return NUMERICS[precision]
    except KeyError:
        raise ValueError(f"precision {precision!r}: allowed {', '.join(NUMERICS)}") from None

"""VAL II values and the functions on them.

Reals are Python floats; TRUE is -1.0 and FALSE 0.0. Locations are
`Transform` (a 4x4 homogeneous matrix, millimetres at the VAL II surface) and
`PrecisionPoint` (joint angles in degrees). This module holds everything the
compiled steps call that is pure: rounding, the number formats of TYPE, the
function table (ABS ... ATAN2, TRANS, DX ...). Nothing here knows about time,
I/O or the arm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import INVALID_ARGUMENT, ValError

TRUE = -1.0
FALSE = 0.0


@dataclass(frozen=True)
class Transform:
    """A location as a transformation; `matrix` is 4x4 with translation in mm."""

    matrix: np.ndarray

    def compound(self, other: Transform) -> Transform:
        return Transform(self.matrix @ other.matrix)

    def __repr__(self) -> str:  # pragma: no cover - debugging aid
        x, y, z, o, a, t = to_xyzoat(self.matrix)
        return f"Transform({x:.3f}, {y:.3f}, {z:.3f}, {o:.3f}, {a:.3f}, {t:.3f})"


@dataclass(frozen=True)
class PrecisionPoint:
    """A location as joint angles, degrees."""

    joints_deg: tuple[float, ...]


def _rotz(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _roty(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def from_xyzoat(x: float, y: float, z: float, o: float, a: float, t: float) -> np.ndarray:
    """VAL's TRANS(x, y, z, o, a, t): R = Rz(o) Ry(a) Rz(t), translation in mm."""
    m = np.eye(4)
    m[:3, :3] = _rotz(o) @ _roty(a) @ _rotz(t)
    m[:3, 3] = (x, y, z)
    return m


def to_xyzoat(m: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """The inverse of `from_xyzoat` (ZYZ Euler angles, a in [0, 180])."""
    r = m[:3, :3]
    a = math.degrees(math.atan2(math.hypot(r[0, 2], r[1, 2]), r[2, 2]))
    if abs(math.sin(math.radians(a))) < 1e-12:
        o = 0.0
        t = math.degrees(math.atan2(r[1, 0], r[0, 0])) if r[2, 2] > 0 else math.degrees(
            math.atan2(-r[1, 0], -r[0, 0])
        )
    else:
        o = math.degrees(math.atan2(r[1, 2], r[0, 2]))
        t = math.degrees(math.atan2(r[2, 1], -r[2, 0]))
    return (float(m[0, 3]), float(m[1, 3]), float(m[2, 3]), o, a, t)


# ---------------------------------------------------------------- numbers


def real(v: object) -> float:
    """The value as a real; a location where a real is needed is invalid."""
    if v.__class__ is float:
        return v  # type: ignore[return-value]
    if isinstance(v, (int, float)):
        return float(v)
    raise ValError(INVALID_ARGUMENT, "a location where a number is needed")


def rint(v: object) -> int:
    """Round to the integer VAL needs (signal numbers, indices): half away from zero."""
    x = real(v)
    if not math.isfinite(x):
        raise ValError(INVALID_ARGUMENT, "not a finite number")
    return int(math.floor(x + 0.5)) if x >= 0 else -int(math.floor(-x + 0.5))


def index(v: object) -> int:
    """An array index: rounded, not negative."""
    n = rint(v)
    if n < 0:
        raise ValError(INVALID_ARGUMENT, f"array index {n}")
    return n


def i32(v: object) -> int:
    """A real as a signed 32-bit integer, for BAND BOR BXOR COM."""
    n = rint(v) & 0xFFFFFFFF
    return n - (1 << 32) if n & 0x80000000 else n


def fmod(a: float, b: float) -> float:
    if b == 0:
        raise ZeroDivisionError
    return math.fmod(a, b)


def format_default(v: object) -> str:
    """TYPE's default number format: %.6G, a space where a positive sign would be."""
    x = real(v)
    if x == 0:
        return " 0"
    s = "%.6G" % x
    return s if s[0] == "-" else " " + s


def format_fixed(v: object, width: int, decimals: int) -> str:
    return "%*.*f" % (width, decimals, real(v))


def format_int(v: object, width: int) -> str:
    return "%*d" % (width, rint(v))


# ---------------------------------------------------------------- functions


def _sqrt(x: float) -> float:
    if x < 0:
        raise ValError(INVALID_ARGUMENT, "SQRT of a negative number")
    return math.sqrt(x)


def _int(x: float) -> float:
    return float(math.trunc(x))


def _fract(x: float) -> float:
    return x - math.trunc(x)


def _sign(x: float) -> float:
    return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)


def _tan(x: float) -> float:
    c = math.cos(math.radians(x))
    if abs(c) < 1e-15:
        raise ValError(INVALID_ARGUMENT, "TAN of an odd multiple of 90 degrees")
    return math.tan(math.radians(x))


def _atan2(y: float, x: float) -> float:
    if x == 0 and y == 0:
        raise ValError(INVALID_ARGUMENT, "ATAN2(0, 0)")
    return math.degrees(math.atan2(y, x))


def _trans(*args: object) -> Transform:
    vals = [real(a) for a in args] + [0.0] * (6 - len(args))
    return Transform(from_xyzoat(*vals[:6]))


def _loc(v: object) -> Transform:
    if isinstance(v, Transform):
        return v
    raise ValError(INVALID_ARGUMENT, "a number where a transformation is needed")


def compound(a: object, b: object) -> Transform:
    return _loc(a).compound(_loc(b))


def _dx(v: object) -> float:
    return float(_loc(v).matrix[0, 3])


def _dy(v: object) -> float:
    return float(_loc(v).matrix[1, 3])


def _dz(v: object) -> float:
    return float(_loc(v).matrix[2, 3])


def _distance(a: object, b: object) -> float:
    return float(np.linalg.norm(_loc(a).matrix[:3, 3] - _loc(b).matrix[:3, 3]))


def _inverse(v: object) -> Transform:
    m = _loc(v).matrix
    inv = np.eye(4)
    inv[:3, :3] = m[:3, :3].T
    inv[:3, 3] = -m[:3, :3].T @ m[:3, 3]
    return Transform(inv)


def _shift(v: object, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0) -> Transform:
    m = _loc(v).matrix.copy()
    m[:3, 3] += (dx, dy, dz)
    return Transform(m)


# name -> (python callable, min args, max args, takes reals) ; the pure functions.
# Functions that need the machine (RANDOM TIMER SIG BITS HERE DEST) are compiled
# as calls on the machine instead.
PURE_FUNCTIONS: dict[str, tuple[object, int, int, bool]] = {
    "abs": (abs, 1, 1, True),
    "sqrt": (_sqrt, 1, 1, True),
    "sqr": (lambda x: x * x, 1, 1, True),
    "int": (_int, 1, 1, True),
    "fract": (_fract, 1, 1, True),
    "sign": (_sign, 1, 1, True),
    "max": (lambda *xs: max(xs), 1, 1_000_000, True),  # of the arguments: MAX(7) is 7
    "min": (lambda *xs: min(xs), 1, 1_000_000, True),
    "sin": (lambda x: math.sin(math.radians(x)), 1, 1, True),
    "cos": (lambda x: math.cos(math.radians(x)), 1, 1, True),
    "tan": (_tan, 1, 1, True),
    "atan2": (_atan2, 2, 2, True),
    "trans": (_trans, 0, 6, False),
    "dx": (_dx, 1, 1, False),
    "dy": (_dy, 1, 1, False),
    "dz": (_dz, 1, 1, False),
    "distance": (_distance, 2, 2, False),
    "inverse": (_inverse, 1, 1, False),
    "shift": (_shift, 1, 4, False),
}

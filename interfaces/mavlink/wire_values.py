"""Value checks shared by the eomarl codecs: a Python value -> a MAVLink wire field, or CodecError naming it."""

from __future__ import annotations

import math

import numpy as np

from interfaces.mavlink.errors import CodecError
from interfaces.mavlink.generated import eomarl as mavlink

_U32 = 1 << 32
_I32_MIN, _I32_MAX = -(1 << 31), (1 << 31) - 1
_F32_MAX = float(np.finfo(np.float32).max)


def _int(name: str, value: object, low: int, high: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise CodecError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    value = int(value)
    if not low <= value <= high:
        raise CodecError(f"{name} must be in [{low}, {high}], got {value}")
    return value


def _u8(name: str, value: object) -> int:
    return _int(name, value, 0, 255)


def _u16(name: str, value: object) -> int:
    return _int(name, value, 0, 0xFFFF)


def _u32(name: str, value: object) -> int:
    return _int(name, value, 0, _U32 - 1)


def _f64(name: str, value: object) -> float:
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise CodecError(f"{name} must be a real number, got {value!r}") from None


def _f32(name: str, value: object) -> float:
    v = _f64(name, value)
    if math.isfinite(v) and abs(v) > _F32_MAX:
        raise CodecError(f"{name} = {v!r} does not fit a float32 wire field (|x| <= {_F32_MAX:.3e})")
    return v


def _type_name(msg: object) -> str:
    return msg.get_type() if isinstance(msg, mavlink.MAVLink_message) else type(msg).__name__


def _us(name: str, seconds: float) -> int:
    v = _f64(name, seconds)
    if not v >= 0:
        raise CodecError(f"{name} must be >= 0 s, got {v!r}")
    return min(round(v * 1e6), _U32 - 1)  # saturate at ~71.6 min

"""Numeric arrays on the wire: base64 (standard alphabet) of the array's little-endian bytes,
row-major, with its shape and dtype beside it. Standard library only (the SDK uses it without numpy).

``float32`` is 4 bytes per value, ``int32`` 4, ``uint8`` 1. A (V, 3) float32 array of V vertices is
``12 V`` bytes before base64 (``16 V`` characters after), about a third of the JSON list of floats.

With numpy the same arrays decode as
``np.frombuffer(base64.b64decode(s), dtype="<f4").reshape(shape)`` (``"<i4"``, ``"u1"``).
"""

from __future__ import annotations

import array
import base64
import binascii
import math
import sys
from collections.abc import Iterable, Sequence

# wire dtype -> ``array`` typecode; the typecodes have these sizes on every platform CPython runs on
_TYPECODES = {"float32": "f", "int32": "i", "uint8": "B"}
_SIZES = {"float32": 4, "int32": 4, "uint8": 1}


class EncodingError(ValueError):
    """The base64 text, its shape or its dtype do not agree."""


def _typecode(dtype: str) -> str:
    try:
        code = _TYPECODES[dtype]
    except KeyError:
        raise EncodingError(f"dtype must be one of {sorted(_TYPECODES)}, got {dtype!r}") from None
    if array.array(code).itemsize != _SIZES[dtype]:  # pragma: no cover - exotic platforms
        raise EncodingError(f"this platform has no {_SIZES[dtype]}-byte {dtype}")
    return code


def encode(values: Iterable[float] | Iterable[int] | bytes, dtype: str) -> str:
    """Base64 of the flat ``values`` as little-endian ``dtype`` (flatten (V, 3) row by row first)."""
    a = array.array(_typecode(dtype))
    if isinstance(values, bytes | bytearray | memoryview):
        a.frombytes(bytes(values))
    else:
        a.extend(values)  # type: ignore[arg-type]
    if sys.byteorder == "big" and a.itemsize > 1:  # pragma: no cover - big-endian hosts
        a.byteswap()
    return base64.b64encode(a.tobytes()).decode("ascii")


def decode(text: str, dtype: str, shape: Sequence[int]) -> array.array:
    """The flat values of ``text`` (``encode``'s output) as an ``array.array``; checks that the
    byte count fits ``shape`` and ``dtype``."""
    code = _typecode(dtype)
    try:
        raw = base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError) as e:
        raise EncodingError(f"not base64: {e}") from e
    count = math.prod(int(s) for s in shape)
    if len(raw) != count * _SIZES[dtype]:
        raise EncodingError(
            f"{len(raw)} bytes do not hold shape {list(shape)} of {dtype} "
            f"({count * _SIZES[dtype]} bytes expected)"
        )
    a = array.array(code)
    a.frombytes(raw)
    if sys.byteorder == "big" and a.itemsize > 1:  # pragma: no cover - big-endian hosts
        a.byteswap()
    return a


def rows(flat: Sequence[float] | Sequence[int], width: int) -> list[tuple]:
    """``flat`` (N * width,) as N tuples of ``width`` values."""
    return [tuple(flat[i : i + width]) for i in range(0, len(flat), width)]

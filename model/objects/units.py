"""Units of an incoming mesh, and the size a hand can grasp.

Sizes are measured rotation-invariantly: the extents of the mesh in its principal axes (PCA of the
vertices), so a long thin object lying diagonally is not judged by its axis-aligned box.

``units="auto"``: meshes are expected in metres; one whose largest principal extent exceeds
``MM_THRESHOLD`` (2.0, in file units) is taken to be in millimetres. The threshold sits between the
largest graspable object in metres (0.6) and the smallest in millimetres (10): any graspable object
in either unit is recognised. The decision is reported (``units_detected``, ``scale_to_metres``),
never applied silently. Forced units (``"m"``, ``"mm"``) skip the guess.

Graspable: the largest principal extent must lie in ``[0.01, 0.60]`` m (a one-centimetre die up to a
60 cm object a hand can still hold at one end; YCB's smallest training object is a 1.7 cm die and
its largest a 26 cm plate). Anything outside raises :class:`UngraspableSizeError`.
"""

from __future__ import annotations

import numpy as np

from forcegrasp.model.objects.errors import UngraspableSizeError

MM_THRESHOLD = 2.0
SIZE_LIMITS_M = (0.01, 0.60)
UNIT_SCALES = {"m": 1.0, "mm": 1e-3}


def principal_extents(vertices: np.ndarray) -> np.ndarray:
    """(3,) extents of ``vertices (V, 3)`` along their principal axes, largest first."""
    v = np.asarray(vertices, dtype=np.float64)
    c = v - v.mean(0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    proj = c @ vt.T
    return np.sort(proj.max(0) - proj.min(0))[::-1]


def decide_units(largest_extent: float, units: str) -> tuple[str, float]:
    """``(units_detected, scale_to_metres)`` for a mesh whose largest extent is in file units."""
    if units == "auto":
        detected = "mm" if largest_extent > MM_THRESHOLD else "m"
    elif units in UNIT_SCALES:
        detected = units
    else:
        raise ValueError(f"units must be 'auto', 'm' or 'mm', not {units!r}")
    return detected, UNIT_SCALES[detected]


def length_text(metres: float) -> str:
    """A length for a message, in cm with three significant digits, so that 1.2e-06 m reads
    ``"0.00012 cm"`` rather than ``"0.00 cm"``."""
    return f"{metres * 100:.3g} cm"


def check_graspable(
    largest_extent_m: float,
    units_detected: str,
    units: str,
    size_limits_m: tuple[float, float] = SIZE_LIMITS_M,
) -> None:
    """Raise :class:`UngraspableSizeError` if ``largest_extent_m`` is outside ``size_limits_m``."""
    lo, hi = size_limits_m
    if lo <= largest_extent_m <= hi:
        return
    how = "detected" if units == "auto" else "given"
    hint = ""
    for other, s in UNIT_SCALES.items():
        if other != units_detected:
            alt = largest_extent_m / UNIT_SCALES[units_detected] * s
            if lo <= alt <= hi:
                hint = f"; read as {other} it would be {length_text(alt)}: pass units={other!r}"
    raise UngraspableSizeError(
        f"largest dimension {length_text(largest_extent_m)} (units {how}: {units_detected}) is "
        f"outside the graspable range {lo * 100:.0f}-{hi * 100:.0f} cm{hint}",
        largest_extent_m=largest_extent_m,
        units_detected=units_detected,
        limits_m=[lo, hi],
    )

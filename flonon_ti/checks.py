"""The one-line ``ValueError`` of bad input, and the checks of a number or array that raise it.

Low in the package: the parameter validation (:mod:`flonon_ti.params`) and
the forcing kinds' own checks (:mod:`flonon_ti.forcing`) raise the same
messages through these.
"""

from __future__ import annotations

import numpy as np

__all__ = ["fail", "show", "not_real", "as_float_array", "check_values"]


def fail(name, value, allowed):
    """Raise ``ValueError("NAME=VALUE is not allowed: ALLOWED")`` on one line."""
    raise ValueError(" ".join(f"{name}={show(value)} is not allowed: {allowed}".split()))


def show(value):
    """A value for a one-line message: small arrays in full, others by shape, long text cut."""
    if isinstance(value, np.ndarray) and value.size > 4:
        return f"<array of shape {value.shape}>"
    if isinstance(value, np.ndarray):
        return " ".join(np.array2string(value, separator=", ").split())
    if isinstance(value, (list, tuple)) and len(value) > 4:
        return f"<{type(value).__name__} of {len(value)} items>"
    text = " ".join(repr(value).split())
    return text if len(text) <= 80 else text[:77] + "..."


def not_real(value):
    """Why ``value`` is not a real number or array of them (None if it is): bools, strings, complex."""
    if isinstance(value, (bool, np.bool_)):
        return "a boolean is not a number"
    if isinstance(value, (str, bytes)):
        return "a string is not a number (write 60.0, not \"60\")"
    if isinstance(value, (complex, np.complexfloating)):
        return "it must be real (a complex value's imaginary part would be lost)"
    if isinstance(value, (list, tuple)):
        for item in value:
            why = not_real(item)
            if why:
                return why
    return None


def as_float_array(name, value):
    """``value`` as a float array, or the ValueError naming ``name`` (masked, boolean, text, empty)."""
    if isinstance(value, np.ma.MaskedArray):
        # np.asarray would drop the mask and use the masked values.
        fail(name, np.ma.getdata(value).tolist(), "a masked array is not allowed: pass value.filled(x) or only the valid values")
    why = not_real(value)
    if why:
        fail(name, value, why)
    if isinstance(value, np.ndarray) and value.dtype.kind not in "iuf":
        kinds = {"b": "a boolean array is not numbers", "c": "it must be real (complex values given)",
                 "U": "strings are not numbers", "S": "strings are not numbers"}
        fail(name, value, kinds.get(value.dtype.kind, f"it must hold numbers, not {value.dtype}"))
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        fail(name, value, "it must be a number or an array of numbers (of one shape)")
    if arr.size == 0:
        fail(name, value, f"an empty array (shape {arr.shape}) is not allowed: give at least one value")
    return arr


def check_values(name, arr, *, positive=False, nonnegative=False, allow_inf=False):
    """``arr`` unchanged, or the ValueError: NaN, inf (unless ``allow_inf``), a sign it must not have."""
    if np.any(np.isnan(arr)):
        fail(name, arr, "NaN is not allowed")
    if not allow_inf and np.any(np.isinf(arr)):
        fail(name, arr, "it must be finite")
    if positive and np.any(arr <= 0):
        fail(name, arr, "it must be > 0" + (" (inf allowed)" if allow_inf else ""))
    if nonnegative and np.any(arr < 0):
        fail(name, arr, "it must be >= 0")
    return arr

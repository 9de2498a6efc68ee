"""Message field values from numpy arrays.

The generated setter of a ``float64[]`` field takes an ``array.array('d')`` as it is, and
the serializer copies its buffer; a list is checked and converted element by element, which
for a message of a few thousand values costs a step of a 1 kHz run (docs/catenary.md).
"""

from __future__ import annotations

import array

import numpy as np


def float64_sequence(values) -> array.array:
    """``values`` as an ``array.array('d')`` (a copy) for a ``float64[]`` message field."""
    out = array.array('d')
    out.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return out

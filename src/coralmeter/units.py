"""Lengths as users write them: '12.5cm', '125 mm', '0.125m', '5in' or a bare number of cm."""

from __future__ import annotations

import re

from coralmeter.errors import CoralmeterError

_UNITS_CM = {"mm": 0.1, "cm": 1.0, "m": 100.0, "in": 2.54}


def parse_length_cm(text: str) -> float:
    """'12.5cm', '125 mm', '0.125m', '5in' or a bare number (cm) -> centimetres."""
    match = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*([a-zA-Z]*)\s*", str(text))
    unit = match.group(2).lower() if match else ""
    if not match or (unit and unit not in _UNITS_CM):
        raise CoralmeterError(f"cannot read the length {text!r}: write a number with mm, cm, m or in, e.g. 12.5cm")
    value = float(match.group(1)) * _UNITS_CM.get(unit, 1.0)
    if value <= 0:
        raise CoralmeterError(f"--max-dimension must be positive, got {text!r}")
    return value

"""Bounds on plugin options that size arrays, declared once and checked at validation.

Design notes: docs/design-notes.md, `harness.bounds`.
"""

from __future__ import annotations

from typing import Any

#: the most candidates a searcher may ask for at once (its ``batch`` option)
MAX_BATCH = 1 << 20
#: the most elements one array a plugin option sizes may hold (1 GiB of float64)
MAX_ELEMENTS = 1 << 27


def check_size(
    option: str, value: Any, elements: float, fix: str, most: int = MAX_ELEMENTS
) -> None:
    """Raise ``ValueError`` when ``option = value`` would size an array of more than ``most``
    elements; ``fix`` says what to do (e.g. "raise spacing to at least 3e-06")."""
    if elements > most:
        raise ValueError(
            f"{option} = {value!r} sizes an array of {elements:.3g} elements, more than the "
            f"{most:.3g} an option may; {fix}"
        )


def check_bounds(kind: str, name: str, factory: Any, options: dict) -> str | None:
    """The complaint about an option past its factory's declared bound, or None."""
    bounds = getattr(factory, "option_bounds", None)
    if not isinstance(bounds, dict):
        return None
    for key, most in bounds.items():
        value = options.get(key)
        if isinstance(value, int | float) and not isinstance(value, bool) and value > most:
            return (
                f"{kind} {name!r}: {key} = {value!r} is more than its bound {most} (it sizes "
                f"the arrays of every step); use at most {most}"
            )
    return None

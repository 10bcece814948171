"""Bounds on plugin options that size arrays, declared once and checked at validation.

An option such as a searcher's ``batch``, the diff-drive's ``spacing`` or the corridor's
``resolution`` decides how large an array the plugin allocates: a value past what any machine
holds would pass validation and then fail every trial with ``MemoryError`` (or exhaust memory
at validation). A plugin declares its bounds here, in the plugin API:

* ``option_bounds`` on the factory (a class attribute): ``{"batch": MAX_BATCH}`` is every
  :class:`~harness.protocols.BaseSearcher`'s; :func:`check_bounds` refuses a larger value when
  the scenario is validated (``harness.registry.check_options``);
* :func:`check_size` in a plugin's constructor, for an option whose array size is computed
  from several (``segment_length / spacing`` points): it raises ``ValueError`` with the fix.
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

"""Argument checks at the Python boundary, before anything crosses into the Rust core.

A Python integer that does not fit the core's unsigned types would otherwise surface as a
bare ``OverflowError``; a plain string where a list of names is expected would be split into
characters. These helpers turn both into :class:`~uavtrack.errors.InvalidParameterError` with
the accepted range or values in the message.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

from .errors import InvalidParameterError

# Seeds are u64 in the core; thread pools beyond this are a mistake, not a machine.
SEED_MAX = 2**63 - 1
THREADS_MAX = 256


def check_int(name: str, value: Any, lo: int, hi: int) -> int:
    """`value` as an int in ``[lo, hi]``; bools and floats are refused.

    Raises:
        InvalidParameterError: `value` is not an integer in range.
    """
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise InvalidParameterError(
            f"invalid {name} {value!r}; expected an integer in [{lo}, {hi}]"
        )
    return int(value)


def check_bool(name: str, value: Any) -> bool:
    """`value` if it is a bool.

    Raises:
        InvalidParameterError: `value` is not True or False.
    """
    if not isinstance(value, bool):
        raise InvalidParameterError(f"invalid {name} {value!r}; expected True or False")
    return value


def check_names(name: str, value: str | Iterable[str], allowed: Sequence[str]) -> list[str]:
    """A non-empty list of names from `allowed`; one name may be given as a plain string.

    Raises:
        InvalidParameterError: `value` is empty, not strings, or names something not allowed.
    """
    items = [value] if isinstance(value, str) else value
    try:
        names = list(items)
    except TypeError:
        names = None
    if not names or not all(isinstance(n, str) for n in names):
        raise InvalidParameterError(
            f"invalid {name} {value!r}; expected a name or a non-empty list of {', '.join(allowed)}"
        )
    bad = [n for n in names if n not in allowed]
    if bad:
        raise InvalidParameterError(
            f"invalid {name} {', '.join(map(repr, bad))}; expected some of {', '.join(allowed)}"
        )
    return names

"""Names the user types: one error line for an unknown one, with a "did you mean" hint."""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Sequence


def suggestion(name: str, valid: Iterable[str]) -> str:
    """` (did you mean 'x'?)` for the closest valid name to `name`, else an empty string."""
    close = difflib.get_close_matches(str(name), [str(v) for v in valid], n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def unknown_name(kind: str, name: str, valid: Sequence[str]) -> ValueError:
    """The `ValueError` for an unknown `kind` name: the closest valid one and all of them."""
    return ValueError(f"unknown {kind} {name!r}{suggestion(name, valid)}; valid {kind}s: "
                      f"{list(valid)}")


def check_names(kind: str, given: Iterable[str], valid: Sequence[str]) -> None:
    """`unknown_name` for the first of `given` (sorted) that is not in `valid`."""
    unknown = sorted(set(given) - set(valid))
    if unknown:
        raise unknown_name(kind, unknown[0], valid)

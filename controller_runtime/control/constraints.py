"""The numeric constraints every parameter table declares (msgspec annotations). Checked once,
where a table is decoded (a scenario file, a sweep row, a log's metadata), never by hand."""

from __future__ import annotations

from typing import Annotated

from msgspec import Meta

Positive = Annotated[float, Meta(gt=0.0)]
NonNegative = Annotated[float, Meta(ge=0.0)]
PositiveInt = Annotated[int, Meta(gt=0)]
Point = tuple[float, float]


def check_exponents(p: int, q: int, m: int | None = None, n: int | None = None, half: bool = True) -> None:
    """Table 2's exponents, for every law that uses them: m/n > 1 (the fixed-time power term,
    where there is one), p/q < 1 and, where the law needs it, p/q > 1/2 (docs/spec.md §4)."""
    if m is not None and n is not None and m <= n:
        raise ValueError(f"m must be greater than n (m/n > 1), got m={m}, n={n}")
    if p >= q:
        raise ValueError(f"p must be less than q (p/q < 1), got p={p}, q={q}")
    if half and 2 * p <= q:
        raise ValueError(f"p/q must exceed 1/2 (docs/spec.md §4), got {p}/{q}")

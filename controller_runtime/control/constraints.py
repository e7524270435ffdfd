"""The numeric constraints every parameter table declares (msgspec annotations). Checked once,
where a table is decoded (a scenario file, a sweep row, a log's metadata), never by hand."""

from __future__ import annotations

from typing import Annotated

from msgspec import Meta

Positive = Annotated[float, Meta(gt=0.0)]
NonNegative = Annotated[float, Meta(ge=0.0)]
PositiveInt = Annotated[int, Meta(gt=0)]
Point = tuple[float, float]

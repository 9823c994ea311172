"""Error answers that never fail themselves: a 422 whose echoed input holds NaN stays a 422."""

from __future__ import annotations

import math
from typing import Any

from fastapi import Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float replaced by its name ('NaN', 'Infinity', '-Infinity')."""
    if isinstance(value, float) and not math.isfinite(value):
        return "NaN" if math.isnan(value) else ("Infinity" if value > 0 else "-Infinity")
    if isinstance(value, dict):
        return {key: json_safe(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(item) for item in value]
    return value


async def validation_error(request: Request, exc: Exception) -> JSONResponse:
    """FastAPI's 422 answer (``{"detail": [errors]}``), with the echoed input made JSON-safe.

    A body such as ``{"dead_zone": NaN}`` parses (Python's JSON reader takes NaN) and is refused
    by validation; FastAPI's own handler then cannot encode the NaN it echoes and answers 500.
    """
    assert isinstance(exc, RequestValidationError)  # the only exception it is registered for
    return JSONResponse(status_code=422, content={"detail": json_safe(jsonable_encoder(exc.errors()))})

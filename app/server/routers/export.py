"""The export: ``/api/export`` (a zip of every table, the data dictionary and the trials' quality)
and ``/api/export/{name}`` (one file)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, HTTPException, Query
from fastapi.responses import FileResponse
from starlette.background import BackgroundTask

from app.race.export import (
    QUALITY_TABLE,
    ExportError,
    check_format,
    check_tables,
    export_to_zip,
    single_files,
    write_dictionary,
    write_quality,
    write_table,
)
from app.server.deps import Experimenter, State
from app.storage.readonly import open_readonly

router = APIRouter(prefix="/api/export", tags=["export"])


EXPORT_ROWS_HEADER = "X-RaceLab-Export-Rows"
"""Header of an export zip: rows written per table, as ``table=count,...``."""


EXPORT_FILES_HEADER = "X-RaceLab-Export-Files"
"""Header of an export zip: the files in it, comma-separated."""


def _temporary(suffix: str) -> Path:
    handle, name = tempfile.mkstemp(prefix="racelab-export-", suffix=suffix)
    os.close(handle)
    return Path(name)


def _file(path: Path, filename: str, media_type: str) -> FileResponse:
    return FileResponse(
        path, media_type=media_type, filename=filename, background=BackgroundTask(path.unlink)
    )


@router.get(
    "",
    response_class=FileResponse,
    responses={200: {"content": {"application/zip": {}}, "description": "a zip of the export"}},
)
def export_zip(
    state: State,
    _: Experimenter,
    fmt: Annotated[str, Query(alias="format", max_length=10)] = "csv",
    tables: Annotated[str | None, Query(max_length=200, description="comma-separated tables")] = None,
) -> FileResponse:
    """A zip of every exported table in ``format`` (csv or json), the data dictionary and export_info.json."""
    chosen = [t.strip() for t in tables.split(",") if t.strip()] if tables is not None else None
    path = _temporary(".zip")
    try:
        with path.open("wb") as target:
            summary = export_to_zip(state.store.path, target, fmt=fmt, tables=chosen)
    except ExportError as error:
        path.unlink()
        raise HTTPException(422, str(error)) from None
    response = _file(path, f"racelab-export-{fmt}.zip", "application/zip")
    response.headers[EXPORT_ROWS_HEADER] = ",".join(f"{t}={n}" for t, n in summary.rows.items())
    response.headers[EXPORT_FILES_HEADER] = ",".join(summary.files)
    return response


@router.get(
    "/{name}",
    response_class=FileResponse,
    responses={
        200: {"content": {"text/csv": {}, "application/json": {}}, "description": "one exported file"}
    },
)
def export_one(name: str, state: State, _: Experimenter) -> FileResponse:
    """One file of the export (``single_files``): ``<table>.csv|json``, ``trial_quality.csv|json``
    or ``data_dictionary.csv|json``."""
    stem, _dot, fmt = name.rpartition(".")
    try:
        check_format(fmt)
        if stem not in ("data_dictionary", QUALITY_TABLE):
            check_tables([stem])
    except ExportError as error:
        raise HTTPException(404, f"{error}; files: {', '.join(single_files())}") from None
    path = _temporary(f".{fmt}")
    rows = None
    with path.open("w", newline="", encoding="utf-8") as handle:
        if stem == "data_dictionary":
            write_dictionary(fmt, handle)
        else:
            conn = open_readonly(state.store.path)
            try:
                if stem == QUALITY_TABLE:
                    rows = write_quality(conn, fmt, handle)
                else:
                    rows = write_table(conn, stem, fmt, handle)
            finally:
                conn.close()
    media = "text/csv; charset=utf-8" if fmt == "csv" else "application/json"
    response = _file(path, name, media)
    if rows is not None:
        response.headers[EXPORT_ROWS_HEADER] = f"{stem}={rows}"
    return response

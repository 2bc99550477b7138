"""POST /api/export: the planned paths as files a fleet flies (a zip); POST /api/change-search."""

from __future__ import annotations

import enum
import re
import time
from typing import Any

from fastapi import APIRouter, Depends, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response

from quadcore import InputError
from quadcore.export import ENCODINGS, FORMATS, GROUND, MAX_PIECES, Export, ExportOptions
from quadcore.fields import specs

from .. import runs
from ..schemas import ERRORS, ChangeSearchOut, planned_example, scenario_body
from .body import read_scenario

router = APIRouter(prefix="/api", tags=["export"])
ExportFormat = enum.Enum("ExportFormat", {name.replace("-", "_"): name for name in FORMATS}, type=str)  # type: ignore[misc]
ExportEncoding = enum.Enum("ExportEncoding", {name: name for name in ENCODINGS}, type=str)  # type: ignore[misc]
ExportGround = enum.Enum("ExportGround", {name: name for name in GROUND}, type=str)  # type: ignore[misc]
UNSAFE: dict[int | str, dict[str, Any]] = {409: {"description": "the design's flight is not safe: {detail, reasons: [{code, message, "
                                                "drones}]}; allow_unsafe exports it anyway"}}  # fmt: skip


def _doc(name: str) -> str:
    return specs(ExportOptions)[name].doc


_SIDE = r"(?:0\.[1-9]\d*|[1-9]\d{0,3}(?:\.\d+)?|10000(?:\.0+)?)"  # a side in [0.1, 10000] m, as the core's ROOM_SIDE
ROOM_PATTERN = rf"^{_SIDE},{_SIDE},{_SIDE}$"


def _room(text: str | None) -> list[float] | None:
    """The room query 'x,y,z': refused exactly where ROOM_PATTERN (the schema's) refuses it, naming
    the side out of its range (``room[1]``) where the rest is well formed; ``room=`` with nothing
    after it is refused as the pattern refuses it (no room is the parameter left out)."""
    if text is None:
        return None
    parts = text.split(",")
    for i, part in enumerate(parts):
        if len(parts) == 3 and not re.fullmatch(_SIDE, part) and re.fullmatch(r"-?\d+(\.\d+)?", part):
            raise InputError(f"room[{i}]", f"must be in [0.1, 10000] m, got {part!r:.20}")
    if not re.fullmatch(ROOM_PATTERN, text):
        raise InputError("room", f"must be three sizes in m, 'x,y,z', each in [0.1, 10000] (for example 4,4,2), got {text!r:.60}")
    return [float(v) for v in parts]


def export_options(
    format: ExportFormat = Query(..., description=_doc("format")),
    pieces: int | None = Query(None, ge=2, le=MAX_PIECES, description=_doc("pieces")),
    encoding: ExportEncoding = Query(ExportEncoding("poly4d"), description=_doc("encoding")),
    drones_per_radio: int = Query(15, ge=1, le=100, description=_doc("drones_per_radio")),
    segment: float = Query(1.0, ge=0.05, le=60.0, description="s, " + _doc("segment")),
    csv_rate: float = Query(25.0, ge=1.0, le=1000.0, description="Hz, " + _doc("csv_rate")),
    room: str | None = Query(None, max_length=100, json_schema_extra={"pattern": ROOM_PATTERN},  # (checked by _room, naming the side)
                             description="fit into a room: 'x,y,z' m, each in [0.1, 10000], a box centred on the origin, floor at z = 0"),
    max_speed: float | None = Query(None, ge=0.01, le=100.0, description="m/s, the fitted design's largest speed (time stretches)"),
    max_acceleration: float | None = Query(None, ge=0.01, le=100.0, description="m/s², the fitted design's largest acceleration"),
    ground: ExportGround = Query(ExportGround("add"), description=_doc("ground")),
    allow_unsafe: bool = Query(False, description=_doc("allow_unsafe")),
) -> ExportOptions:
    return ExportOptions.from_dict({"format": format.value, "pieces": pieces, "encoding": encoding.value, "drones_per_radio": drones_per_radio,
                                   "segment": segment, "csv_rate": csv_rate, "room": _room(room), "max_speed": max_speed,
                                   "max_acceleration": max_acceleration, "ground": ground.value, "allow_unsafe": allow_unsafe})  # fmt: skip


RULES = (" Rules JSON Schema cannot state, each refused with a 422 naming its field: at most 31 ``pieces`` with encoding "
         "poly4d (the Crazyflie's 4,096-byte memory holds 31 of 132 bytes), each compressed piece at most 65.535 s (a show slowed by "
         "``max_speed`` or ``max_acceleration`` past what the memory holds in such pieces is refused naming that limit), and they hold "
         "coordinates within ±32.767 m (a larger design needs ``room``); with ``ground`` "
         "refuse the body has a takeoff and a landing; with ``ground`` add (the default) the take-off and landing it adds (from "
         "the highest drone at 0.5 m/s on average, at least 6 s each; the landing after the design's end and the take-off's) "
         "keep the plan's rules: the take-off ends before the first formation change or landing, each lasts at most 600 s, "
         "the flight at most 600 s; the body keeps the scenario's own rules. A design whose flight "
         "diverges, comes too close or breaks a limit is refused "
         "with a 409 listing the reasons, unless ``allow_unsafe``.")


@router.post(
    "/export",
    summary="Export the planned paths for a real fleet",
    responses={200: {"description": "a zip: per drone its trajectory file, and summary.json (deviation, memory, warnings; for "
                                    "skybrush-csv not inside: POST /api/export/summary)", "content": {"application/zip": {}}},
               **ERRORS, **UNSAFE},  # fmt: skip
    openapi_extra={"requestBody": scenario_body()},
    response_class=Response,
)
async def export_route(request: Request, options: ExportOptions = Depends(export_options)) -> Response:
    """Each drone's planned path (its reference, with take-off, formation changes and landing),
    fitted by the format's curves; ``summary.json`` reports the largest deviation of the exported
    curves from the planned paths, the Crazyflie memory each drone needs and the simulated
    flight's warnings (the path's safety check)."""
    exp = await _export(request, options)
    body = await run_in_threadpool(exp.zip_bytes)
    name = "show.skyc" if options.format == "skyc" else f"formation-{options.format}.zip"
    return Response(body, media_type="application/zip", headers={
        "Content-Disposition": f"attachment; filename={name}",
        "X-Max-Deviation": f"{exp.summary['max_deviation']:.6g}",
        "X-Safe": "true" if exp.summary["safe"] else "false",
    })  # fmt: skip


export_route.__doc__ = (export_route.__doc__ or "") + RULES


@router.post("/export/summary", summary="What an export would hold: its summary alone", response_model=dict[str, Any],
             responses={**ERRORS, **UNSAFE}, openapi_extra={"requestBody": scenario_body()})  # fmt: skip
async def export_summary(request: Request, options: ExportOptions = Depends(export_options)) -> dict[str, Any]:
    """The summary.json of the same export (the one a skybrush-csv zip leaves out: Skybrush Studio
    reads every member of that zip as a drone)."""
    return (await _export(request, options)).summary


export_summary.__doc__ = (export_summary.__doc__ or "") + RULES


async def _export(request: Request, options: ExportOptions) -> Export:
    sc = await read_scenario(request)
    async with runs.api_gate(request.app):
        return await run_in_threadpool(runs.export_design, sc, options)


@router.post("/change-search", summary="Find the shortest safe formation change", response_model=ChangeSearchOut,
             responses=ERRORS, openapi_extra={"requestBody": scenario_body(planned_example())})  # fmt: skip
async def change_search(
    request: Request,
    index: int = Query(0, ge=0, le=31, description="which of formation_changes (0-based): one the design has, below "
                                                   "len(formation_changes) (a rule between query and body: refused 422 naming index)"),
    max_saturation: float = Query(0.05, ge=0.0, le=1.0, description="largest share of the change (and the second after) a rotor saturates"),
    time_limit: float = Query(5.0, ge=0.1, le=runs.MAX_TUNE_SECONDS, description="s, wall time of the search"),
) -> dict[str, Any]:
    """The shortest duration of ``formation_changes[index]`` whose nonlinear flight, from the
    change's start to the next event's, does not diverge, keeps the safety distance and the tilt
    limit and saturates its rotors at most ``max_saturation``; ``binding``: what breaks 10 % shorter.

    Rules JSON Schema cannot state, each refused with a 422 naming its field: ``index`` names
    one of the body's ``formation_changes`` (0 … len − 1); the body keeps the scenario's own
    rules between fields (listed in its schema's description); ``time_limit`` counts any wait
    for a run slot or, on a first start, for the simulator's compile (the answer says so), and
    no check is flown past it (``converged`` false: the answer says what it did not check)."""
    sc = await read_scenario(request)
    since = time.perf_counter()  # (the wait for a slot counts against the time limit)
    async with runs.api_gate(request.app):
        result = await run_in_threadpool(runs.change_search, sc, index, max_saturation=max_saturation, time_limit=time_limit, since=since)
    return runs.change_dict(result)

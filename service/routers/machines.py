"""Machines: the presets and the registered ones; register a machine file."""

from __future__ import annotations

import re
import uuid

from fastapi import APIRouter, Depends, Request
from fastapi.responses import JSONResponse
from starlette.concurrency import run_in_threadpool

from postproc import machine as machine_mod
from postproc.errors import InputError

from .. import uploads
from ..deps import SETTINGS, STORE, authorized
from ..problems import Problem, from_input_error
from ..runner import PRESETS, machine_of, resolve_machine
from ..schemas import MachineDetail, MachineList, MachineSummary, problems

router = APIRouter(prefix="/api/v1/machines", tags=["machines"], dependencies=[Depends(authorized)])
TOML_TYPES = ("application/toml", "text/plain", "text/x-toml", "application/x-toml")


def machine_detail(name: str, source: str, m: machine_mod.Machine) -> MachineDetail:
    """A machine as the API shows it: its resolved spec and its TOML."""
    return MachineDetail(
        name=name,
        source=source,
        description=m.spec.description,
        spec=m.spec.model_dump(mode="json", exclude_none=True),
        toml=m.to_toml(),
    )


def content_type(request: Request) -> str:
    """The request's media type, without parameters, lower-case."""
    return request.headers.get("content-type", "").split(";")[0].strip().lower()


@router.get("", response_model=MachineList, responses=problems(401))
async def list_machines(store: STORE) -> MachineList:
    """The presets, then the registered machines."""
    out = [
        MachineSummary(name=n, source="preset", description=machine_of(n, None).spec.description)
        for n in sorted(PRESETS)
    ]
    for row in await run_in_threadpool(store.machines):
        spec = machine_of(row.name, row.toml).spec
        out.append(MachineSummary(name=row.name, source="registered", description=spec.description))
    return MachineList(machines=out)


@router.get("/{name}", response_model=MachineDetail, responses=problems(401, 404))
async def get_machine(name: str, store: STORE) -> MachineDetail:
    """One machine: its resolved spec (JSON) and its TOML."""
    source = "preset" if name in PRESETS else "registered"
    try:
        m = await run_in_threadpool(resolve_machine, store, name)
    except InputError:
        raise Problem(404, f"no machine {name!r}") from None
    return machine_detail(name, source, m)


@router.post(
    "",
    status_code=201,
    response_model=MachineDetail,
    responses={
        201: {"headers": {"Location": {"schema": {"type": "string"}, "description": "its URL"}}},
        **problems(400, 401, 409, 413, 415, 422),
    },
    openapi_extra={
        "requestBody": {
            "content": {
                **{t: {"schema": {"type": "string"}} for t in TOML_TYPES},
                "multipart/form-data": {
                    "schema": {
                        "type": "object",
                        "properties": {"machine": {"type": "string", "format": "binary"}},
                        "required": ["machine"],
                    }
                },
            },
            "required": True,
        }
    },
)
async def register_machine(request: Request, settings: SETTINGS, store: STORE) -> JSONResponse:
    """Register a machine file (TOML); it is validated, 422 names the field."""
    ctype = content_type(request)
    cap = settings.max_upload
    if ctype == "multipart/form-data":
        tmp = settings.programs / f".{uuid.uuid4().hex}.upload"
        try:
            await uploads.receive_multipart(
                request.headers["content-type"], request.stream(), tmp, cap, "machine"
            )
            raw = tmp.read_bytes()
        finally:
            tmp.unlink(missing_ok=True)
    elif ctype in TOML_TYPES:
        raw = await uploads.read_body(request.stream(), cap)
    else:
        raise Problem(415, "send the machine file as application/toml, text/plain or multipart")
    try:
        m = machine_mod.from_toml(raw.decode("utf-8"), "machine file")
    except UnicodeDecodeError:
        raise Problem(422, "machine file is not UTF-8 text") from None
    except InputError as exc:
        raise from_input_error(exc, 422, "Invalid machine file") from None
    for key, given in (
        ("tool.table", m.spec.tool.table),
        ("gcode.subroutine_path", m.spec.gcode.subroutine_path),
    ):
        if given:
            raise Problem(
                422,
                f"{key}: names files on the server, which a client may not: give the tool "
                "table as the job's tool_table option; subroutine folders are the server's "
                "--subroutine-path",
                "Invalid machine file",
                field=key,
            )
    name = m.name
    if name in PRESETS or not re.fullmatch(r"[A-Za-z0-9._-]{1,100}", name):
        raise Problem(
            409 if name in PRESETS else 422,
            f"machine name {name!r} is a preset or not a plain name (letters, digits, . _ -)",
            field="name",
        )
    if not await run_in_threadpool(store.add_machine, name, m.to_toml()):
        raise Problem(409, f"a machine named {name!r} is already registered", field="name")
    return JSONResponse(
        machine_detail(name, "registered", m).model_dump(mode="json"),
        status_code=201,
        headers={"Location": f"/api/v1/machines/{name}"},
    )

"""The API's models at the edge: what requests may hold and responses do (they are the
OpenAPI document's schemas), and the one job-status type the store uses too."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from postproc.errors import InputError
from postproc.gcode import tool_table_of
from postproc.motion.fixture import Fixture
from postproc.motion.trajectory import RATE_HZ

from .problems import Problem

JobStatus = Literal["queued", "running", "succeeded", "limits_violated", "failed", "cancelled"]
STATUSES: tuple[str, ...] = get_args(JobStatus)
TERMINAL: tuple[str, ...] = ("succeeded", "limits_violated", "failed", "cancelled")


class ProblemModel(BaseModel):
    """RFC 9457 problem details; G-code errors add ``line``, ``column`` and ``file``,
    option and machine-file errors ``field``, request validation ``errors``."""

    type: str = "about:blank"
    title: str
    status: int
    detail: str
    instance: str | None = None
    line: int | None = None
    column: int | None = None
    file: str | None = None
    field: str | None = None
    errors: list[dict[str, str]] | None = None


class MachineSummary(BaseModel):
    name: str
    source: Literal["preset", "registered"]
    description: str = ""


class MachineList(BaseModel):
    machines: list[MachineSummary]


class MachineDetail(MachineSummary):
    spec: dict[str, Any]
    toml: str


class ProgramInfo(BaseModel):
    name: str
    size: int
    lines: int


TOOL_TABLE_BYTES = 1 << 20
"""The longest tool table a job may carry (a thousand tools take some 50 kB)."""


class JobOptions(BaseModel):
    """A job's options, as form fields or query parameters (text) or stored (JSON)."""

    model_config = ConfigDict(extra="forbid")

    rate: float | None = Field(
        None, ge=RATE_HZ[0], le=RATE_HZ[1], description="sample rate in Hz (1 to 100000)"
    )
    fit_feed: bool = Field(False, description="accepted, a no-op: the planner fits feeds")
    strict: bool = Field(False, description="unknown M-codes are errors")
    fixture: list[float] | None = Field(
        None,
        min_length=3,
        max_length=4,
        description="where the program's zero sits on the plate: x, y, z mm (plate frame) "
        "and optionally c deg about its normal (docs/placement.md); as a form field or "
        "query parameter the text X,Y,Z[,C]",
    )
    place: bool = Field(
        False, description="search the placement first (hexapod place) and post there"
    )
    tool_table: str | None = Field(
        None,
        max_length=TOOL_TABLE_BYTES,
        description="a LinuxCNC tool table, as the text of a .tbl file (lengths in mm); "
        "default: none, every tool of length 0 (with a warning when one is used)",
    )
    max_blocks: int | None = Field(
        None,
        ge=1,
        description="the program's work budget beyond one pass, in units: a line run "
        "again 1 (5 the full way), a jump back 10, a move past a block's first 8 four "
        "(default and most: the server's cap)",
    )

    @field_validator("tool_table")
    @classmethod
    def _table(cls, v: str | None) -> str | None:
        if v is not None:
            try:
                tool_table_of(v, "tool_table")
            except InputError as exc:
                raise ValueError(f"line {exc.line}, column {exc.column}: {exc.message}") from None
        return v

    @field_validator("fixture", mode="before")
    @classmethod
    def _fixture_text(cls, v: Any) -> Any:
        if isinstance(v, str):
            try:
                return Fixture.parse(v, "fixture").as_list()
            except InputError as exc:
                raise ValueError(exc.message) from None
        return v

    @classmethod
    def from_fields(cls, fields: dict[str, str]) -> tuple[JobOptions, str]:
        """(options, machine) from text fields; 422 naming the field and the rule."""
        fields = dict(fields)
        machine = fields.pop("machine", "").strip()
        if not machine:
            raise Problem(
                422, "machine: required (a preset or registered machine name)", field="machine"
            )
        given = {k: v for k, v in fields.items() if v.strip() != ""}
        try:
            return cls.model_validate(given), machine
        except ValidationError as exc:
            e = exc.errors()[0]
            name = str(e["loc"][0]) if e["loc"] else ""
            if e["type"] == "extra_forbidden":
                known = ", ".join(["machine", *cls.model_fields])
                message = f"unknown option (known: {known})"
            elif e["type"] == "float_parsing":
                message = f"{given[name]!r} is not a number"
            elif e["type"] == "bool_parsing":
                message = f"{given[name]!r} is not a boolean"
            elif name == "rate":
                message = f"must be {RATE_HZ[0]:g} to {RATE_HZ[1]:g} Hz"
            else:
                message = e["msg"].removeprefix("Value error, ")
            raise Problem(422, f"{name}: {message}", field=name) from None


class Timings(BaseModel):
    queued_s: float | None = None
    run_s: float | None = None


class JobSummary(BaseModel):
    """A finished job's headline: what a list shows (the report is at its own route)."""

    fits: bool | None = None
    violations: int = 0
    warnings: int = 0
    duration_s: float | None = None
    samples: int | None = None


class JobModel(BaseModel):
    id: str
    status: JobStatus
    machine: str
    program: ProgramInfo
    options: JobOptions
    progress: float = Field(ge=0, le=1)
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    timings: Timings
    attempts: int
    error: dict[str, Any] | None = None
    report: dict[str, Any] | None = Field(
        None,
        description="the report (as the report route gives it); null in a list of jobs, "
        "which carries the summary",
    )
    summary: JobSummary | None = None
    links: dict[str, str]


class JobList(BaseModel):
    items: list[JobModel]
    total: int
    limit: int
    offset: int


def problems(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` for the problems a route answers with."""
    return {
        code: {"model": ProblemModel, "content": {"application/problem+json": {}}} for code in codes
    }

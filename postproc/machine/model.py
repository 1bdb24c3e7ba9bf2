"""The machine model: a hexapod bed described in a TOML file and validated on load.

A machine file states the joint layout, the actuator limits, the joint cone
limits, the home pose, the fixed tool tip and the controller cycle. Units are
in every key's name (``_mm``, ``_deg``, ``_mm_s``, ``_mm_s2``, ``_ms``).
``load(name_or_path)`` returns a resolved :class:`Machine` (numpy arrays, radians
nowhere); presets ship inside the package under ``postproc/machine/presets``.
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from ..errors import InputError

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Point = Annotated[list[Finite], Field(min_length=3, max_length=3)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class JointRing(_Strict):
    """Six joints: explicit points, or a ring (radius, six angles, height).

    ``joint_axis`` is the axis each joint's cone is measured from: ``normal``
    (the plate's own +z) or ``home`` (the leg direction at the home pose, as when
    the joints are mounted inclined along the legs).
    """

    joints_mm: list[Point] | None = None
    radius_mm: Positive | None = None
    angles_deg: list[Finite] | None = None
    z_mm: Finite = 0.0
    max_joint_angle_deg: Annotated[float, Field(gt=0, le=90, allow_inf_nan=False)]
    joint_axis: Literal["normal", "home"] = "normal"

    @field_validator("joints_mm")
    @classmethod
    def _six_points(cls, v: list[list[float]] | None) -> list[list[float]] | None:
        if v is not None and len(v) != 6:
            raise ValueError(f"needs exactly 6 points, got {len(v)}")
        return v

    @field_validator("angles_deg")
    @classmethod
    def _six_angles(cls, v: list[float] | None) -> list[float] | None:
        if v is not None and len(v) != 6:
            raise ValueError(f"needs exactly 6 angles, got {len(v)}")
        return v

    @model_validator(mode="after")
    def _one_form(self) -> JointRing:
        ring = self.radius_mm is not None or self.angles_deg is not None
        if self.joints_mm is not None and ring:
            raise ValueError("give either joints_mm or radius_mm + angles_deg, not both")
        if self.joints_mm is None and (self.radius_mm is None or self.angles_deg is None):
            raise ValueError("give joints_mm (six [x, y, z] points) or radius_mm and angles_deg")
        return self

    def points(self) -> NDArray[np.float64]:
        """The six joint centres (6, 3) in mm, in this ring's own frame."""
        if self.joints_mm is not None:
            return np.array(self.joints_mm, dtype=np.float64)
        a = np.radians(np.array(self.angles_deg, dtype=np.float64))
        r = float(self.radius_mm)  # type: ignore[arg-type]
        return np.column_stack([r * np.cos(a), r * np.sin(a), np.full(6, self.z_mm)])


class Legs(_Strict):
    """Actuator limits; a leg's length runs from retracted_mm to retracted_mm + stroke_mm."""

    retracted_mm: Positive
    stroke_mm: Positive
    max_speed_mm_s: Positive
    max_accel_mm_s2: Positive
    diameter_mm: Annotated[float, Field(ge=0, allow_inf_nan=False)]


class Home(_Strict):
    """The home pose: x, y, z in mm, roll, pitch, yaw in deg."""

    pose: Annotated[list[Finite], Field(min_length=6, max_length=6)]


class Tool(_Strict):
    """The fixed tool, in the base frame (mm).

    ``tip_mm`` is the controlled point with no tool length offset (G49): the gauge
    point on the tool's axis. ``axis`` is the unit direction the tool points, from
    its holder to its tip (default straight down: a spindle above the bed); a tool
    of length L puts its tip L further along it (docs/gcode.md). ``table`` is a
    LinuxCNC tool table (``.tbl``), relative to the machine file's folder.
    """

    tip_mm: Point
    axis: Point = [0.0, 0.0, -1.0]
    table: str | None = None

    @field_validator("axis")
    @classmethod
    def _unit_axis(cls, v: list[float]) -> list[float]:
        n = float(np.linalg.norm(v))
        if n < 1e-9:
            raise ValueError("the tool axis needs a direction: [0, 0, 0] has none")
        return [float(x) / n for x in v]


class GCode(_Strict):
    """How this machine's controller reads programs: ``subroutine_path`` lists the
    folders ``o<name> call`` looks in after the program's own (LinuxCNC's
    SUBROUTINE_PATH), relative to the machine file's folder."""

    subroutine_path: list[Annotated[str, Field(min_length=1)]] = []


class Control(_Strict):
    """Controller cycle and the near-singularity threshold."""

    cycle_ms: Annotated[float, Field(gt=0, le=1000, allow_inf_nan=False)] = 4.0
    max_condition: Annotated[float, Field(gt=1, allow_inf_nan=False)] = 100.0


class Motion(_Strict):
    """Limits of the planned tool path itself (the legs are checked separately).

    Linear rates in mm/min and mm/s²; rotary (A/B/C) rates in deg/min and deg/s².
    Accelerations are per axis, as LinuxCNC's ``MAX_ACCELERATION``.
    ``blend_tolerance_mm`` is the G64 path tolerance when a program gives no P:
    a blended corner stays that close to the programmed path.
    """

    rapid_mm_min: Positive = 3000.0
    max_feed_mm_min: Positive = 3000.0
    max_accel_mm_s2: Positive = 500.0
    rapid_deg_min: Positive = 1800.0
    max_accel_deg_s2: Positive = 180.0
    blend_tolerance_mm: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 0.01

    @model_validator(mode="before")
    @classmethod
    def _renamed(cls, data: Any) -> Any:
        if isinstance(data, dict) and "junction_deviation_mm" in data:
            raise ValueError(
                "junction_deviation_mm was replaced by blend_tolerance_mm (the G64 path "
                "tolerance in mm: corners are now blended within it, see docs/post.md)"
            )
        return data


Range = Annotated[list[Finite], Field(min_length=2, max_length=2)]


class Placement(_Strict):
    """Where ``hexapod place`` may put the program's zero: [low, high] in mm (x, y, z,
    plate frame) and deg (c, about the plate's normal); unset ones use the defaults
    of docs/placement.md."""

    x_range: Range | None = None
    y_range: Range | None = None
    z_range: Range | None = None
    c_range: Range | None = None

    @model_validator(mode="after")
    def _ordered(self) -> Placement:
        for name in ("x_range", "y_range", "z_range", "c_range"):
            r = getattr(self, name)
            if r is not None and r[0] > r[1]:
                raise ValueError(f"{name}: low {r[0]:g} is above high {r[1]:g}")
        return self


class MachineSpec(_Strict):
    """The schema of a machine file, key for key."""

    name: Annotated[str, Field(min_length=1, max_length=200)]
    description: str = ""
    base: JointRing
    plate: JointRing
    legs: Legs
    home: Home
    tool: Tool
    control: Control = Control()
    motion: Motion = Motion()
    placement: Placement = Placement()
    gcode: GCode = GCode()


@dataclass(frozen=True, eq=False)
class Machine:
    """A resolved machine: arrays ready for the kinematics, mm and deg throughout.

    ``base_joints`` (6, 3) are in the base frame, ``plate_joints`` (6, 3) in the
    top-plate frame; leg i joins ``base_joints[i]`` to ``plate_joints[i]``.
    ``base_axes`` / ``plate_axes`` (6, 3) are the unit cone axes of the joints,
    each in its own frame. ``home_rotation`` (3, 3) is R of the home pose.
    ``tool_frame`` (3, 3) turns a tool offset (LinuxCNC's X, Y, Z, the tool along
    −Z) into the base frame: its third column is −``tool.axis``. ``folder`` is where
    the machine file's relative paths start (None for presets and text).
    """

    spec: MachineSpec
    base_joints: NDArray[np.float64]
    plate_joints: NDArray[np.float64]
    base_axes: NDArray[np.float64]
    plate_axes: NDArray[np.float64]
    home: NDArray[np.float64]
    tool_tip: NDArray[np.float64]
    home_rotation: NDArray[np.float64]
    tool_frame: NDArray[np.float64]
    folder: Path | None = None

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def retracted(self) -> float:
        return self.spec.legs.retracted_mm

    @property
    def stroke(self) -> float:
        return self.spec.legs.stroke_mm

    @property
    def min_length(self) -> float:
        return self.spec.legs.retracted_mm

    @property
    def max_length(self) -> float:
        return self.spec.legs.retracted_mm + self.spec.legs.stroke_mm

    @property
    def cycle_s(self) -> float:
        return self.spec.control.cycle_ms / 1000.0

    def tip_at(self, offset: NDArray[np.float64]) -> NDArray[np.float64]:
        """The tool tip (3,) in the base frame under a tool offset (3,), mm: the gauge
        point moved by the offset, turned into the base frame (a length L along the
        tool's axis)."""
        return self.tool_tip - self.tool_frame @ np.asarray(offset, dtype=np.float64)

    @property
    def tool_table(self) -> Path | None:
        """The machine file's tool table, if it names one."""
        t = self.spec.tool.table
        return None if t is None else self._resolve_path(t)

    @property
    def subroutine_path(self) -> tuple[Path, ...]:
        """The machine file's subroutine folders."""
        return tuple(self._resolve_path(d) for d in self.spec.gcode.subroutine_path)

    def _resolve_path(self, name: str) -> Path:
        p = Path(name).expanduser()
        return p if p.is_absolute() or self.folder is None else self.folder / p

    @property
    def characteristic_length(self) -> float:
        """Mean plate-joint radius (mm): scales rotations to lengths in the condition number."""
        return float(np.mean(np.linalg.norm(self.plate_joints[:, :2], axis=1)))

    def to_toml(self) -> str:
        """The machine as a TOML file with every default filled in and joints explicit."""
        data = self.spec.model_dump(exclude_none=True)
        for ring, pts in (("base", self.base_joints), ("plate", self.plate_joints)):
            for key in ("radius_mm", "angles_deg", "z_mm"):
                data[ring].pop(key, None)
            data[ring]["joints_mm"] = [[float(v) for v in p] for p in pts]
        if not data["description"]:
            data.pop("description")
        if not data.get("placement"):
            data.pop("placement", None)
        if not data["gcode"]["subroutine_path"]:
            data.pop("gcode")
        return _dump_toml(data)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(float(v))
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # a JSON string is a TOML basic string
    if v and isinstance(v[0], list):
        return "[\n" + "".join(f"    {_toml_value(x)},\n" for x in v) + "]"
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


def _dump_toml(data: dict[str, Any]) -> str:
    """TOML text of a two-level machine dict (top-level keys, then one table per section)."""
    lines = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for section, table in data.items():
        if isinstance(table, dict):
            lines += ["", f"[{section}]"] + [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def tool_frame(axis: NDArray[np.float64]) -> NDArray[np.float64]:
    """The rotation that takes −z to the unit ``axis`` by the shortest turn (a half
    turn about x when the axis points straight up)."""
    down = np.array([0.0, 0.0, -1.0])
    v = np.cross(down, axis)
    c = float(down @ axis)
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def _resolve(spec: MachineSpec, source: str, folder: Path | None = None) -> Machine:
    from .rotation import matrix_from_rpy

    base = spec.base.points()
    plate = spec.plate.points()
    home = np.array(spec.home.pose, dtype=np.float64)
    R_home = matrix_from_rpy(home[3:])
    legs_home = home[:3] + plate @ R_home.T - base
    if np.any(np.linalg.norm(legs_home, axis=1) < 1e-6):
        raise InputError("a leg has zero length at the home pose", source, field="home.pose")
    z = np.tile([0.0, 0.0, 1.0], (6, 1))
    base_axes = _unit(legs_home) if spec.base.joint_axis == "home" else z
    plate_axes = _unit(legs_home @ R_home) if spec.plate.joint_axis == "home" else z
    return Machine(
        spec=spec,
        base_joints=base,
        plate_joints=plate,
        base_axes=base_axes,
        plate_axes=plate_axes,
        home=home,
        tool_tip=np.array(spec.tool.tip_mm, dtype=np.float64),
        home_rotation=R_home,
        tool_frame=tool_frame(np.array(spec.tool.axis, dtype=np.float64)),
        folder=folder,
    )


def _field_path(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def from_dict(
    data: dict[str, Any], source: str = "<machine>", folder: Path | None = None
) -> Machine:
    """Validate a parsed machine file and resolve it; InputError names field and rule.
    ``folder`` is where its relative paths (tool table, subroutines) start."""
    try:
        spec = MachineSpec.model_validate(data)
    except ValidationError as exc:
        # An unknown key is usually a misspelt one, which also explains a "missing" key: first.
        errors = sorted(exc.errors(), key=lambda e: e["type"] != "extra_forbidden")
        texts = [
            (_field_path(e["loc"]), "unknown key (check its spelling and units suffix)")
            if e["type"] == "extra_forbidden"
            else (_field_path(e["loc"]), e["msg"])
            for e in errors
        ]
        field, msg = texts[0]
        if len(texts) > 1:
            msg += "; also " + "; ".join(f"{f}: {m}" for f, m in texts[1:])
        raise InputError(msg, source, field=field) from None
    return _resolve(spec, source, folder)


def from_toml(text: str, source: str = "<machine>", folder: Path | None = None) -> Machine:
    """Parse and validate machine-file text (relative paths from ``folder``)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        line, col = _toml_position(str(exc))
        raise InputError(f"invalid TOML: {exc}", source, line=line, column=col) from None
    return from_dict(data, source, folder)


def _toml_position(msg: str) -> tuple[int | None, int | None]:
    import re

    m = re.search(r"line (\d+), column (\d+)", msg)
    return (int(m.group(1)), int(m.group(2))) if m else (None, None)


def presets() -> list[str]:
    """Names of the machine files shipped in the package."""
    folder = resources.files("postproc.machine") / "presets"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load(name_or_path: str | Path) -> Machine:
    """A machine by preset name (``paper``) or by path to a TOML machine file."""
    name = str(name_or_path)
    path = Path(name)
    if name in presets() and not path.exists():
        ref = resources.files("postproc.machine") / "presets" / f"{name}.toml"
        return from_toml(ref.read_text(encoding="utf-8"), f"preset:{name}")
    if not path.is_file():
        known = ", ".join(presets())
        raise InputError(f"no such machine file or preset (presets: {known})", name)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read machine file: {exc}", name) from None
    return from_toml(text, name, path.resolve().parent)

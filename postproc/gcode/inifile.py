"""What the interpreter takes from a LinuxCNC INI file: the subroutine path and, where
``[RS274NGC] INI_VARS`` is on, every value as ``#<_ini[section]name>``.

LinuxCNC looks INI parameters up by section and name in capitals, so
``#<_ini[vars]toolchange_x>`` reads ``TOOLCHANGE_X`` of ``[VARS]``; a value that is no
number is not found. ``SUBROUTINE_PATH`` folders are relative to the INI file's folder
here (LinuxCNC takes them from its working directory, which is the configuration's).
"""

from __future__ import annotations

import configparser
import os
from dataclasses import dataclass, field
from pathlib import Path

from .errors import GCodeError


@dataclass(frozen=True)
class IniSettings:
    """``variables`` maps ``_ini[SECTION]NAME`` (capitals) to its value, or is None when
    the INI file does not turn INI_VARS on; ``subroutine_path`` lists its folders."""

    source: str
    variables: dict[str, float] | None = None
    subroutine_path: tuple[Path, ...] = field(default_factory=tuple)


def read_ini(path: str | os.PathLike[str]) -> IniSettings:
    """The interpreter's settings from a LinuxCNC INI file (errors name the file)."""
    source = str(path)
    cfg = configparser.ConfigParser(
        strict=False, interpolation=None, comment_prefixes=("#", ";"), inline_comment_prefixes=None
    )
    cfg.optionxform = str.upper  # type: ignore[assignment,method-assign]
    try:
        with open(path, encoding="utf-8") as f:
            cfg.read_file(f)
    except (OSError, UnicodeDecodeError, configparser.Error) as exc:
        raise GCodeError(f"cannot read INI file: {exc}", source) from None
    sections = {s.upper(): s for s in cfg.sections()}
    rs = sections.get("RS274NGC")
    folder = Path(path).resolve().parent
    sub = cfg.get(rs, "SUBROUTINE_PATH", fallback="") if rs else ""
    folders = tuple(folder / d for d in sub.split(":") if d.strip())
    variables = None
    if rs is not None and _number(cfg.get(rs, "INI_VARS", fallback="0")):
        variables = {}
        for upper, name in sections.items():
            for key, text in cfg.items(name):
                value = _number(text)
                if value is not None:
                    variables[f"_ini[{upper}]{key}"] = value
    return IniSettings(source, variables, folders)


def _number(text: str) -> float | None:
    try:
        return float(text.split()[0]) if text.split() else None
    except ValueError:
        return None

"""The options several commands share: the CAN bus (parsed into a :class:`BusConfig`),
``--fixture X,Y,Z[,C]`` (parsed into a :class:`Fixture`) and how G-code is read (into
the pipeline's options)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..canbus.bus import BusConfig, resolve
from ..errors import InputError
from ..gcode.budget import MAX_WORK

if TYPE_CHECKING:
    from ..motion.fixture import Fixture


def add_bus_arguments(p: argparse.ArgumentParser) -> None:
    """``--interface``, ``--channel``, ``--bitrate``, ``--bus-option KEY=VALUE``."""
    g = p.add_argument_group("CAN bus (python-can; also CAN_INTERFACE, CAN_CHANNEL, can.conf)")
    g.add_argument("--interface", "-i", help="virtual (default), socketcan, socketcand, ...")
    g.add_argument("--channel", "-c", help="e.g. vcan0, can0 (virtual: any name)")
    g.add_argument("--bitrate", type=int, help="bit/s, for adapters that need it")
    g.add_argument(
        "--bus-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="any other python-can option, e.g. host=127.0.0.1 port=29536",
    )


def bus_config_of(args: argparse.Namespace, channel: str | None = None) -> BusConfig:
    """The bus the options name; ``channel`` is the default when none is given."""
    options = {}
    for item in args.bus_option or []:
        if "=" not in item:
            raise InputError(f"--bus-option {item!r}: expected KEY=VALUE", "--bus-option")
        key, value = item.split("=", 1)
        options[key.strip()] = int(value) if value.strip().isdigit() else value.strip()
    return resolve(args.interface, args.channel or channel, args.bitrate, options)


def add_fixture_argument(p: argparse.ArgumentParser) -> None:
    """``--fixture X,Y,Z[,C]`` (shared by post, stream and hil)."""
    p.add_argument(
        "--fixture",
        metavar="X,Y,Z[,C]",
        help="where the program's zero sits on the plate (mm, plate frame; C deg about its "
        "normal), after the program's own offsets; see `hexapod place` (default: 0,0,0)",
    )


def fixture_of(args: argparse.Namespace) -> Fixture:
    """The parsed ``--fixture`` (the identity when not given)."""
    from ..motion.fixture import Fixture

    return Fixture.parse(args.fixture) if args.fixture else Fixture()


def add_gcode_arguments(p: argparse.ArgumentParser, var_out: bool = True) -> None:
    """How the program is read: ``--strict``, ``--block-delete``, ``--var``, ``--var-out``
    (unless the command has its own), ``--tool-table``, ``--subroutine-path``,
    ``--max-blocks``."""
    g = p.add_argument_group("G-code (read as LinuxCNC reads it; docs/gcode.md)")
    g.add_argument("--strict", action="store_true", help="unknown M-codes are errors")
    g.add_argument("--block-delete", action="store_true", help="skip lines starting with '/'")
    g.add_argument("--var", metavar="FILE", help="LinuxCNC parameter file the program starts from")
    if var_out:
        g.add_argument(
            "--var-out",
            metavar="FILE",
            help="write the parameters there when the program has run to its end, as "
            "LinuxCNC persists them (those --var lists and the required ones)",
        )
    g.add_argument(
        "--tool-table",
        metavar="FILE",
        help="LinuxCNC tool table (.tbl, lengths in mm); default: the machine file's "
        "[tool] table, else none (every tool of length 0, with a warning)",
    )
    g.add_argument(
        "--subroutine-path",
        metavar="DIR[:DIR]",
        help="folders o<name> call looks in for name.ngc after the program's own "
        "(LinuxCNC's SUBROUTINE_PATH), before the machine file's",
    )
    g.add_argument(
        "--ini",
        metavar="FILE",
        help="a LinuxCNC INI file: its [RS274NGC] SUBROUTINE_PATH (after --subroutine-path) "
        "and, with INI_VARS on, its values as #<_ini[section]name>",
    )
    g.add_argument(
        "--max-blocks",
        type=int,
        metavar="N",
        default=MAX_WORK,
        help=f"the work budget beyond one pass over the program (default {MAX_WORK:,} "
        "units): lines run again in loops and calls, jumps back, and moves a block makes "
        "beyond its first eight; a program that never ends stops there with an error at "
        "its line",
    )


def folders_of(text: str | None, option: str = "--subroutine-path") -> tuple[Path, ...]:
    """The folders a ``DIR[:DIR]`` option names (``os.pathsep`` between), each checked."""
    folders = tuple(Path(d) for d in (text or "").split(os.pathsep) if d)
    for d in folders:
        if not d.is_dir():
            raise InputError(f"no such folder: {d}", option)
    return folders


def gcode_options_of(args: argparse.Namespace) -> dict[str, Any]:
    """The :class:`~postproc.pipeline.Options` fields the G-code arguments set, read and
    checked (the tool table and parameter file parsed, the folders found)."""
    from ..gcode import read_tool_table, read_var_file
    from ..gcode.inifile import read_ini

    if args.max_blocks < 1:
        raise InputError("--max-blocks must be at least 1", "--max-blocks")
    folders = tuple(map(str, folders_of(args.subroutine_path)))
    var_out = getattr(args, "var_out", None)
    if var_out and not Path(var_out).resolve().parent.is_dir():
        raise InputError("output folder does not exist", var_out)
    if var_out and Path(var_out).is_dir():
        raise InputError("is a folder: --var-out names the parameter file to write", var_out)
    return {
        "strict": args.strict,
        "block_delete": args.block_delete,
        "parameters": read_var_file(args.var) if args.var else None,
        "var_in": args.var,
        "var_out": var_out,
        "tools": read_tool_table(args.tool_table) if args.tool_table else None,
        "subroutine_path": folders,
        "max_blocks": args.max_blocks,
        "ini": read_ini(args.ini) if args.ini else None,
    }

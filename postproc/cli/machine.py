"""``hexapod machine list|show|check``: the shipped presets, a resolved machine, a file checked."""

from __future__ import annotations

import argparse
import sys

from ..errors import InputError


def register_machine(sub: argparse._SubParsersAction) -> None:
    """``hexapod machine show|check|list``."""
    p = sub.add_parser("machine", help="show, check or list machine files")
    msub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    show = msub.add_parser("show", help="print a resolved machine (preset or file) as TOML")
    show.add_argument("name", metavar="NAME|FILE")
    show.set_defaults(func=_machine_show)
    check = msub.add_parser("check", help="validate a machine file (exit 2 when invalid)")
    check.add_argument("name", metavar="FILE")
    check.set_defaults(func=_machine_check)
    lst = msub.add_parser("list", help="list the presets shipped with the package")
    lst.set_defaults(func=_machine_list)


def _machine_show(args: argparse.Namespace) -> int:
    from .. import machine as machine_mod

    sys.stdout.write(machine_mod.load(args.name).to_toml())
    return 0


def _machine_check(args: argparse.Namespace) -> int:
    from .. import machine as machine_mod
    from ..checks.home import home_report
    from ..machine import kinematics as kin

    m = machine_mod.load(args.name)
    problems = home_report(m)
    if problems:
        for field, msg in problems:
            print(InputError(msg, args.name, field=field), file=sys.stderr)
        return 2
    lengths = kin.inverse(m, m.home)[0]
    cond = kin.condition(m, m.home)[0]
    print(
        f"{args.name}: ok: machine {m.name!r}, legs {m.min_length:g}..{m.max_length:g} mm, "
        f"home legs {lengths.min():.3f}..{lengths.max():.3f} mm, home condition {cond:.3f}"
    )
    return 0


def _machine_list(args: argparse.Namespace) -> int:
    from .. import machine as machine_mod

    for name in machine_mod.presets():
        print(f"{name}\t{machine_mod.load(name).spec.description}")
    return 0

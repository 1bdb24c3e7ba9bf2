"""Tracking error of the two drive loops on the same programs, in the HIL (lockstep).

Run: python benchmarks/hil.py [PROGRAM ...]
Without programs: the shipped demo and, where LinuxCNC's examples are installed,
its 3-axis 3dtest.ngc and arcspiral.ngc. For each: RMS and max position error
under the paper's loop and the servo drive, their ratio, the floor that the bus's
1 µm counts put under the measurement, and the wall time of each run.
"""

from __future__ import annotations

import os
import sys
import time
import uuid
from pathlib import Path

# benchmarks/can.py is named like python-can's package: keep this folder off the path
_here = os.path.dirname(os.path.abspath(__file__))
sys.path = [p for p in sys.path if os.path.abspath(p or ".") != _here]

from hil_sim.actuator import Loop  # noqa: E402
from hil_sim.drive import DriveConfig  # noqa: E402
from hil_sim.hil import HilConfig, run_hil  # noqa: E402
from hil_sim.servo import ServoLoop  # noqa: E402
from postproc import machine as machine_mod  # noqa: E402
from postproc.canbus.bus import resolve  # noqa: E402
from postproc.cli.post import DEMO  # noqa: E402

EXAMPLES = Path("/usr/share/linuxcnc/ncfiles")


def main() -> None:
    programs = [Path(a) for a in sys.argv[1:]] or [
        DEMO,
        *(p for p in (EXAMPLES / "3dtest.ngc", EXAMPLES / "arcspiral.ngc") if p.exists()),
    ]
    m = machine_mod.load("paper")
    print("program: servo rms/max µm | paper rms/max µm | paper/servo | floor rms µm | wall s")
    for program in programs:
        runs, walls = {}, {}
        for name, loop in (("servo", ServoLoop()), ("paper", Loop())):
            cfg = HilConfig(
                program=str(program),
                machine=m,
                bus=resolve("virtual", f"bench-hil-{uuid.uuid4().hex[:6]}"),
                drives=DriveConfig(loop=loop),
            )
            t = time.perf_counter()
            runs[name] = run_hil(cfg).result
            walls[name] = time.perf_counter() - t
        s, p = runs["servo"], runs["paper"]
        print(
            f"{program.name}: {s['rms_position_error_um']:.2f}/{s['max_position_error_um']:.1f}"
            f" | {p['rms_position_error_um']:,.0f}/{p['max_position_error_um']:,.0f}"
            f" | {p['rms_position_error_um'] / s['rms_position_error_um']:,.0f}x"
            f" | {s['resolution_floor_rms_um']:.2f}"
            f" | servo {walls['servo']:.1f}, paper {walls['paper']:.1f}"
            f" ({s['cycles']:,} cycles)"
        )


if __name__ == "__main__":
    main()

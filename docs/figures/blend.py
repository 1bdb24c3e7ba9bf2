"""Draws docs/figures/blend.png: a blended G64 corner and the legs' speed and acceleration.

Run: python docs/figures/blend.py
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from postproc import machine
from postproc.gcode import parse_text
from postproc.machine import posemap
from postproc.motion.trajectory import Planner
from postproc.pipeline import map_block

PROGRAM = "G64 P0.05\nG1 X20 F1800\nG1 X20 Y20 A10\nG1 X0 Y20\n"
SLOW_LEGS = {"max_speed_mm_s": 12.0, "max_accel_mm_s2": 150.0}
"""The paper bed with slow legs, so that the legs' limits shape the motion."""


def main() -> None:
    import tomllib
    from importlib import resources

    data = tomllib.loads(
        (resources.files("postproc.machine") / "presets" / "paper.toml").read_text()
    )
    data["legs"].update(SLOW_LEGS)
    m = machine.from_dict(data, "paper, slow legs")
    start = posemap.home_position(m)
    planner = Planner(m, rate_hz=1000, start=start)
    blocks = list(planner.samples(parse_text(PROGRAM, position=start)))
    t = np.concatenate([b.t for b in blocks])
    pos = np.concatenate([b.pos for b in blocks])
    lengths = map_block(m, pos)[2]
    v = np.diff(lengths, axis=1) / planner.dt
    a = np.diff(lengths, 2, axis=1) / planner.dt**2
    fig, (ax0, ax1, ax2) = plt.subplots(3, 1, figsize=(8, 10), height_ratios=[1.3, 1, 1])
    ax0.plot([0, 20, 20], [0, 0, 20], "k--", lw=1, label="programmed")
    ax0.plot(pos[:, 0], pos[:, 1], "C0", lw=2, label="planned (G64 P0.05)")
    ax0.set_xlim(19.0, 20.2)
    ax0.set_ylim(-0.2, 1.0)
    ax0.set_aspect("equal")
    ax0.set_xlabel("x (mm)")
    ax0.set_ylabel("y (mm)")
    ax0.set_title("The corner at X20 Y0 (G64 P0.05): a curvature-continuous blend")
    ax0.legend(loc="upper left")
    for i in range(6):
        ax1.plot(t[1:], v[i], lw=1, label=f"leg {i + 1}")
        ax2.plot(t[2:], a[i], lw=1)
    lim = m.spec.legs
    ax1.axhline(lim.max_speed_mm_s, color="r", ls=":", label="limit")
    ax1.axhline(-lim.max_speed_mm_s, color="r", ls=":")
    ax2.axhline(lim.max_accel_mm_s2, color="r", ls=":")
    ax2.axhline(-lim.max_accel_mm_s2, color="r", ls=":")
    ax1.set_ylabel("leg speed (mm/s)")
    ax1.set_ylim(-1.3 * lim.max_speed_mm_s, 1.3 * lim.max_speed_mm_s)
    ax1.legend(ncol=4, fontsize=8)
    ax2.set_ylabel("leg acceleration (mm/s²)")
    ax2.set_ylim(-1.3 * lim.max_accel_mm_s2, 1.3 * lim.max_accel_mm_s2)
    ax2.set_xlabel(
        "t (s): differences of consecutive 1 kHz setpoints; the paper bed with legs of "
        f"{lim.max_speed_mm_s:g} mm/s and {lim.max_accel_mm_s2:g} mm/s²"
    )
    fig.tight_layout()
    out = Path(__file__).with_suffix(".png")
    fig.savefig(out, dpi=90)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()

"""Draws docs/figures/tools.png: two tools of different lengths on the paper bed, and
where the plate stands for each to cut the same point of the part.

Run: python docs/figures/tools.py
The poses are the pipeline's own: the program cuts the point (0, 0, 40) of the part
with T1 (10 mm) and then with T2 (35 mm); side view, x to the right, z up.
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from postproc import machine
from postproc.gcode import tool_table_of
from postproc.machine import kinematics as kin
from postproc.pipeline import Job, Options

PROGRAM = """G21 G90
T1 M6
G43 H1
G0 X0 Y0 Z40
T2 M6
G43 H2
G0 X0 Y0 Z40
M2
"""
TABLE = "T1 P1 Z10\nT2 P2 Z35\n"


def main() -> None:
    m = machine.load("paper")
    job = Job(PROGRAM, m, Options(tools=tool_table_of(TABLE)), text=True)
    frames = list(job.frames())
    line = np.concatenate([f.line for f in frames])
    assert line[-1] == 8  # the end: T2 cutting
    pose = np.concatenate([f.pose for f in frames])
    at = [0, len(line) - 1]  # T1 needs no move (the part point is at its tip from home)
    tip = np.array([m.tip_at([0.0, 0.0, 10.0]), m.tip_at([0.0, 0.0, 35.0])])
    assert np.allclose(tip[:, 2] - pose[at, 2], 40.0)  # the part point z 40 on each tip
    fig, ax = plt.subplots(figsize=(8.0, 4.8))
    gauge = m.tool_tip
    ax.add_patch(plt.Rectangle((-15, gauge[2]), 30, 40, color="0.6"))
    ax.text(0, gauge[2] + 20, "spindle\n(fixed)", ha="center", va="center", fontsize=8)
    ax.plot([-150, 60], [gauge[2], gauge[2]], ":", color="0.3", lw=0.8)
    ax.text(-148, gauge[2] + 2, "gauge point: tool.tip_mm, no tool offset (G49)", fontsize=8)
    colours = ("tab:blue", "tab:orange")
    for k, (i, name, length) in enumerate(zip(at, ("T1", "T2"), (10, 35), strict=True)):
        c = colours[k]
        x0 = -5 + 10 * k
        z = pose[i, 2]
        ax.plot([x0, x0], [gauge[2], tip[k, 2]], color=c, lw=4, solid_capstyle="butt")
        ax.plot([-150, 60], [tip[k, 2], tip[k, 2]], ":", color=c, lw=0.8)
        ax.text(-148, tip[k, 2] + 2, f"{name} tip, L = {length} mm", color=c, fontsize=8)
        ax.plot([-110 + 130 * k - 40, -110 + 130 * k + 40], [z, z], color=c, lw=4)
        ax.add_patch(plt.Rectangle((-110 + 130 * k - 25, z), 50, tip[k, 2] - z,
                                   fill=False, ec=c, lw=1.2, hatch="//"))  # fmt: skip
        lengths = kin.leg_lengths(m, np.array([[1.0, 0, 0, 0, 1, 0, 0, 0, 1, *pose[i, :3]]]).T)
        ax.text(-110 + 130 * k, z - 12,
                f"plate with {name}: z = {z:.0f} mm\nlegs {lengths.min():.1f} mm",
                color=c, ha="center", va="top", fontsize=8)  # fmt: skip
    ax.annotate("", xy=(80, pose[at[1], 2]), xytext=(80, pose[at[0], 2]),
                arrowprops={"arrowstyle": "->"})  # fmt: skip
    ax.text(84, (pose[at[0], 2] + pose[at[1], 2]) / 2,
            "the plate moves 25 mm\nalong the tool axis:\nthe part's top (hatched)\n"
            "meets each tip", va="center", fontsize=8)  # fmt: skip
    ax.set_xlim(-160, 160)
    ax.set_ylim(370, gauge[2] + 45)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm; the two beds drawn side by side)")
    ax.set_ylabel("z (mm, base frame)")
    ax.set_title("One part point, two tools: where the plate stands for each")
    fig.tight_layout()
    out = Path(__file__).with_suffix(".png")
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()

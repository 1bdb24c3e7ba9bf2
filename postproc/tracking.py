"""Tracking error in pose space: commanded poses against the poses of the actual lengths.

Forward kinematics turns the lengths the drives report back into poses; the
error is the plate origin's distance (µm) and the angle of R_cmdᵀ·R_act (deg),
kept overall and per G-code line, with a thinned trace for plots.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable

import numpy as np

from . import kinematics as kin
from .rotation import matrix_from_rpy

PLOT_POINTS = 20_000


class Tracker:
    """Running tracking-error statistics, per line, and a thinned trace for the plot."""

    def __init__(self, machine) -> None:
        self.m = machine
        self.n = 0
        self.sum_pos2 = 0.0
        self.max_pos = 0.0
        self.sum_ang2 = 0.0
        self.max_ang = 0.0
        self.unconverged = 0
        self.lines: dict[int, list[float]] = {}  # line -> [count, sum pos², max pos, max ang]
        self.trace: list[np.ndarray] = []
        self.every = 1

    def add(
        self,
        t: np.ndarray,
        line: np.ndarray,
        pose_cmd: np.ndarray,
        lengths_act: np.ndarray,
    ) -> None:
        """Fold in one block: times, source lines, commanded poses, actual lengths (n, 6)."""
        fk = kin.forward(self.m, lengths_act, guess=pose_cmd)
        ok = fk.converged
        self.unconverged += int((~ok).sum())
        act = np.where(ok[:, None], fk.poses, pose_cmd)
        pos = np.linalg.norm(act[:, :3] - pose_cmd[:, :3], axis=1) * 1000.0
        Rc, Ra = matrix_from_rpy(pose_cmd[:, 3:]), matrix_from_rpy(act[:, 3:])
        cos = (np.einsum("nji,nji->n", Rc, Ra) - 1.0) / 2.0
        ang = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
        self.n += len(t)
        self.sum_pos2 += float(pos @ pos)
        self.sum_ang2 += float(ang @ ang)
        self.max_pos = max(self.max_pos, float(pos.max()))
        self.max_ang = max(self.max_ang, float(ang.max()))
        ids, inv = np.unique(line, return_inverse=True)  # one pass, however many lines
        count = np.bincount(inv, minlength=len(ids))
        sum2 = np.bincount(inv, weights=pos * pos, minlength=len(ids))
        worst_pos, worst_ang = np.zeros(len(ids)), np.zeros(len(ids))
        np.maximum.at(worst_pos, inv, pos)
        np.maximum.at(worst_ang, inv, ang)
        for li, c, s2, wp, wa in zip(
            ids.tolist(),
            count.tolist(),
            sum2.tolist(),
            worst_pos.tolist(),
            worst_ang.tolist(),
            strict=True,
        ):
            rec = self.lines.setdefault(li, [0, 0.0, 0.0, 0.0])
            rec[0] += c
            rec[1] += s2
            rec[2] = max(rec[2], wp)
            rec[3] = max(rec[3], wa)
        self.trace.append(np.column_stack([t, pose_cmd[:, :3], act[:, :3]])[:: self.every])
        if sum(len(x) for x in self.trace) > 2 * PLOT_POINTS:
            merged = np.concatenate(self.trace)[::2]
            self.trace = [merged]
            self.every *= 2

    def report(self) -> dict:
        """The figures so far: max and RMS errors overall, and per line (worst first)."""
        per_line = sorted(
            (
                {
                    "line": li,
                    "max_position_error_um": r[2],
                    "rms_position_error_um": (r[1] / r[0]) ** 0.5,
                    "max_orientation_error_deg": r[3],
                }
                for li, r in self.lines.items()
            ),
            key=lambda d: -d["max_position_error_um"],
        )
        n = max(self.n, 1)
        return {
            "max_position_error_um": self.max_pos,
            "rms_position_error_um": (self.sum_pos2 / n) ** 0.5,
            "max_orientation_error_deg": self.max_ang,
            "rms_orientation_error_deg": (self.sum_ang2 / n) ** 0.5,
            "fk_unconverged": self.unconverged,
            "per_line": per_line,
        }


def stream_tracked(master, frames: Iterable, tracker: Tracker):
    """Stream pipeline frames through ``master`` while ``tracker`` compares every cycle's
    reported lengths with the frame's commanded pose; returns the cycle statistics."""
    commanded: deque = deque()

    def drain() -> None:
        actual = master.take_actual()
        while len(actual) and commanded:
            f = commanded[0]
            k = min(len(actual), len(f.t))
            tracker.add(f.t[:k], f.line[:k], f.pose[:k], actual[:k])
            actual = actual[k:]
            if k == len(f.t):
                commanded.popleft()
            else:
                commanded[0] = type(f)(*(a[k:] for a in f))

    def feed():
        for frame in frames:
            commanded.append(frame)
            yield frame.lengths
            drain()

    stats = master.stream(feed(), record=True)
    drain()
    return stats

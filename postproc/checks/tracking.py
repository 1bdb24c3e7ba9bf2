"""Tracking error in pose space: commanded poses against the poses of the actual lengths.

Forward kinematics turns the lengths the drives report back into poses; the
error is the plate origin's distance (µm) and the angle of R_cmdᵀ·R_act (deg),
kept overall and per G-code line, with a thinned trace for plots. Each sample's
pose is compared with the lengths reported when that sample was due: a setpoint
sent for cycle k is due ``answer_delay`` cycles later (one, in CiA 402 CSP), so
the whole trajectory's fixed transport delay is not counted as error.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..machine import kinematics as kin
from ..machine.rotation import matrix_from_rpy

PLOT_POINTS = 20_000


class Tracker:
    """Running tracking-error statistics, per line, and a thinned trace for the plot."""

    def __init__(self, machine, resolution_mm: float | None = None) -> None:
        self.m = machine
        self.resolution = resolution_mm
        """With it, also the error that commanded lengths rounded to this step give
        alone: the floor that the position resolution puts under any measurement."""
        self.floor_sum2 = 0.0
        self.floor_max = 0.0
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
        lengths_cmd: np.ndarray | None = None,
    ) -> None:
        """Fold in one block: times, source lines, commanded poses, actual lengths (n, 6),
        and the commanded lengths (for the resolution floor)."""
        act = self._poses(lengths_act, pose_cmd)
        pos = np.linalg.norm(act[:, :3] - pose_cmd[:, :3], axis=1) * 1000.0
        if self.resolution and lengths_cmd is not None:
            step = self.resolution
            rounded = self.m.retracted + np.rint((lengths_cmd - self.m.retracted) / step) * step
            floor = np.linalg.norm(self._poses(rounded, pose_cmd)[:, :3] - pose_cmd[:, :3], axis=1)
            self.floor_sum2 += float(floor @ floor) * 1e6
            self.floor_max = max(self.floor_max, float(floor.max()) * 1000.0)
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

    def _poses(self, lengths: np.ndarray, guess: np.ndarray) -> np.ndarray:
        """Forward kinematics; the guess stands in (and is counted) where it fails."""
        fk = kin.forward(self.m, lengths, guess=guess)
        self.unconverged += int((~fk.converged).sum())
        return np.where(fk.converged[:, None], fk.poses, guess)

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
        floor = {}
        if self.resolution:
            floor = {
                "resolution_mm": self.resolution,
                "resolution_floor_rms_um": (self.floor_sum2 / n) ** 0.5,
                "resolution_floor_max_um": self.floor_max,
            }
        return {
            "max_position_error_um": self.max_pos,
            "rms_position_error_um": (self.sum_pos2 / n) ** 0.5,
            "max_orientation_error_deg": self.max_ang,
            "rms_orientation_error_deg": (self.sum_ang2 / n) ** 0.5,
            "fk_unconverged": self.unconverged,
            **floor,
            "per_line": per_line,
        }


class RecordingStream(Protocol):
    """A setpoint streamer that records the lengths its drives answer, cycle by cycle."""

    answer_delay: int
    """Cycles from a setpoint's cycle to the answer that shows it reached."""

    def stream(self, blocks: Iterable[NDArray[np.float64]], record: bool = False) -> Any:
        """Stream blocks of leg lengths (n, 6); returns the cycle statistics."""

    def take_actual(self) -> NDArray[np.float64]:
        """The lengths answered since the last call, one row per cycle."""


def stream_tracked(stream: RecordingStream, frames: Iterable, tracker: Tracker) -> Any:
    """Stream pipeline frames while ``tracker`` compares each sample's commanded pose with
    the lengths answered when it was due; returns the cycle statistics."""
    commanded: deque = deque()
    early = stream.answer_delay  # answers still to come before the first setpoint was due

    def drain() -> None:
        nonlocal early
        actual = stream.take_actual()
        skip = min(early, len(actual))
        actual, early = actual[skip:], early - skip
        while len(actual) and commanded:
            f = commanded[0]
            k = min(len(actual), len(f.t))
            tracker.add(f.t[:k], f.line[:k], f.pose[:k], actual[:k], f.lengths[:k])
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

    stats = stream.stream(feed(), record=True)
    drain()
    return stats

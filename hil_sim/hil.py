"""Hardware in the loop: a job streamed to the simulated drives, and how well they track it.

The drives and the master share one bus (``virtual`` by default, any python-can
bus if named). The master records the actual lengths the drives answer at every
SYNC; forward kinematics turns them into poses, which are compared with the
commanded ones: position error of the plate origin (µm) and orientation error
(the angle of R_cmdᵀ·R_act, deg), overall and per G-code line.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections import deque
from pathlib import Path

import can
import numpy as np

from postproc import kinematics as kin
from postproc.canbus import bus as canbus
from postproc.canbus.master import Master, StreamError
from postproc.cli_stream import Refused, checked_job, master_config
from postproc.rotation import matrix_from_rpy

from .commands import start_drives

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

    def add(self, t, line, pose_cmd, lengths_act) -> None:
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
        for li in np.unique(line):
            sel = line == li
            rec = self.lines.setdefault(int(li), [0, 0.0, 0.0, 0.0])
            rec[0] += int(sel.sum())
            rec[1] += float(pos[sel] @ pos[sel])
            rec[2] = max(rec[2], float(pos[sel].max()))
            rec[3] = max(rec[3], float(ang[sel].max()))
        self.trace.append(np.column_stack([t, pose_cmd[:, :3], act[:, :3]])[:: self.every])
        if sum(len(x) for x in self.trace) > 2 * PLOT_POINTS:
            merged = np.concatenate(self.trace)[::2]
            self.trace = [merged]
            self.every *= 2

    def report(self) -> dict:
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


def run_hil(args: argparse.Namespace) -> int:
    """``hexapod hil``: see the module docstring."""
    try:
        job, m = checked_job(args, args.program)
    except Refused as exc:
        print(exc, file=sys.stderr)
        return 1
    cfg = canbus.config(args, channel=args.channel or f"hexapod-hil-{os.getpid()}")
    sim_bus, master_bus = canbus.open_bus(cfg), canbus.open_bus(cfg)
    log_bus = log_notifier = None
    if args.log:
        log_bus = canbus.open_bus(cfg)
        log_notifier = can.Notifier(log_bus, [can.Logger(args.log)], 0.1)
    bank, net = start_drives(args, sim_bus, m, job.dt)
    tracker = Tracker(m)
    commanded: deque = deque()
    error = None
    stats = None
    try:
        with Master(
            master_bus, m, master_config(args, lockstep=not args.realtime), cycle_s=job.dt
        ) as master:
            master.bring_up()

            def feed():
                for frame in job.frames():
                    commanded.append(frame)
                    yield frame.lengths
                    drain(master)

            def drain(master: Master) -> None:
                actual = master.take_actual()
                while len(actual):
                    f = commanded[0]
                    k = min(len(actual), len(f.t))
                    tracker.add(f.t[:k], f.line[:k], f.pose[:k], actual[:k])
                    actual = actual[k:]
                    if k == len(f.t):
                        commanded.popleft()
                    else:
                        commanded[0] = type(f)(*(a[k:] for a in f))

            try:
                stats = master.stream(feed(), record=True)
                drain(master)
            except StreamError as exc:
                error = exc
    finally:
        for node in bank.nodes.values():
            node.nmt.stop_heartbeat()
        net.notifier.stop()
        if log_notifier is not None:
            log_notifier.stop()
        for b in (sim_bus, master_bus, log_bus):
            if b is not None:
                b.shutdown()
    result = tracker.report()
    result.update(
        {
            "program": args.program,
            "machine": m.name,
            "loop": {"kp": args.kp, "feed_forward": args.feed_forward},
            "cycles": stats.cycles if stats else 0,
            "late_cycles": stats.late_cycles if stats else 0,
            "jitter_p99_ms": stats.jitter_p99_ms if stats else 0.0,
            "realtime": args.realtime,
            "stopped": str(error) if error else None,
        }
    )
    if args.report:
        Path(args.report).write_text(json.dumps(result, indent=2) + "\n")
    if args.plot:
        _plot(args.plot, tracker, f"{Path(args.program).name}: HIL tracking")
    print(
        f"{args.program}: {result['cycles']:,} cycles; position error max "
        f"{result['max_position_error_um']:.1f} µm, rms {result['rms_position_error_um']:.1f} µm; "
        f"orientation error max {result['max_orientation_error_deg']:.4f} deg"
    )
    if error is not None:
        print(f"hexapod hil: stopped: {error}", file=sys.stderr)
        return 1
    return 0


def _plot(path: str, tracker: Tracker, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = np.concatenate(tracker.trace) if tracker.trace else np.zeros((0, 7))
    fig, axes = plt.subplots(3, 1, figsize=(10, 7), dpi=110, sharex=True)
    for i, name in enumerate("xyz"):
        axes[i].plot(tr[:, 0], tr[:, 1 + i], lw=1.2, label="reference")
        axes[i].plot(tr[:, 0], tr[:, 4 + i], lw=1.0, ls="--", label="actual")
        axes[i].set_ylabel(f"plate {name} (mm)")
        axes[i].grid(True, lw=0.3)
    axes[0].legend(loc="upper right")
    axes[0].set_title(title)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)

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
from pathlib import Path

import can
import numpy as np

from postproc.canbus import bus as canbus
from postproc.canbus.master import CycleStats, Master, StreamError
from postproc.cli_stream import checked_job, master_config
from postproc.tracking import Tracker, stream_tracked

from .commands import start_drives


def run_hil(args: argparse.Namespace) -> int:
    """``hexapod hil``: see the module docstring."""
    job, m = checked_job(args, args.program)
    cfg = canbus.config(args, channel=args.channel or f"hexapod-hil-{os.getpid()}")
    sim_bus, master_bus = canbus.open_bus(cfg), canbus.open_bus(cfg)
    log_bus = log_notifier = None
    if args.log:
        log_bus = canbus.open_bus(cfg)
        log_notifier = can.Notifier(log_bus, [can.Logger(args.log)], 0.1)
    bank, net = start_drives(args, sim_bus, m, job.dt)
    tracker = Tracker(m)
    error = stats = None
    try:
        with Master(
            master_bus, m, master_config(args, lockstep=not args.realtime), cycle_s=job.dt
        ) as master:
            master.bring_up()
            stats = stream_tracked(master, job.frames(), tracker)
    except StreamError as exc:  # bring-up or stream: the drives are quick-stopped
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
            **(stats or CycleStats(job.dt)).as_dict(),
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

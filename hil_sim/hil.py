"""Hardware in the loop: a job streamed to the simulated drives, and how well they track it.

The drives and the master share one bus (``virtual`` by default, any python-can
bus if named). The master records the actual lengths the drives answer at every
SYNC; forward kinematics turns them into poses, which are compared with the
commanded ones: position error of the plate origin (µm) and orientation error
(the angle of R_cmdᵀ·R_act, deg), overall and per G-code line. Each sample is
compared with the answer from when it was due (one cycle after it was sent).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np
from numpy.typing import NDArray

from postproc.canbus import protocol as p
from postproc.canbus.bus import BusConfig, open_bus
from postproc.canbus.cycle_stats import CycleStats
from postproc.canbus.master import Master, MasterConfig, StreamError
from postproc.checks.tracking import Tracker, stream_tracked
from postproc.machine import Machine
from postproc.pipeline import Options, checked_job

from .actuator import Loop, Motor
from .drive import DriveConfig, start_drives, stop_drives
from .servo import ServoLoop


@dataclass(frozen=True)
class HilConfig:
    """One HIL run: the job, the bus, the master and the drives."""

    program: str
    machine: Machine
    bus: BusConfig
    job: Options = field(default_factory=Options)
    master: MasterConfig = field(default_factory=lambda: MasterConfig(lockstep=True))
    drives: DriveConfig = field(default_factory=DriveConfig)
    log: Path | None = None
    """Record the bus here (.asc, .blf or candump .log)."""


@dataclass
class HilRun:
    """What one run measured: the report, the thinned trace, and why it stopped (if so)."""

    result: dict
    trace: NDArray[np.float64]
    """Columns t, reference x y z, actual x y z (mm)."""
    error: StreamError | None


def describe(loop: Loop | ServoLoop) -> tuple[dict, dict]:
    """The report's ``loop`` and ``plant`` sections for a drive loop."""
    if isinstance(loop, ServoLoop):
        nominal, plant = loop.nominal.as_dict(), loop.plant.as_dict()
        mismatch = {k: plant[k] / nominal[k] for k in nominal if plant[k] != nominal[k]}
        return loop.as_dict(), {
            "model": "paper eq. 30 with armature inductance, Coulomb and viscous friction",
            "nominal": nominal,
            "simulated": plant,
            "simulated_over_nominal": mismatch,
        }
    motor = Motor()
    return (
        {"kind": "paper", "kp_V_per_mm": loop.kp, "feed_forward": loop.feed_forward},
        {
            "model": "paper eq. 30 (inductance neglected), fitted to the paper's step response",
            "simulated": {**motor.__dict__, "K_mm_per_Vs": motor.gain, "tau_s": motor.tau},
        },
    )


def run_hil(cfg: HilConfig) -> HilRun:
    """Check the job, start the drives, stream it through the master, and measure."""
    m = cfg.machine
    job = checked_job(cfg.program, m, cfg.job)
    sim_bus, master_bus = open_bus(cfg.bus), open_bus(cfg.bus)
    log_bus = log_notifier = None
    if cfg.log is not None:
        log_bus = open_bus(cfg.bus)
        log_notifier = can.Notifier(log_bus, [can.Logger(str(cfg.log))], 0.1)
    bank, net = start_drives(sim_bus, m, cfg.drives, job.dt)
    tracker = Tracker(m, resolution_mm=1.0 / p.COUNTS_PER_MM)
    error = stats = None
    try:
        with Master(master_bus, m, cfg.master, cycle_s=job.dt) as master:
            master.bring_up()
            stats = stream_tracked(master, job.frames(), tracker)
    except StreamError as exc:  # bring-up or stream: the drives are quick-stopped
        error = exc
    finally:
        stop_drives(bank, net)
        if log_notifier is not None:
            log_notifier.stop()
        for b in (sim_bus, master_bus, log_bus):
            if b is not None:
                b.shutdown()
    loop, plant = describe(cfg.drives.loop)
    if isinstance(cfg.drives.loop, ServoLoop):
        plant.update(bank.physics.peaks())
    result = tracker.report()
    result.update(
        {
            "program": cfg.program,
            "machine": m.name,
            "loop": loop,
            "plant": plant,
            **(stats or CycleStats(job.dt)).as_dict(),
            "realtime": not cfg.master.lockstep,
            "stopped": str(error) if error else None,
        }
    )
    trace = np.concatenate(tracker.trace) if tracker.trace else np.zeros((0, 7))
    return HilRun(result, trace, error)

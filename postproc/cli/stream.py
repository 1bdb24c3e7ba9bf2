"""``hexapod stream``: a job's leg setpoints to six CiA 402 drives on a CAN bus."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import InputError
from .options import (
    add_bus_arguments,
    add_fixture_argument,
    add_gcode_arguments,
    bus_config_of,
    fixture_of,
    gcode_options_of,
)

if TYPE_CHECKING:
    from ..canbus.master import MasterConfig
    from ..machine import Machine
    from ..pipeline import Options


def add_master_arguments(p: argparse.ArgumentParser) -> None:
    """Options of the job and the CANopen master (shared with ``hexapod hil``)."""
    p.add_argument("--machine", "-m", default="paper", help="preset or machine file")
    p.add_argument("--rate", type=float, metavar="HZ", help="cycle rate (default: the machine's)")
    add_fixture_argument(p)
    add_gcode_arguments(p)
    p.add_argument(
        "--nodes",
        default="1,2,3,4,5,6",
        metavar="IDS",
        help="node ids of legs 1..6 (default: %(default)s)",
    )
    p.add_argument(
        "--following-window",
        type=float,
        default=20.0,
        metavar="MM",
        help="drives' following-error window (0x6065), mm (default: %(default)s)",
    )
    p.add_argument(
        "--heartbeat",
        type=int,
        default=50,
        metavar="MS",
        help="heartbeat period the drives are told to produce (default: %(default)s)",
    )
    p.add_argument(
        "--sdo-timeout",
        type=float,
        default=1.0,
        metavar="S",
        help="how long each SDO request waits for a drive's answer (default: %(default)s)",
    )
    p.add_argument(
        "--sync",
        choices=("loop", "periodic"),
        default="loop",
        help="SYNC from the streaming loop, or from python-can's send_periodic "
        "(the kernel's BCM on SocketCAN) (default: %(default)s)",
    )
    add_bus_arguments(p)


def register_stream(sub: argparse._SubParsersAction) -> None:
    """Adds ``hexapod stream``."""
    p = sub.add_parser(
        "stream",
        help="post-process a program and stream its setpoints to the drives (CiA 402 CSP)",
        description="Run the post-processing pipeline, refuse a program that violates the "
        "machine's limits, bring the six drives to OPERATION ENABLED and stream one SYNC "
        "and six RPDOs per cycle, watching every answer; stop safely on any fault.",
    )
    p.add_argument("program", metavar="PROGRAM")
    p.add_argument(
        "--report",
        metavar="FILE.json",
        help="cycle statistics and the tracking error of the drives' answers",
    )
    add_master_arguments(p)
    p.set_defaults(func=_stream, kernels="post")


def node_ids(text: str) -> tuple[int, ...]:
    try:
        ids = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise InputError("--nodes: six comma-separated integers", "--nodes") from None
    if len(ids) != 6 or len(set(ids)) != 6 or not all(1 <= i <= 127 for i in ids):
        raise InputError("--nodes: six distinct node ids in 1..127", "--nodes")
    return ids


def master_config_of(args: argparse.Namespace, lockstep: bool = False) -> MasterConfig:
    """The master's options (shared with ``hexapod hil``)."""
    from ..canbus.master import MasterConfig  # the bus stack loads for the commands using it

    if args.following_window <= 0:
        raise InputError("--following-window must be positive", "--following-window")
    if not 1 <= args.heartbeat <= 60000:
        raise InputError("--heartbeat must be 1..60000 ms", "--heartbeat")
    if not 0 < args.sdo_timeout <= 60:
        raise InputError("--sdo-timeout must be 0..60 s", "--sdo-timeout")
    return MasterConfig(
        node_ids=node_ids(args.nodes),
        heartbeat_ms=args.heartbeat,
        sdo_timeout_s=args.sdo_timeout,
        following_window_mm=args.following_window,
        lockstep=lockstep,
        periodic_sync=args.sync == "periodic",
    )


def job_of(args: argparse.Namespace) -> tuple[Machine, Options]:
    """The machine and job options of ``--machine``, ``--rate``, ``--fixture`` and the
    G-code arguments."""
    from .. import machine as machine_mod
    from ..pipeline import Options

    m = machine_mod.load(args.machine)
    if args.rate is not None and not (0 < args.rate <= 10_000):
        raise InputError("--rate must be 0..10000 Hz", "--rate")
    return m, Options(rate_hz=args.rate, fixture=fixture_of(args), **gcode_options_of(args))


def _stream(args: argparse.Namespace) -> int:
    from ..canbus import protocol as p
    from ..canbus.bus import open_bus
    from ..canbus.master import Master, StreamError
    from ..checks.tracking import Tracker, stream_tracked
    from ..pipeline import checked_job

    m, opts = job_of(args)
    job = checked_job(args.program, m, opts)
    cfg = bus_config_of(args)
    if args.sync == "periodic" and cfg.interface == "virtual":
        cfg = cfg.with_options(receive_own_messages=True)  # to hear its own periodic SYNC
    bus = open_bus(cfg)
    tracker = Tracker(m, resolution_mm=1.0 / p.COUNTS_PER_MM) if args.report else None
    error = stats = None
    try:
        with Master(bus, m, master_config_of(args), cycle_s=job.dt) as master:
            master.bring_up()
            if tracker is not None:
                stats = stream_tracked(master, job.frames(), tracker)
            else:
                stats = master.stream(frame.lengths for frame in job.frames())
    except StreamError as exc:
        error = exc
    finally:
        bus.shutdown()
    if args.report:
        result = {
            "program": args.program,
            "machine": m.name,
            "stopped": str(error) if error else None,
        }
        result.update(stats.as_dict() if stats else {})
        result.update(tracker.report())
        Path(args.report).write_text(json.dumps(result, indent=2) + "\n")
    if error is not None:
        stopped = "; all drives quick-stopped" if error.quick_stopped else ""
        print(f"hexapod stream: stopped: {error}{stopped}", file=sys.stderr)
        return 1
    s = stats.as_dict()
    print(
        f"{args.program}: streamed {s['cycles']:,} cycles at {1000 / s['period_ms']:g} Hz; "
        f"late {s['late_cycles']} ({100 * (1 - s['on_time_share']):.2f} %), "
        f"jitter p99 {s['jitter_p99_ms']:.3f} ms, response p99 {s['response_p99_ms']:.3f} ms"
    )
    return 0

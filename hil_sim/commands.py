"""hil_sim's subcommands: ``sim`` (drives on a bus; ``sim step-response``), ``hil``, ``bus-hub``.

The command line is parsed here, once, into typed configuration (bus, master,
drives and their loop, job); the library modules below take only those.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
from dataclasses import replace
from pathlib import Path

from postproc.canbus.bus import open_bus
from postproc.cli.options import add_bus_arguments, bus_config_of
from postproc.errors import InputError

LOOPS = ("paper", "servo")


def _loop_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("drive loop")
    g.add_argument(
        "--loop",
        choices=LOOPS,
        default="paper",
        help="paper: the paper's P loop on position (default); servo: a servo drive's "
        "cascaded loops with interpolation and feed-forward (docs/can.md)",
    )
    g.add_argument("--kp", type=float, default=43.0, help="paper loop gain, V/mm (paper: 43)")
    g.add_argument(
        "--feed-forward",
        action="store_true",
        help="paper loop: add velocity feed-forward (no ramp lag)",
    )
    g.add_argument(
        "--servo-hz",
        type=float,
        default=8000.0,
        metavar="HZ",
        help="servo loop: the drive's servo rate, at least 2000 (default: %(default)g)",
    )


def loop_of(args: argparse.Namespace, kind: str | None = None):
    """The drive loop the options name (``kind`` overrides ``--loop``)."""
    from .actuator import Loop
    from .servo import ServoLoop

    if (kind or args.loop) == "servo":
        if not args.servo_hz >= 2000:
            raise InputError("--servo-hz must be at least 2000", "--servo-hz")
        return ServoLoop(servo_hz=args.servo_hz)
    if not args.kp > 0:
        raise InputError("--kp must be positive", "--kp")
    return Loop(kp=args.kp, feed_forward=args.feed_forward)


def register_sim(sub: argparse._SubParsersAction) -> None:
    """``hexapod sim``."""
    p = sub.add_parser(
        "sim",
        help="six simulated CiA 402 leg drives on a CAN bus (or: sim step-response)",
        description="Run six simulated drives (the paper's motor and ball screw under a "
        "position loop) on a CAN bus until interrupted. They start at the machine's home pose.",
    )
    p.add_argument("--machine", "-m", default="paper")
    p.add_argument(
        "--rate", type=float, metavar="HZ", help="the bus cycle (default: the machine's)"
    )
    p.add_argument("--nodes", default="1,2,3,4,5,6", metavar="IDS")
    _loop_args(p)
    add_bus_arguments(p)
    p.set_defaults(func=_sim)
    ssub = p.add_subparsers(dest="sim_command", metavar="COMMAND")
    step = ssub.add_parser(
        "step-response",
        help="rise time, settling time and overshoot of one leg's position loop",
        description="Simulate a unit step of the position setpoint on the default motor "
        "and print the 10-90 %% rise time, the 2 %% settling time and the overshoot.",
    )
    step.add_argument("--kp", type=float, default=43.0, help="loop gain, V/mm (paper: 43)")
    step.add_argument(
        "--loop",
        choices=LOOPS,
        default="paper",
        help="servo: the servo drive's figures too, beside the paper loop's",
    )
    step.add_argument("--servo-hz", type=float, default=8000.0, metavar="HZ")
    step.add_argument("--plot", metavar="FILE", help="draw the response (PNG)")
    step.add_argument("--json", action="store_true", help="print the figures as JSON")
    step.set_defaults(func=_step)


def _drives(args: argparse.Namespace, kind: str | None = None):
    from postproc.cli.stream import node_ids

    from .drive import DriveConfig

    return DriveConfig(node_ids=node_ids(args.nodes), loop=loop_of(args, kind))


def _sim(args: argparse.Namespace) -> int:
    from postproc import machine as machine_mod

    from .drive import start_drives, stop_drives

    m = machine_mod.load(args.machine)
    cycle = 1.0 / args.rate if args.rate else m.cycle_s
    drives = _drives(args)
    bus = open_bus(bus_config_of(args))
    bank, net = start_drives(bus, m, drives, cycle)
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    print(
        f"hexapod sim: 6 drives (nodes {args.nodes}, {args.loop} loop) on {bus.channel_info}",
        flush=True,
    )
    done.wait()
    stop_drives(bank, net)
    bus.shutdown()
    print(f"hexapod sim: {bank.syncs:,} SYNC cycles served")
    return 0


def _step(args: argparse.Namespace) -> int:
    from . import servo
    from .actuator import step_response

    if not args.kp > 0:
        raise InputError("--kp must be positive", "--kp")
    runs = {
        f"paper (Kp {args.kp:g} V/mm)": step_response(kp=args.kp, duration=max(2.0, 40.0 / args.kp))
    }
    if args.loop == "servo":
        runs[f"servo ({args.servo_hz:g} Hz)"] = servo.step_response(loop_of(args, "servo"))
    figures = {
        name.split()[0]: {
            "rise_s": r.rise_s,
            "settling_s": r.settling_s,
            "overshoot_pct": r.overshoot_pct,
        }
        for name, r in runs.items()
    }
    if args.json:
        print(json.dumps(figures["paper"] if len(figures) == 1 else figures))
    else:
        for name, r in runs.items():
            print(
                f"{name}: rise {r.rise_s:.4f} s (10-90 %), settling {r.settling_s:.4f} s (2 %), "
                f"overshoot {r.overshoot_pct:.3g} %"
            )
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, len(runs), figsize=(7 * len(runs), 4), dpi=110, squeeze=False)
        for ax, (name, r) in zip(axes[0], runs.items(), strict=True):
            ax.plot(r.t, r.x, lw=1.4, label=name)
            ax.axhspan(0.98, 1.02, color="0.9", label="±2 %")
            ax.set_xlabel("time (s)")
            ax.set_ylabel("position / step")
            ax.set_title(f"{name}: rise {r.rise_s:.4f} s, settling {r.settling_s:.4f} s")
            ax.grid(True, lw=0.3)
            ax.legend()
        fig.tight_layout()
        fig.savefig(args.plot)
        plt.close(fig)
    return 0


def register_hil(sub: argparse._SubParsersAction) -> None:
    """``hexapod hil``."""
    from postproc.cli.stream import add_master_arguments

    p = sub.add_parser(
        "hil",
        help="a job streamed to simulated drives on one bus, with its tracking error",
        description="Start the six simulated drives and the streamer on one bus, run the "
        "job, turn the drives' actual lengths back into poses (FK) and report the tracking "
        "error in pose space, overall and per G-code line.",
    )
    p.add_argument("program", metavar="PROGRAM")
    add_master_arguments(p)
    _loop_args(p)
    p.add_argument(
        "--realtime",
        action="store_true",
        help="keep wall-clock time (default: lockstep, as fast as the drives answer)",
    )
    p.add_argument("--report", metavar="FILE.json")
    p.add_argument(
        "--plot", metavar="FILE.png", help="reference against actual (cf. paper Fig. 15)"
    )
    p.add_argument("--log", metavar="FILE", help="record the bus: .asc, .blf or candump .log")
    p.add_argument(
        "--compare",
        action="store_true",
        help="run the job under both loops (paper and servo): both in the report, the "
        "table and the plot",
    )
    p.set_defaults(func=_hil, kernels="post")


TABLE_LINES = 8


def _hil(args: argparse.Namespace) -> int:
    from postproc.cli.stream import job_of, master_config_of

    from .hil import HilConfig, run_hil

    m, opts = job_of(args)
    kinds = [args.loop] + ([k for k in LOOPS if k != args.loop] if args.compare else [])
    base = HilConfig(
        program=args.program,
        machine=m,
        bus=bus_config_of(args, channel=f"hexapod-hil-{os.getpid()}"),
        job=opts,
        master=master_config_of(args, lockstep=not args.realtime),
        log=Path(args.log) if args.log else None,
    )
    runs = {}
    for kind in kinds:
        cfg = replace(base, drives=_drives(args, kind))
        if kind != kinds[0]:  # its own channel, and the log is the first run's
            cfg = replace(cfg, bus=cfg.bus.with_channel(f"{cfg.bus.channel}-{kind}"), log=None)
        runs[kind] = run_hil(cfg)
    main = runs[kinds[0]]
    report = dict(main.result)
    if args.compare:
        other = runs[kinds[1]].result
        report["compare"] = other
        report["rms_ratio_paper_over_servo"] = _ratio(runs)
    if args.report:
        Path(args.report).write_text(json.dumps(report, indent=2) + "\n")
    if args.plot:
        _plot(args.plot, runs, f"{Path(args.program).name}: HIL tracking")
    for kind, run in runs.items():
        r = run.result
        print(
            f"{args.program} ({kind} loop): {r['cycles']:,} cycles; position error max "
            f"{r['max_position_error_um']:.1f} µm, rms {r['rms_position_error_um']:.2f} µm; "
            f"orientation error max {r['max_orientation_error_deg']:.4f} deg"
        )
    if args.compare:
        print(f"paper loop rms / servo loop rms: {_ratio(runs):.0f}x")
    print(_table(runs))
    failed = [(k, r.error) for k, r in runs.items() if r.error is not None]
    for kind, error in failed:
        print(f"hexapod hil ({kind} loop): stopped: {error}", file=sys.stderr)
    return 1 if failed else 0


def _ratio(runs: dict) -> float:
    servo = runs["servo"].result["rms_position_error_um"]
    return runs["paper"].result["rms_position_error_um"] / servo if servo > 0 else float("inf")


def _table(runs: dict) -> str:
    """The lines of the program ranked by RMS position error (under the first loop)."""
    kinds = list(runs)
    per = {k: {d["line"]: d for d in runs[k].result["per_line"]} for k in kinds}
    ranked = sorted(per[kinds[0]].values(), key=lambda d: -d["rms_position_error_um"])
    head = "  line" + "".join(f"  {k + ' rms µm':>14}  {k + ' max µm':>14}" for k in kinds)
    rows = [f"worst lines by rms position error ({kinds[0]} loop):", head]
    for d in ranked[:TABLE_LINES]:
        cells = ""
        for k in kinds:
            e = per[k].get(d["line"])
            cells += (
                f"  {e['rms_position_error_um']:>14.2f}  {e['max_position_error_um']:>14.2f}"
                if e
                else f"  {'-':>14}  {'-':>14}"
            )
        rows.append(f"  {d['line']:>4}{cells}")
    return "\n".join(rows)


def _plot(path: str, runs: dict, title: str) -> None:
    """Reference and actual plate position for each loop, and the position error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(4, 1, figsize=(10, 9), dpi=110, sharex=True)
    first = next(iter(runs.values())).trace
    for i, name in enumerate("xyz"):
        axes[i].plot(first[:, 0], first[:, 1 + i], lw=1.6, color="0.2", label="reference")
        for kind, run in runs.items():
            tr = run.trace
            axes[i].plot(tr[:, 0], tr[:, 4 + i], lw=1.0, ls="--", label=f"actual, {kind} loop")
        axes[i].set_ylabel(f"plate {name} (mm)")
        axes[i].grid(True, lw=0.3)
    for kind, run in runs.items():
        tr = run.trace
        err = np.linalg.norm(tr[:, 4:7] - tr[:, 1:4], axis=1) * 1000.0
        axes[3].semilogy(tr[:, 0], np.maximum(err, 1e-3), lw=0.8, label=f"{kind} loop")
    axes[3].set_ylabel("position error (µm)")
    axes[3].grid(True, lw=0.3, which="both")
    axes[3].legend(loc="upper right")
    axes[0].legend(loc="upper right")
    axes[0].set_title(title)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def register_hub(sub: argparse._SubParsersAction) -> None:
    """``hexapod bus-hub``."""
    p = sub.add_parser(
        "bus-hub",
        help="a socketcand-protocol CAN hub on 127.0.0.1 (two processes without kernel CAN)",
        description="Processes using python-can's socketcand interface with host=127.0.0.1 "
        "and this port share one bus per channel name.",
    )
    p.add_argument("--port", type=int, default=29536)
    p.set_defaults(func=_hub)


def _hub(args: argparse.Namespace) -> int:
    import asyncio

    from .hub import serve

    print(f"hexapod bus-hub: socketcand protocol on 127.0.0.1:{args.port}", flush=True)
    try:
        asyncio.run(serve("127.0.0.1", args.port))
    except KeyboardInterrupt:
        pass
    except OSError as exc:
        raise InputError(
            f"cannot listen on 127.0.0.1:{args.port}: {exc.strerror}", "--port"
        ) from None
    return 0


def warm_servo() -> None:
    """``hexapod warmup``'s part here: the simulated drives' kernels (a short step)."""
    from .servo import step_response

    step_response(duration=0.01)

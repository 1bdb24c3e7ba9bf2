"""hil_sim's subcommands: ``sim`` (drives on a bus; ``sim step-response``), ``hil``, ``bus-hub``."""

from __future__ import annotations

import argparse
import json
import signal
import threading

from postproc.canbus import bus as canbus
from postproc.errors import InputError


def _loop_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--kp", type=float, default=43.0, help="position loop gain, V/mm (paper: 43)")
    p.add_argument(
        "--feed-forward",
        action="store_true",
        help="add velocity feed-forward to the loop (no ramp lag)",
    )


def _loop(args: argparse.Namespace):
    from .actuator import Loop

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
    canbus.add_arguments(p)
    p.set_defaults(func=_sim)
    ssub = p.add_subparsers(dest="sim_command", metavar="COMMAND")
    step = ssub.add_parser(
        "step-response",
        help="rise time, settling time and overshoot of one leg's position loop",
        description="Simulate a unit step of the position setpoint on the default motor "
        "and print the 10-90 %% rise time, the 2 %% settling time and the overshoot.",
    )
    step.add_argument("--kp", type=float, default=43.0, help="loop gain, V/mm (paper: 43)")
    step.add_argument("--plot", metavar="FILE", help="draw the response (PNG)")
    step.add_argument("--json", action="store_true", help="print the figures as JSON")
    step.set_defaults(func=_step)


def start_drives(args: argparse.Namespace, bus, m, cycle_s: float):
    """A DriveBank on ``bus`` at the machine's home pose, booted."""
    import can
    import canopen

    from postproc import kinematics as kin
    from postproc.cli_stream import node_ids

    from .drive import DriveBank

    net = canopen.Network(bus)
    net.notifier = can.Notifier(bus, net.listeners, 0.1)
    home = kin.inverse(m, m.home)[0] - m.retracted
    bank = DriveBank(net, m, node_ids(args.nodes), cycle_s=cycle_s, loop=_loop(args), start_mm=home)
    bank.boot()
    return bank, net


def _sim(args: argparse.Namespace) -> int:
    from postproc import machine as machine_mod

    m = machine_mod.load(args.machine)
    cycle = 1.0 / args.rate if args.rate else m.cycle_s
    bus = canbus.open_bus(canbus.config(args))
    bank, net = start_drives(args, bus, m, cycle)
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    print(f"hexapod sim: 6 drives (nodes {args.nodes}) on {bus.channel_info}", flush=True)
    done.wait()
    for node in bank.nodes.values():
        node.nmt.stop_heartbeat()
    net.notifier.stop()
    bus.shutdown()
    print(f"hexapod sim: {bank.syncs:,} SYNC cycles served")
    return 0


def _step(args: argparse.Namespace) -> int:
    from .actuator import step_response

    if not args.kp > 0:
        raise InputError("--kp must be positive", "--kp")
    r = step_response(kp=args.kp, duration=max(2.0, 40.0 / args.kp))
    figures = {"rise_s": r.rise_s, "settling_s": r.settling_s, "overshoot_pct": r.overshoot_pct}
    if args.json:
        print(json.dumps(figures))
    else:
        print(
            f"Kp {args.kp:g} V/mm: rise {r.rise_s:.3f} s (10-90 %), "
            f"settling {r.settling_s:.3f} s (2 %), overshoot {r.overshoot_pct:.3g} %"
        )
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
        ax.plot(r.t, r.x, lw=1.4, label=f"Kp = {args.kp:g}")
        ax.axhspan(0.98, 1.02, color="0.9", label="±2 %")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("position / step")
        ax.set_title(f"step response: rise {r.rise_s:.3f} s, settling {r.settling_s:.3f} s")
        ax.grid(True, lw=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.plot)
        plt.close(fig)
    return 0


def register_hil(sub: argparse._SubParsersAction) -> None:
    """``hexapod hil``."""
    from postproc.cli_stream import add_master_arguments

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
    p.set_defaults(func=_hil)


def _hil(args: argparse.Namespace) -> int:
    from .hil import run_hil

    return run_hil(args)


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

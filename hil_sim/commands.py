"""hil_sim's subcommands: ``sim step-response`` (the drive simulator itself is to come)."""

from __future__ import annotations

import argparse
import json

from postproc.errors import InputError


def register_sim(sub: argparse._SubParsersAction) -> None:
    """``hexapod sim``."""
    p = sub.add_parser("sim", help="the simulated leg drives (paper eq 30 under a position loop)")
    ssub = p.add_subparsers(dest="sim_command", metavar="COMMAND", required=True)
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

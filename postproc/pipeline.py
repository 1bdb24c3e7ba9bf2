"""The post-processing pipeline: G-code in, checked leg-length streams out, chunk by chunk.

parse (canonical moves) → plan (timed samples) → map (fixed-tool poses) →
kinematics (leg lengths) → check (every sample). :class:`Job` runs it once
per pass and yields :class:`Frame` blocks, so the CLI, the job service and the
CAN streamer all consume the same stream; memory stays bounded whatever the
length of the program. With ``fit_feed`` the job first runs dry passes that
slow the feed of offending lines just enough, then the real one.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from os import PathLike
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from . import kinematics as kin
from . import posemap
from .checks import Checker, Span
from .gcode import GCodeWarning, parse_file, parse_text
from .machine import Machine
from .trajectory import Planner

FIT_MARGIN = 0.97
"""Fit-feed aims this far under the limit, so rounding never lands on it."""
FIT_PASSES = 12


class Frame(NamedTuple):
    """A block of consecutive samples with everything the sinks need."""

    t: NDArray[np.float64]
    line: NDArray[np.int64]
    pos: NDArray[np.float64]
    """Machine positions (n, 6): x, y, z mm; a, b, c deg."""
    pose: NDArray[np.float64]
    """Top-plate poses (n, 6): x, y, z mm; roll, pitch, yaw deg."""
    lengths: NDArray[np.float64]
    """Leg lengths (n, 6), joint to joint, mm."""


@dataclass
class Options:
    """What a user can set for one job (the CLI and the service map onto these)."""

    rate_hz: float | None = None
    fit_feed: bool = False
    strict: bool = False
    block_delete: bool = False
    parameters: dict[int, float] | None = None


@dataclass
class Result:
    """What a finished pass found: spans, extremes, warnings, feed changes."""

    spans: list[Span] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    slowed: dict[int, float] = field(default_factory=dict)
    passes: int = 0
    duration: float = 0.0
    samples: int = 0
    checker: Checker | None = None

    @property
    def fits(self) -> bool:
        return not self.spans


class Job:
    """One program on one machine. Iterate :meth:`frames` once; then read :attr:`result`.

    ``program`` is a path, or the program text with ``text=True``. ``progress``
    is called with the current G-code line after every block.
    """

    def __init__(
        self,
        program: str | PathLike[str],
        machine: Machine,
        options: Options | None = None,
        *,
        text: bool = False,
        source: str | None = None,
        progress: Callable[[int], None] | None = None,
    ) -> None:
        self.program = program
        self.text = text
        self.source = source or ("<text>" if text else str(program))
        self.machine = machine
        self.options = options or Options()
        self.progress = progress
        self.dt = 1.0 / self.options.rate_hz if self.options.rate_hz else machine.cycle_s
        self.result = Result()

    def _moves(self, warn: Callable[[GCodeWarning], None]):
        opts = self.options
        kw = dict(
            strict=opts.strict,
            block_delete=opts.block_delete,
            parameters=opts.parameters,
            warn=warn,
        )
        if self.text:
            return parse_text(str(self.program), source=self.source, **kw)
        return parse_file(self.program, **kw)

    def frames(self) -> Iterator[Frame]:
        """The checked sample stream of the final pass (after fit-feed passes, if asked)."""
        scale: dict[int, float] = {}
        if self.options.fit_feed:
            for n in range(1, FIT_PASSES + 1):
                self.result.passes = n
                ratios = self._dry_pass(scale)
                if not ratios:
                    break
                for line, ratio in ratios.items():
                    scale[line] = scale.get(line, 1.0) * FIT_MARGIN / ratio
        self.result.slowed = {k: v for k, v in sorted(scale.items()) if v < 1.0}
        yield from self._pass(scale, final=True)

    def _dry_pass(self, scale: dict[int, float]) -> dict[int, float]:
        """Run without output; per line, how far over the speed/accel limits it goes."""
        over: dict[int, float] = {}
        for frame, checker in self._pass(scale, final=False, with_checker=True):
            r_v = (checker.last_speed / checker.limits["speed"]).max(axis=0)
            r_a = np.sqrt((checker.last_accel / checker.limits["accel"]).max(axis=0))
            ratio = np.maximum(r_v, r_a)
            for k in np.flatnonzero(ratio > 1.0):
                for li in {int(frame.line[k]), int(frame.line[max(k - 1, 0)])}:
                    over[li] = max(over.get(li, 0.0), float(ratio[k]))
        return over

    def _pass(self, scale: dict[int, float], final: bool, with_checker: bool = False):
        m = self.machine
        warnings: list[str] = []
        planner = Planner(
            m,
            rate_hz=self.options.rate_hz,
            feed_scale=scale,
            start=posemap.home_position(m),
        )
        checker = Checker(m, planner.dt)
        for block in planner.samples(self._moves(lambda w: warnings.append(str(w)))):
            feats = posemap.features(m, block.pos)
            d = kin.leg_vectors(m, feats)
            lengths = np.sqrt(np.einsum("cin,cin->in", d, d))  # (6, n): contiguous per leg
            pose = posemap.poses(m, feats)
            checker.update(block.t, block.line, pose, feats, d, lengths)
            frame = Frame(block.t, block.line, block.pos, pose, lengths.T)
            if self.progress is not None:
                self.progress(int(block.line[-1]))
            yield (frame, checker) if with_checker else frame
        if final:
            r = self.result
            r.spans = checker.finish()
            r.warnings = warnings
            r.duration = planner.duration
            r.samples = planner.sample_count
            r.checker = checker

    def report(self) -> dict[str, Any]:
        """The JSON summary of the finished job."""
        r = self.result
        ck = r.checker
        if ck is None:
            raise RuntimeError("report() before frames() was consumed")
        m = self.machine
        st = ck.stats
        lim = ck.limits
        legs = []
        for i in range(6):
            legs.append(
                {
                    "leg": i + 1,
                    "length_min": float(st.length_min[i]),
                    "length_max": float(st.length_max[i]),
                    "margin_retracted": float(st.length_min[i] - m.min_length),
                    "margin_extended": float(m.max_length - st.length_max[i]),
                    "speed_max": float(st.speed_max[i]),
                    "speed_margin": float(lim["speed"] - st.speed_max[i]),
                    "accel_max": float(st.accel_max[i]),
                    "accel_margin": float(lim["accel"] - st.accel_max[i]),
                    "base_angle_max": float(st.base_angle_max[i]),
                    "base_angle_margin": float(lim["base_angle"] - st.base_angle_max[i]),
                    "plate_angle_max": float(st.plate_angle_max[i]),
                    "plate_angle_margin": float(lim["plate_angle"] - st.plate_angle_max[i]),
                }
            )
        names = ("x", "y", "z", "roll", "pitch", "yaw")
        return {
            "program": self.source,
            "machine": m.name,
            "rate_hz": 1.0 / self.dt,
            "fits": r.fits,
            "duration_s": r.duration,
            "samples": r.samples,
            "pose_bounds": {
                n: {"min": float(a), "max": float(b)}
                for n, a, b in zip(names, st.pose_min, st.pose_max, strict=True)
            },
            "legs": legs,
            "limits": {
                "length_min": m.min_length,
                "length_max": m.max_length,
                **lim,
            },
            "condition_max": st.condition_max,
            "condition_bound": st.condition_bound,
            "clearance_min": None if math.isinf(st.clearance_min) else st.clearance_min,
            "clearance_bound": None if math.isinf(st.clearance_bound) else st.clearance_bound,
            "violations": [s.as_dict() for s in r.spans],
            "warnings": r.warnings,
            "fit_feed": {
                "passes": r.passes,
                "slowed": [
                    {"line": li, "factor": f, "percent_of_programmed": 100.0 * f}
                    for li, f in r.slowed.items()
                ],
            }
            if self.options.fit_feed
            else None,
        }

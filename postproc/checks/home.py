"""Whether a machine is usable at all: its own home pose checked against its limits
(stroke, joint angles, singularity), before any program runs (``hexapod machine
check``). Element-wise kinematics only: nothing here loads the compiler.
"""

from __future__ import annotations

import math

import numpy as np

from ..machine import kinematics as kin
from ..machine.model import Machine


def home_report(machine: Machine) -> list[tuple[str, str]]:
    """Problems (field, message) with the machine at its own home pose; empty when usable."""
    home = machine.home[None, :]
    problems: list[tuple[str, str]] = []
    for i in range(6):
        for j in range(i + 1, 6):
            same_base = np.allclose(machine.base_joints[i], machine.base_joints[j], atol=1e-9)
            same_plate = np.allclose(machine.plate_joints[i], machine.plate_joints[j], atol=1e-9)
            if same_base and same_plate:
                problems.append(
                    (
                        "plate.joints",
                        f"legs {i + 1} and {j + 1} join the same two points (singular)",
                    )
                )
    lengths = kin.inverse(machine, home)[0]
    for i, length in enumerate(lengths):
        if not machine.min_length <= length <= machine.max_length:
            problems.append(
                (
                    "home.pose",
                    f"leg {i + 1} is {length:.3f} mm at home, outside the stroke "
                    f"{machine.min_length:g}..{machine.max_length:g} mm",
                )
            )
    base_a, plate_a = kin.joint_angles(machine, home)
    for label, angles, limit in (
        ("base", base_a[0], machine.spec.base.max_joint_angle_deg),
        ("plate", plate_a[0], machine.spec.plate.max_joint_angle_deg),
    ):
        for i, a in enumerate(angles):
            if a > limit:
                problems.append(
                    (
                        "home.pose",
                        f"{label} joint {i + 1} is at {a:.2f} deg at home, over {limit:g}",
                    )
                )
    cond = float(kin.condition(machine, home)[0])
    if not math.isfinite(cond) or cond > machine.spec.control.max_condition:
        problems.append(
            (
                "control.max_condition",
                f"condition number {cond:.4g} at home exceeds "
                f"{machine.spec.control.max_condition:g} (near-singular layout)",
            )
        )
    return problems

"""The paper's linear actuator: a DC motor driving a ball screw, under a position loop.

Paper eq 30 (armature inductance neglected):

    X(s) / Ea(s) = l·Kt / (2π·[Ra·Jm·s² + (Ra·Dm + Kt·Kb)·s]) = K / (s·(τ·s + 1))

with K = l·Kt / (2π·(Ra·Dm + Kt·Kb)) in mm/(V·s) and τ = Ra·Jm / (Ra·Dm + Kt·Kb).
With the inductance La the armature current is a third state (eq 25). The drive
closes a proportional loop u = Kp·(r − x) (volts per mm of error), optionally
with velocity feed-forward u += ṙ / K, which removes the paper's ramp lag of
v / (K·Kp). The model is stepped by the exact (zero-order-hold) discretisation
of the linear system, e^{A·h}, at an internal step h finer than the bus cycle.

The default constants are chosen so that the paper's gain Kp = 43 gives the
paper's step response: 10-90 % rise 0.395 s, 2 % settling 0.676 s, no
overshoot (K·Kp = 4.19 s⁻¹ and τ = 0.0633 s, found by a grid search over the
two figures; the paper's README gives ≈ 4.2 and ≈ 0.063). Those constants are
plausible for a small motor behind a 5 mm lead (Kt = Kb = 0.05, Ra = 2 Ω) with
the large viscous damping that such a slow loop implies.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm


@dataclass(frozen=True)
class Motor:
    """DC motor and screw constants (SI, lead in mm per revolution)."""

    Ra: float = 2.0  # armature resistance, ohm
    La: float = 0.0  # armature inductance, H (0: neglected, as in paper eq 26)
    Kt: float = 0.05  # torque constant, N·m/A
    Kb: float = 0.05  # back-emf constant, V·s/rad
    Jm: float = 0.0129237  # rotor + screw inertia at the motor, kg·m² (τ = 0.0633 s)
    Dm: float = 0.202917  # viscous damping at the motor, N·m·s/rad (K·Kp = 4.19 s⁻¹)
    lead_mm: float = 5.0  # screw lead, mm per revolution

    @property
    def gain(self) -> float:
        """K: steady speed per volt, mm/(V·s)."""
        return self.lead_mm * self.Kt / (2 * np.pi * (self.Ra * self.Dm + self.Kt * self.Kb))

    @property
    def tau(self) -> float:
        """Mechanical time constant τ, s."""
        return self.Ra * self.Jm / (self.Ra * self.Dm + self.Kt * self.Kb)

    def matrices(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Continuous state space ẋ = A·x + B·u; state [x mm, v mm/s] (+ [i A] with La)."""
        c = self.lead_mm / (2 * np.pi)  # mm per rad
        if self.La == 0.0:
            A = np.array([[0.0, 1.0], [0.0, -1.0 / self.tau]])
            B = np.array([0.0, self.gain / self.tau])
            return A, B
        # θ̈·Jm = Kt·i − Dm·θ̇ ; La·di/dt = u − Ra·i − Kb·θ̇ ; x = c·θ, v = c·θ̇
        A = np.array(
            [
                [0.0, 1.0, 0.0],
                [0.0, -self.Dm / self.Jm, c * self.Kt / self.Jm],
                [0.0, -self.Kb / (c * self.La), -self.Ra / self.La],
            ]
        )
        B = np.array([0.0, 0.0, 1.0 / self.La])
        return A, B


def zoh(
    A: NDArray[np.float64], B: NDArray[np.float64], h: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact zero-order-hold maps of ẋ = A·x + B·u over ``h``: x' = Φ·x + Γ·u (B: n × m)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * h)  # [[Φ, Γ], [0, I]]
    return E[:n, :n].copy(), E[:n, n:].copy()


PAPER_KP = 43.0


@dataclass(frozen=True)
class Loop:
    """The drive's position loop: volts per mm of error, optional velocity feed-forward."""

    kp: float = PAPER_KP
    feed_forward: bool = False
    max_volts: float = float("inf")


class Actuator:
    """One leg's drive: exact-discretised motor and screw under its position loop."""

    def __init__(self, motor: Motor = Motor(), loop: Loop = Loop(), step_s: float = 1e-4) -> None:
        self.motor = motor
        self.loop = loop
        self.h = step_s
        A, B = motor.matrices()
        self.phi, gamma = zoh(A, B[:, None], step_s)
        self.gamma = gamma[:, 0]
        self.state = np.zeros(len(B))

    @property
    def position(self) -> float:
        return float(self.state[0])

    @property
    def velocity(self) -> float:
        return float(self.state[1])

    def reset(self, position: float = 0.0) -> None:
        self.state[:] = 0.0
        self.state[0] = position

    def run(self, target: float, duration: float, target_rate: float = 0.0) -> None:
        """Follow ``target`` (mm, moving at ``target_rate`` mm/s) for ``duration`` s."""
        steps = max(round(duration / self.h), 0)
        k_ff = 1.0 / self.motor.gain if self.loop.feed_forward else 0.0
        for _ in range(steps):
            u = self.loop.kp * (target - self.state[0]) + k_ff * target_rate
            u = min(max(u, -self.loop.max_volts), self.loop.max_volts)
            self.state = self.phi @ self.state + self.gamma * u
            target += target_rate * self.h


@dataclass(frozen=True)
class StepResponse:
    """Figures of a unit step response."""

    rise_s: float
    settling_s: float
    overshoot_pct: float
    t: NDArray[np.float64]
    x: NDArray[np.float64]


def step_response(
    motor: Motor = Motor(), kp: float = PAPER_KP, duration: float = 2.0, step_s: float = 1e-4
) -> StepResponse:
    """Response to a unit position step: 10-90 % rise, 2 % settling, overshoot."""
    act = Actuator(motor, Loop(kp=kp), step_s)
    n = round(duration / step_s)
    xs = np.empty(n + 1)
    xs[0] = 0.0
    for k in range(n):
        u = kp * (1.0 - act.state[0])
        act.state = act.phi @ act.state + act.gamma * u
        xs[k + 1] = act.state[0]
    t = np.arange(n + 1) * step_s
    return StepResponse(*figures(t, xs), t, xs)


def figures(t: NDArray, x: NDArray) -> tuple[float, float, float]:
    """10-90 % rise time, 2 % settling time and overshoot (%) of a unit step response."""
    rise = _crossing(t, x, 0.9) - _crossing(t, x, 0.1)
    outside = np.flatnonzero(np.abs(x - 1.0) > 0.02)
    if not len(outside):
        settling = 0.0
    elif outside[-1] + 1 < len(t):
        settling = float(t[outside[-1] + 1])
    else:
        settling = float("inf")  # not settled within the simulated time
    overshoot = max(0.0, (x.max() - 1.0) * 100.0)
    return float(rise), float(settling), float(overshoot)


def _crossing(t: NDArray, x: NDArray, level: float) -> float:
    """First time x reaches ``level`` (linear interpolation between samples)."""
    k = int(np.argmax(x >= level))
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (level - x[k - 1]) / (x[k] - x[k - 1]) * (t[k] - t[k - 1]))


def with_time_constants(
    k_kp: float, tau: float, kp: float = PAPER_KP, base: Motor = Motor()
) -> Motor:
    """Motor constants (Jm, Dm) that give loop gain K·Kp and time constant τ."""
    damping = base.lead_mm * base.Kt * kp / (2 * np.pi * k_kp)  # Ra·Dm + Kt·Kb
    return replace(base, Dm=(damping - base.Kt * base.Kb) / base.Ra, Jm=tau * damping / base.Ra)

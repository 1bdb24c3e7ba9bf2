"""A servo drive's cascaded loops on the paper's motor model, with feed-forward.

The paper's drive (``actuator.py``) closes one proportional loop on position;
a real CiA 402 drive runs cascaded loops at its own servo rate and interpolates
the CSP targets it receives once per SYNC. This module is that drive:

- **Plant**: the paper's DC motor and ball screw (eq. 30) with the armature
  inductance as a third state (eq. 25), Coulomb and viscous friction, and the
  drive's voltage (bus) and current limits. State ``[x mm, v mm/s, i A]``. The
  linear part is stepped by its exact zero-order-hold map over each servo
  period (the voltage is held for the period, as a PWM bridge does); Coulomb
  friction enters as a held torque that may stop the screw within the period
  but never reverse it (stiction).
- **Interpolation** (0x60C2): the target latched at a SYNC is the position due
  one interpolation period later. Between SYNCs the drive runs a cubic Hermite
  segment from the previous target to it; the segment's end velocity is the
  second-order backward difference of the last three targets, its start
  velocity the previous segment's end, so the reference has continuous velocity
  and is exact for any constant-acceleration stream.
- **Loops**, every servo period: position → velocity PI → current PI, with
  velocity feed-forward into the velocity loop, acceleration, viscous and
  Coulomb feed-forward as current, and resistive and back-emf feed-forward as
  voltage. The position loop is proportional near the reference and, far from
  it, commands the speed from which part of the current-limited deceleration
  can still stop (√(2·a·e)), so a far target is not overshot. The speed
  command is held within the bus voltage's reach, the current command to the
  current limit, and the bridge to the bus voltage and to what keeps the
  current within its limit one period ahead by the nominal model. An
  integrator stops integrating while its output, or the bridge, saturates in
  the direction of its error (anti-windup).
- **Honest model**: gains and feed-forward come from the drive's *nominal*
  motor (``ServoLoop.nominal``); the simulated plant (``ServoLoop.plant``) differs from
  it by the stated mismatch.
- **Sensors**: the encoder quantises position (``encoder_counts_per_rev``);
  speed is its backward difference through a first-order filter; the current
  sensor is exact.

Tuning (nominal model, :meth:`ServoLoop.gains`): the current PI's zero cancels
the electrical pole (bandwidth ``current_hz``); the velocity loop crosses over
at ``velocity_hz`` with its integral zero a quarter of that below; the position
gain is a fifth of the velocity bandwidth. The drive computes its
feed-forward from the target stream, so the bus carries nothing more than the
paper's drive needs: one SYNC, six RPDO1s and six TPDO1s per cycle.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np
from numpy.typing import NDArray

from postproc.runtime.compiled import compiled

from .actuator import Motor, zoh


@dataclass(frozen=True)
class Plant:
    """A leg's motor and screw as the drive sees it: eq. 30 constants, friction, limits."""

    motor: Motor
    coulomb_nm: float
    """Coulomb (dry) friction torque at the motor, N·m."""
    volts_max: float
    """Drive bus voltage: the bridge's output is held within ±this, V."""
    amps_max: float
    """Peak current the drive allows, A."""

    def as_dict(self) -> dict[str, float]:
        """Every constant, flat (for reports)."""
        return {**asdict(self.motor), **{k: v for k, v in asdict(self).items() if k != "motor"}}


NOMINAL = Plant(
    motor=Motor(Ra=1.2, La=1.5e-3, Kt=0.1, Kb=0.1, Jm=6.0e-5, Dm=1.0e-4, lead_mm=5.0),
    coulomb_nm=0.02,
    volts_max=48.0,
    amps_max=6.0,
)
"""The drive's model of its leg, as a datasheet and a commissioning run give it: a
small brushed servo motor (Kt = 0.1 N·m/A) on the 5 mm screw. At the machine's leg
limits (100 mm/s, 2000 mm/s²) it needs about 15 V and 2 A of its 48 V and 6 A."""

MISMATCH = {
    "Jm": 1.06,
    "Kt": 0.96,
    "Kb": 0.96,
    "Ra": 1.08,
    "La": 1.05,
    "Dm": 1.3,
    "coulomb_nm": 1.3,
}
"""The simulated plant over the nominal model: 6 % more inertia (load and screw), a
4 % weaker magnet (torque and back-emf constants), a warm winding (+8 % resistance,
+5 % inductance) and 30 % more viscous and Coulomb friction than commissioned."""


def mismatched(nominal: Plant, factors: dict[str, float] = MISMATCH) -> Plant:
    """The plant the simulation runs: ``nominal`` with each named constant scaled."""
    motor_keys = {
        k: nominal.motor.__dict__[k] * f
        for k, f in factors.items()
        if k in Motor.__dataclass_fields__
    }
    rest = {k: getattr(nominal, k) * f for k, f in factors.items() if k not in motor_keys}
    return replace(nominal, motor=replace(nominal.motor, **motor_keys), **rest)


SIMULATED = mismatched(NOMINAL)
"""The plant the servo drive runs on by default."""


@dataclass(frozen=True)
class ServoLoop:
    """The servo drive's loop: rate, bandwidths, feed-forward, models, sensors."""

    servo_hz: float = 8000.0
    current_hz: float = 800.0
    velocity_hz: float = 150.0
    feed_forward: bool = True
    nominal: Plant = NOMINAL
    plant: Plant = SIMULATED
    encoder_counts_per_rev: int = 1 << 17
    speed_filter_hz: float = 2000.0

    def __post_init__(self) -> None:
        if not self.servo_hz >= 2000.0:
            raise ValueError("servo rate must be at least 2 kHz")
        if not 0 < self.velocity_hz < self.current_hz < self.servo_hz / 4:
            raise ValueError("bandwidths must rise from velocity to current, below servo/4")

    def gains(self) -> dict[str, float]:
        """Controller gains from the nominal model (see the module docstring)."""
        m = self.nominal.motor
        c = m.lead_mm / (2 * math.pi)  # mm per rad
        wc, wv = 2 * math.pi * self.current_hz, 2 * math.pi * self.velocity_hz
        kvp = wv * m.Jm / (m.Kt * c)  # A per mm/s: crossover wv on the inertia
        return {
            "kcp_V_per_A": m.La * wc,
            "kci_V_per_As": m.Ra * wc,
            "kvp_A_per_mm_s": kvp,
            "kvi_A_per_mm": kvp * wv / 4,
            "kpp_per_s": wv / 5,
        }

    def as_dict(self) -> dict:
        """The loop for reports: rates, bandwidths, gains and feed-forward."""
        return {
            "kind": "servo",
            "servo_hz": self.servo_hz,
            "current_hz": self.current_hz,
            "velocity_hz": self.velocity_hz,
            "feed_forward": "velocity, acceleration, friction and voltage, "
            "computed in the drive from the target stream"
            if self.feed_forward
            else None,
            "interpolation": "cubic Hermite between CSP targets (0x60C2)",
            **self.gains(),
        }


# parameter vector of the kernel
_H, _T, _Q, _ALPHA, _KPP, _KVP, _KVI, _KCP, _KCI = range(9)
_JN, _DN, _FN, _KTN, _RAN, _KBN, _C, _IMAX, _VMAX, _FC, _STROKE, _AQS, _FF = range(9, 22)
_NIV, _NII, _NIU = range(22, 25)  # the nominal model's current row: i' = a·v + b·i + g·u
_VLIM = 25  # speed command limit, mm/s
_ALIM = 26  # deceleration the position loop plans with, mm/s²
_NPAR = 27
# controller state columns
_PPREV, _VF, _IV, _II, _PREF, _VREF, _VRF, _ULAST, _PEAKU, _PEAKI = range(10)
_NCTL = 10
SPEED_SHARE = 0.8
"""The speed command is held to this share of the no-load speed at the bus voltage."""
ACCEL_SHARE = 0.5
"""The position loop brakes toward a far reference with this share of the acceleration
the current limit gives (the rest is margin for friction and model error)."""
_GUARD = 0.98
"""Share of the current limit the bridge's one-period prediction aims at."""
_STICK_MM_S = 0.05
"""Speed over which the Coulomb feed-forward ramps from zero to full (tanh)."""


@compiled()
def _run(s, ctl, seg, par, phi, gam, ticks, powered, stopping, trace):  # pragma: no cover
    """``ticks`` servo periods of every drive along its segment (p0, v0, p1, v1)."""
    h, T = par[_H], par[_T]
    for k in range(s.shape[0]):
        p0, v0, p1, v1 = seg[k, 0], seg[k, 1], seg[k, 2], seg[k, 3]
        for j in range(ticks):
            x, v, i = s[k, 0], s[k, 1], s[k, 2]
            pm = np.floor(x / par[_Q] + 0.5) * par[_Q]  # encoder
            ctl[k, _VF] += par[_ALPHA] * ((pm - ctl[k, _PPREV]) / h - ctl[k, _VF])
            ctl[k, _PPREV] = pm
            vf = ctl[k, _VF]
            u = 0.0
            if powered[k]:
                if stopping[k]:  # quick stop: decelerate the reference, then hold
                    vr = ctl[k, _VREF]
                    if abs(vr) > par[_AQS] * h:
                        ar = -par[_AQS] if vr > 0 else par[_AQS]
                        pr = ctl[k, _PREF] + (vr + 0.5 * ar * h) * h
                        vr += ar * h
                    else:
                        ar, pr, vr = 0.0, ctl[k, _PREF], 0.0
                    vm_ff, am_ff = vr, ar
                else:
                    pr = _hermite(p0, v0, p1, v1, T, j * h / T)[0]  # at the measurement
                    _, vm_ff, am_ff = _hermite(p0, v0, p1, v1, T, (j + 0.5) * h / T)  # mid-period
                    vr = vm_ff
                # the reference speed seen through the same sensor and filter as the leg's
                ctl[k, _VRF] += par[_ALPHA] * ((pr - ctl[k, _PREF]) / h - ctl[k, _VRF])
                ctl[k, _PREF] = pr
                ctl[k, _VREF] = vr
                ff = par[_FF]
                c = par[_C]
                # position loop: proportional near the reference, and beyond e0 the
                # speed from which the current limit can still stop at it (√(2·a·e))
                e = pr - pm
                ae = abs(e)
                e0 = par[_ALIM] / (par[_KPP] * par[_KPP])
                vp = par[_KPP] * ae if ae <= e0 else math.sqrt(2.0 * par[_ALIM] * (ae - 0.5 * e0))
                vc = ff * ctl[k, _VRF] + (vp if e >= 0 else -vp)
                vc = min(max(vc, -par[_VLIM]), par[_VLIM])  # what the bus voltage can reach
                ev = vc - vf
                iff = (
                    par[_JN] * am_ff / c
                    + par[_DN] * vm_ff / (c * c)
                    + par[_FN] * np.tanh(vm_ff / _STICK_MM_S)
                ) / par[_KTN]
                iu = ff * iff + par[_KVP] * ev + ctl[k, _IV]
                ic = min(max(iu, -par[_IMAX]), par[_IMAX])
                # anti-windup: no integration while the current command or the bridge
                # (the last period's voltage) is saturated in the error's direction
                held = (ic != iu and (iu > ic) == (ev > 0)) or (
                    abs(ctl[k, _ULAST]) >= par[_VMAX] and (ctl[k, _ULAST] > 0) == (ev > 0)
                )
                if not held:
                    ctl[k, _IV] += h * par[_KVI] * ev
                ei = ic - i
                uu = ff * (par[_RAN] * ic + par[_KBN] * vm_ff / c) + par[_KCP] * ei + ctl[k, _II]
                # the bridge: within the bus voltage, and within what keeps the current
                # inside its limit at the period's end by the nominal model, less a
                # guard band for the model's error
                free = par[_NIV] * v + par[_NII] * i
                hi = min(par[_VMAX], (_GUARD * par[_IMAX] - free) / par[_NIU])
                lo = max(-par[_VMAX], (-_GUARD * par[_IMAX] - free) / par[_NIU])
                u = min(max(uu, lo), hi) if lo <= hi else 0.0
                if u == uu or (uu > u) != (ei > 0):
                    ctl[k, _II] += h * par[_KCI] * ei
                ctl[k, _ULAST] = u
            else:
                ctl[k, _IV] = 0.0
                ctl[k, _II] = 0.0
                ctl[k, _ULAST] = 0.0
                ctl[k, _PREF] = x
                ctl[k, _VREF] = 0.0
                ctl[k, _VRF] = 0.0
            # the plant over one period: the linear part, then Coulomb friction held
            n0 = phi[0, 0] * x + phi[0, 1] * v + phi[0, 2] * i + gam[0, 0] * u
            n1 = phi[1, 0] * x + phi[1, 1] * v + phi[1, 2] * i + gam[1, 0] * u
            n2 = phi[2, 0] * x + phi[2, 1] * v + phi[2, 2] * i + gam[2, 0] * u
            if n1 != 0.0:
                f = par[_FC] if n1 > 0 else -par[_FC]
                a = 1.0
                if (n1 + gam[1, 1] * f > 0) != (n1 > 0):  # it stops within the period
                    a = -n1 / (gam[1, 1] * f)
                n0 += a * gam[0, 1] * f
                n1 = 0.0 if a < 1.0 else n1 + gam[1, 1] * f
                n2 += a * gam[2, 1] * f
            if n0 < 0.0 or n0 > par[_STROKE]:  # the screw's end stops
                n0 = min(max(n0, 0.0), par[_STROKE])
                n1 = 0.0
            s[k, 0] = n0
            s[k, 1] = n1
            s[k, 2] = n2
            ctl[k, _PEAKU] = max(ctl[k, _PEAKU], abs(u))
            ctl[k, _PEAKI] = max(ctl[k, _PEAKI], abs(n2))
            if trace.shape[0] > j:
                trace[j] = n0


@compiled()
def _hermite(p0, v0, p1, v1, T, tau):  # pragma: no cover
    """Position, speed and acceleration of the cubic Hermite segment at ``tau`` ∈ [0, 1]."""
    t2 = tau * tau
    t3 = t2 * tau
    p = (2 * t3 - 3 * t2 + 1) * p0 + (t3 - 2 * t2 + tau) * T * v0 + (3 * t2 - 2 * t3) * p1
    p += (t3 - t2) * T * v1
    v = 6 * (t2 - tau) * (p0 - p1) / T + (3 * t2 - 4 * tau + 1) * v0 + (3 * t2 - 2 * tau) * v1
    a = (12 * tau - 6) * (p0 - p1) / (T * T) + ((6 * tau - 4) * v0 + (6 * tau - 2) * v1) / T
    return p, v, a


def plant_maps(plant: Plant, h: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact zero-order-hold maps over ``h`` s: s' = Φ·s + Γ·[u, τ_coulomb]."""
    m = plant.motor
    if m.La <= 0:
        raise ValueError("the servo plant needs the armature inductance La > 0")
    A, B_u = m.matrices()  # state [x, v, i]
    B_coulomb = np.array([0.0, -m.lead_mm / (2 * math.pi) / m.Jm, 0.0])
    return zoh(A, np.column_stack([B_u, B_coulomb]), h)


class ServoPhysics:
    """All drives' servo loops and plants, one bus cycle (interpolation period) at a time."""

    def __init__(
        self, n: int, cycle_s: float, loop: ServoLoop, stroke_mm: float, quick_stop_mm_s2: float
    ) -> None:
        self.loop = loop
        self.state = np.zeros((n, 3))
        self.ctl = np.zeros((n, _NCTL))
        self.history = np.zeros((n, 3))  # previous target, the one before, its end speed
        self.stroke = stroke_mm
        self.quick_stop = quick_stop_mm_s2
        self.set_period(cycle_s)
        self._compile()

    def _compile(self) -> None:
        """Compile (or load) the servo kernel now, with the types :meth:`step` passes, and
        run it for no period: from a cold cache compiling takes seconds, longer than a
        master waits for the first cycle's answers."""
        idle = np.zeros(len(self.state), dtype=bool)
        seg = np.zeros((len(self.state), 4))
        _run(self.state, self.ctl, seg, self.par, self.phi, self.gam, 0, idle, idle, _NO_TRACE)

    def set_period(self, cycle_s: float) -> None:
        """The interpolation period (0x60C2): a whole number of servo periods fits in it."""
        self.ticks = max(1, round(cycle_s * self.loop.servo_hz))
        h = cycle_s / self.ticks
        self.phi, self.gam = plant_maps(self.loop.plant, h)
        nm, g, pl = self.loop.nominal.motor, self.loop.gains(), self.loop.plant
        par = np.zeros(_NPAR)
        par[_H], par[_T] = h, cycle_s
        par[_Q] = pl.motor.lead_mm / self.loop.encoder_counts_per_rev
        par[_ALPHA] = 1.0 - math.exp(-2 * math.pi * self.loop.speed_filter_hz * h)
        par[_KPP], par[_KVP], par[_KVI] = g["kpp_per_s"], g["kvp_A_per_mm_s"], g["kvi_A_per_mm"]
        par[_KCP], par[_KCI] = g["kcp_V_per_A"], g["kci_V_per_As"]
        par[_JN], par[_DN], par[_FN], par[_KTN] = nm.Jm, nm.Dm, self.loop.nominal.coulomb_nm, nm.Kt
        par[_RAN], par[_KBN], par[_C] = nm.Ra, nm.Kb, nm.lead_mm / (2 * math.pi)
        par[_IMAX], par[_VMAX] = self.loop.nominal.amps_max, self.loop.nominal.volts_max
        par[_FC], par[_STROKE], par[_AQS] = pl.coulomb_nm, self.stroke, self.quick_stop
        par[_FF] = 1.0 if self.loop.feed_forward else 0.0
        nphi, ngam = plant_maps(self.loop.nominal, h)
        par[_NIV], par[_NII], par[_NIU] = nphi[2, 1], nphi[2, 2], ngam[2, 0]
        par[_VLIM] = SPEED_SHARE * self.loop.nominal.volts_max * par[_C] / nm.Kb
        par[_ALIM] = ACCEL_SHARE * par[_C] * nm.Kt * self.loop.nominal.amps_max / nm.Jm
        self.par = par
        self.cycle_s = cycle_s

    def reset(self, k: int, position: float) -> None:
        """Drive k enabled where it stands: no reference jump, integrators cleared."""
        self.history[k] = (position, position, 0.0)
        self.ctl[k, :_PEAKU] = (position, 0.0, 0.0, 0.0, position, 0.0, 0.0, 0.0)

    def step(self, target: NDArray, powered: NDArray, stopping: NDArray) -> None:
        """One interpolation period toward ``target`` (mm), due at its end."""
        hist, T = self.history, self.cycle_s
        end_speed = (3.0 * target - 4.0 * hist[:, 0] + hist[:, 1]) / (2.0 * T)
        seg = np.column_stack([hist[:, 0], hist[:, 2], target, end_speed])
        _run(
            self.state,
            self.ctl,
            seg,
            self.par,
            self.phi,
            self.gam,
            self.ticks,
            powered,
            stopping,
            _NO_TRACE,
        )
        moving = powered & ~stopping
        hist[moving, 1] = hist[moving, 0]
        hist[moving, 0] = target[moving]
        hist[moving, 2] = end_speed[moving]
        held = ~moving  # quick stop or unpowered: the next enable resets from the position
        hist[held, 0] = hist[held, 1] = self.state[held, 0]
        hist[held, 2] = 0.0

    def peaks(self) -> dict[str, float]:
        """The largest bridge voltage and motor current so far, over all drives."""
        return {
            "peak_volts": float(self.ctl[:, _PEAKU].max()),
            "peak_amps": float(self.ctl[:, _PEAKI].max()),
        }


_NO_TRACE = np.zeros(0)


def step_response(loop: ServoLoop = ServoLoop(), step_mm: float = 0.1, duration: float = 0.2):
    """The position loop's response to a target step (no interpolation, no feed-forward).

    The step is small enough that nothing saturates at the default tuning, so the
    figures are the loops' own. Returns ``actuator.StepResponse``.
    """
    from .actuator import StepResponse, figures

    physics = ServoPhysics(1, 1.0 / loop.servo_hz, replace(loop, feed_forward=False), 1e9, 0.0)
    physics.state[0, 0] = 1.0  # away from the end stop
    physics.reset(0, 1.0)
    ticks = round(duration * loop.servo_hz)
    trace = np.zeros(ticks)
    seg = np.array([[1.0 + step_mm, 0.0, 1.0 + step_mm, 0.0]])
    on = np.ones(1, dtype=bool)
    _run(
        physics.state,
        physics.ctl,
        seg,
        physics.par,
        physics.phi,
        physics.gam,
        ticks,
        on,
        ~on,
        trace,
    )
    t = np.arange(ticks + 1) / loop.servo_hz
    x = np.concatenate([[0.0], (trace - 1.0) / step_mm])
    return StepResponse(*figures(t, x), t, x)

"""Six simulated CiA 402 leg drives on one CAN bus, answering like real servo drives.

Each drive is a canopen ``LocalNode`` built from the shipped EDS (SDO server,
NMT slave with heartbeat producer, EMCY producer) plus what ``LocalNode`` does
not do: the CiA 402 state machine, and a SYNC-locked cycle. On every SYNC each
drive integrates its actuator over the cycle just ended toward the target it
was holding, answers TPDO1 (statusword, position actual value), then takes the
target received since (RPDO1). Targets outside the software position limits
(0x607D) or a position further than the following-error window (0x6065) from
the target raise EMCY (0x8612, 0x8611) and put the drive in FAULT, where the
motor is unpowered. The physics of all six drives is one vectorised model.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass, field

import canopen
import numpy as np
from numpy.typing import NDArray

from postproc.canbus import protocol as p
from postproc.machine import Machine

from .actuator import Actuator, Loop, Motor
from .servo import ServoLoop, ServoPhysics

log = logging.getLogger("hexapod.sim")


class CyclePhysics:
    """All drives' states under the paper's loop, advanced one bus cycle at a time.

    Within a cycle the setpoint is held (the drive latched it at SYNC) and the
    position loop closes every internal step h; the whole cycle is then one
    matrix: s' = Ψ·s + ω_r·r + ω_f·ṙ (ṙ: the setpoint's rate over the last cycle,
    for feed-forward). Speeds are then held to the actuator's limit and positions
    to the stroke. A quick-stopped drive holds where it stands.
    """

    def __init__(
        self,
        n: int,
        cycle_s: float,
        motor: Motor,
        loop: Loop,
        step_s: float,
        stroke_mm: float,
        max_speed: float,
    ) -> None:
        self.motor, self.loop, self.step_s = motor, loop, step_s
        self.state = np.zeros((n, len(motor.matrices()[1])))
        self.last = np.zeros(n)  # the previous cycle's target, for the feed-forward rate
        self.stroke = stroke_mm
        self.max_speed = max_speed
        self.set_period(cycle_s)

    def set_period(self, cycle_s: float) -> None:
        """The cycle the maps span (the interpolation period, 0x60C2)."""
        act = Actuator(self.motor, self.loop, self.step_s)
        m = max(1, round(cycle_s / self.step_s))
        k_ff = 1.0 / self.motor.gain if self.loop.feed_forward else 0.0
        c = np.zeros(len(act.state))
        c[0] = 1.0
        closed = act.phi - self.loop.kp * np.outer(act.gamma, c)  # one internal step
        self.psi = np.linalg.matrix_power(closed, m)
        self.psi_free = np.linalg.matrix_power(act.phi, m)  # unpowered: u = 0
        acc = sum(np.linalg.matrix_power(closed, j) for j in range(m))
        self.w_r = acc @ act.gamma * self.loop.kp
        self.w_f = acc @ act.gamma * k_ff
        self.cycle_s = cycle_s

    def reset(self, k: int, position: float) -> None:
        """Drive k enabled where it stands: its target starts there, at rest."""
        self.last[k] = position

    def step(self, target: NDArray, powered: NDArray, stopping: NDArray) -> None:
        """One cycle: powered drives follow ``target`` (mm); the others coast (u = 0)."""
        s = self.state
        target = np.where(stopping, s[:, 0], target)
        rate = np.where(stopping, 0.0, (target - self.last) / self.cycle_s)
        self.last = np.where(powered, target, s[:, 0])
        moved = s @ self.psi.T + np.outer(target, self.w_r) + np.outer(rate, self.w_f)
        coast = s @ self.psi_free.T
        s[:] = np.where(powered[:, None], moved, coast)
        np.clip(s[:, 1], -self.max_speed, self.max_speed, out=s[:, 1])
        low, high = s[:, 0] < 0.0, s[:, 0] > self.stroke
        s[low, 0], s[high, 0] = 0.0, self.stroke
        s[low | high, 1] = 0.0


@dataclass
class DriveState:
    """One drive's CiA 402 side: power state, words, targets, fault."""

    state: p.State = p.State.SWITCH_ON_DISABLED
    controlword: int = 0
    target: int = 0  # counts, latched at SYNC
    pending: int | None = None  # counts, received since the last SYNC
    following_error: bool = False
    emcy: list[int] = field(default_factory=list)


class DriveBank:
    """The six drives of one bed on one canopen ``Network`` (already connected)."""

    def __init__(
        self,
        network: canopen.Network,
        machine: Machine,
        node_ids: tuple[int, ...] = (1, 2, 3, 4, 5, 6),
        cycle_s: float | None = None,
        motor: Motor | None = None,
        loop: Loop | None = None,
        step_s: float = 1e-4,
        start_mm: NDArray | None = None,
    ) -> None:
        self.network = network
        self.machine = machine
        self.ids = tuple(node_ids)
        self.cycle_s = cycle_s or machine.cycle_s
        stroke = machine.stroke
        loop = loop or Loop()
        if isinstance(loop, ServoLoop):
            self.physics = ServoPhysics(
                len(self.ids), self.cycle_s, loop, stroke, machine.spec.legs.max_accel_mm_s2
            )
        else:
            self.physics = CyclePhysics(
                len(self.ids),
                self.cycle_s,
                motor or Motor(),
                loop,
                step_s,
                stroke,
                machine.spec.legs.max_speed_mm_s,
            )
        if start_mm is not None:
            self.physics.state[:, 0] = start_mm
        for k in range(len(self.ids)):
            self.physics.reset(k, float(self.physics.state[k, 0]))
        self.drives = {nid: DriveState() for nid in self.ids}
        self.lock = threading.Lock()
        self.nodes: dict[int, canopen.LocalNode] = {}
        self.syncs = 0
        eds = str(p.eds_path())
        for k, nid in enumerate(self.ids):
            node = canopen.LocalNode(nid, eds)
            network.add_node(node)
            node.add_read_callback(
                lambda index, subindex, od, k=k, nid=nid: self._read(k, nid, index)
            )
            node.add_write_callback(
                lambda index, subindex, od, data, nid=nid: self._write(nid, index, data)
            )
            node.sdo[0x607D][2].raw = p.mm_to_counts(stroke)
            node.sdo[0x60C2][1].raw, node.sdo[0x60C2][2].raw = p.interpolation_period(self.cycle_s)
            node.sdo[0x6085].raw = p.mm_to_counts(machine.spec.legs.max_accel_mm_s2)
            network.subscribe(p.RPDO1_BASE + nid, self._on_rpdo)
            self.nodes[nid] = node
            self.drives[nid].target = p.mm_to_counts(float(self.physics.state[k, 0]))
        network.subscribe(p.SYNC_ID, self._on_sync)

    def boot(self) -> None:
        """Power-on: each node sends its boot-up message and enters PRE-OPERATIONAL."""
        for node in self.nodes.values():
            node.nmt.send_command(0x81)  # reset node: INITIALISING, sends the boot-up message
            node.nmt.send_command(0x80)  # -> PRE-OPERATIONAL, starts the heartbeat (0x1017)

    def positions_mm(self) -> NDArray:
        return self.physics.state[:, 0].copy()

    # -- object dictionary ------------------------------------------------------

    def _read(self, k: int, nid: int, index: int):
        d = self.drives[nid]
        if index == 0x6041:
            return self._statusword(d)
        if index == 0x6064:
            return p.mm_to_counts(float(self.physics.state[k, 0]))
        if index == 0x606C:
            return p.mm_to_counts(float(self.physics.state[k, 1]))
        if index == 0x6061:
            return self.nodes[nid].sdo[0x6060].raw
        return None

    def _write(self, nid: int, index: int, data: bytes) -> None:
        if index == 0x6040:
            with self.lock:
                self._control(nid, int.from_bytes(data[:2], "little"))

    # -- CiA 402 ----------------------------------------------------------------

    def _statusword(self, d: DriveState) -> int:
        word = d.state.bits | (1 << 9)  # remote
        if d.following_error:
            word |= p.SW_FOLLOWING_ERROR
        return word

    def _control(self, nid: int, cw: int) -> None:
        """The CiA 402 power state machine (transitions 2-16), on every controlword."""
        d = self.drives[nid]
        S = p.State
        rising_reset = bool(cw & 0x80) and not (d.controlword & 0x80)
        d.controlword = cw
        if d.state in (S.FAULT, S.FAULT_REACTION_ACTIVE):
            if rising_reset:
                d.state, d.following_error = S.SWITCH_ON_DISABLED, False
            return
        if cw & 0x02 == 0:  # disable voltage
            d.state = S.SWITCH_ON_DISABLED
        elif cw & 0x04 == 0:  # quick stop
            d.state = (
                S.QUICK_STOP_ACTIVE
                if d.state == S.OPERATION_ENABLED
                else (S.SWITCH_ON_DISABLED if d.state != S.QUICK_STOP_ACTIVE else d.state)
            )
        elif cw & 0x0F == 0x06:  # shutdown
            if d.state in (S.SWITCH_ON_DISABLED, S.SWITCHED_ON, S.OPERATION_ENABLED):
                d.state = S.READY_TO_SWITCH_ON
        elif cw & 0x0F == 0x07:  # switch on
            if d.state == S.READY_TO_SWITCH_ON:
                d.state = S.SWITCHED_ON
        elif cw & 0x0F == 0x0F and d.state in (S.SWITCHED_ON, S.QUICK_STOP_ACTIVE):  # enable
            k = self.ids.index(nid)
            d.target = p.mm_to_counts(float(self.physics.state[k, 0]))  # no jump on enable
            self.physics.reset(k, p.counts_to_mm(d.target))
            self._configure(self.nodes[nid])
            d.pending = None
            d.state = S.OPERATION_ENABLED

    def _configure(self, node: canopen.LocalNode) -> None:
        """At enable: the interpolation period (0x60C2) and quick-stop deceleration (0x6085)."""
        period = p.period_of(node.sdo[0x60C2][1].raw, node.sdo[0x60C2][2].raw)
        if period > 0 and abs(period - self.physics.cycle_s) > 1e-12:
            self.physics.set_period(period)
        if isinstance(self.physics, ServoPhysics):  # the paper's loop holds where it stands
            self.physics.quick_stop = p.counts_to_mm(node.sdo[0x6085].raw)

    def _fault(self, nid: int, code: int) -> None:
        d = self.drives[nid]
        d.state = p.State.FAULT
        d.emcy.append(code)
        node = self.nodes[nid]
        node.sdo[0x603F].raw = code
        node.emcy.send(code, 0x01 | 0x80)

    def _on_rpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        nid = can_id - p.RPDO1_BASE
        if self.nodes[nid].nmt.state != "OPERATIONAL":
            return
        try:
            cw, target = p.unpack_pdo(data)
        except ValueError:
            log.warning("node %d: RPDO1 of %d bytes ignored", nid, len(data))
            return
        with self.lock:
            self._control(nid, cw)
            self.drives[nid].pending = target

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self.lock:
            self.sync()

    def sync(self) -> None:
        """One SYNC: integrate the cycle, answer TPDO1s, latch the new targets."""
        S = p.State
        n = len(self.ids)
        target = np.empty(n)
        powered = np.zeros(n, dtype=bool)
        stopping = np.zeros(n, dtype=bool)
        for k, nid in enumerate(self.ids):
            d = self.drives[nid]
            powered[k] = d.state in (S.OPERATION_ENABLED, S.QUICK_STOP_ACTIVE)
            stopping[k] = d.state == S.QUICK_STOP_ACTIVE  # brought to rest, then held
            target[k] = p.counts_to_mm(d.target) if powered[k] else self.physics.state[k, 0]
        self.physics.step(target, powered, stopping)
        self.syncs += 1
        limits = (0, p.mm_to_counts(self.machine.stroke))
        for k, nid in enumerate(self.ids):
            d = self.drives[nid]
            node = self.nodes[nid]
            actual = p.mm_to_counts(float(self.physics.state[k, 0]))
            if d.state == S.OPERATION_ENABLED:
                window = int(node.sdo[0x6065].raw)
                d.following_error = abs(d.target - actual) > window
                if d.following_error:
                    self._fault(nid, p.EMCY_FOLLOWING_ERROR)
            if node.nmt.state == "OPERATIONAL":
                self.network.send_message(
                    p.TPDO1_BASE + nid, p.pack_tpdo(self._statusword(d), actual)
                )
            if d.pending is not None and d.state == S.OPERATION_ENABLED:
                lo = int(node.sdo[0x607D][1].raw)
                hi = int(node.sdo[0x607D][2].raw)
                if not (max(lo, limits[0]) <= d.pending <= min(hi, limits[1])):
                    self._fault(nid, p.EMCY_REFERENCE_LIMIT)
                else:
                    d.target = d.pending
            d.pending = None


@dataclass(frozen=True)
class DriveConfig:
    """The simulated drives: their node ids and the loop each runs."""

    node_ids: tuple[int, ...] = (1, 2, 3, 4, 5, 6)
    loop: Loop | ServoLoop = field(default_factory=Loop)


def start_drives(
    bus, machine: Machine, config: DriveConfig, cycle_s: float
) -> tuple[DriveBank, canopen.Network]:
    """A DriveBank on ``bus`` at the machine's home pose, booted."""
    import can

    from postproc.machine import kinematics as kin

    net = canopen.Network(bus)
    net.notifier = can.Notifier(bus, net.listeners, 0.1)
    home = kin.inverse(machine, machine.home)[0] - machine.retracted
    bank = DriveBank(
        net, machine, config.node_ids, cycle_s=cycle_s, loop=config.loop, start_mm=home
    )
    bank.boot()
    return bank, net


def stop_drives(bank: DriveBank, net: canopen.Network) -> None:
    """Silence the drives (no more heartbeats) and stop their listener."""
    for node in bank.nodes.values():
        node.nmt.stop_heartbeat()
    net.notifier.stop()

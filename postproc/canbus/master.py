"""The CANopen master: brings six CiA 402 drives up and streams leg setpoints to them.

``canopen`` does NMT, SDO and EMCY; the cyclic part is ours (canopen's
``BaseNode402`` sends no synchronous RPDO by itself): per cycle one SYNC, then
each node's RPDO1 with controlword and target position. Every TPDO1 is watched
(fault and following-error bits, missing answers), so are heartbeats and EMCY;
on any fault the master quick-stops every drive and stops with the reason.
Targets are checked against the stroke before they are encoded: no frame
outside the machine's limits ever leaves it.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import canopen
import numpy as np
from canopen.sdo import SdoAbortedError, SdoCommunicationError
from numpy.typing import NDArray

from ..machine import Machine
from . import protocol as p
from .cycle_stats import CycleStats

SYNCS_KEPT = 64
"""Periodic SYNC times the master keeps: a master more cycles behind than this counts
its cycle late without reading the time (the memory stays bounded however long the job)."""


def wait_until(due: float, spin_s: float) -> None:
    """Return at ``due`` (perf_counter time): sleep until ``spin_s`` before it, spin the rest."""
    wait = due - time.perf_counter()
    if wait > spin_s:
        time.sleep(wait - spin_s)
    while time.perf_counter() < due:
        pass


class StreamError(Exception):
    """The stream was stopped: a drive fault, a lost drive, or a bad setpoint."""

    def __init__(self, message: str, node: int | None = None, cycle: int | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.node = node
        self.cycle = cycle
        self.quick_stopped = False
        """Set by :meth:`Master.stream`, which quick-stops every drive before raising."""

    def __str__(self) -> str:
        where = f"node {self.node}: " if self.node is not None else ""
        when = f" (cycle {self.cycle})" if self.cycle is not None else ""
        return f"{where}{self.message}{when}"


@dataclass
class MasterConfig:
    """How the master drives the bus."""

    node_ids: tuple[int, ...] = (1, 2, 3, 4, 5, 6)
    heartbeat_ms: int = 50
    """Heartbeat the drives are told to produce (0x1017); 3 missed periods is a loss."""
    following_window_mm: float = 20.0
    lockstep: bool = False
    """Wait for every drive's answer each cycle instead of keeping wall-clock time
    (simulation and tests: deterministic and as fast as the drives answer)."""
    answer_timeout_s: float = 2.0
    sdo_timeout_s: float = 1.0
    """How long an SDO request waits for the drive's answer (canopen's own 0.3 s is
    tight for drives on a busy or emulated host)."""
    missing_cycles: int = 3
    """A drive that has not answered for this many cycles, and for four heartbeat periods
    (so that a dead drive is reported as its heartbeat lost), is lost."""
    periodic_sync: bool = False
    """SYNC from python-can's send_periodic (the kernel's BCM on SocketCAN); the master
    follows each SYNC it sees instead of keeping time itself."""
    spin_s: float = 0.0002
    """The master's own SYNC: it sleeps until this long before a SYNC is due and spins
    the rest, since the OS wakes a sleeper up to ~0.1 ms late (at 1 kHz: up to 20 % of
    a core for the 97.8 → 99.3 % on-time share measured in benchmarks/can.py)."""
    late_fraction: float = 0.2
    """A cycle is late when its SYNC leaves this fraction of a period after its time
    (master's own SYNC), or when its setpoints leave with less than this fraction of a
    period to go before the next SYNC (periodic SYNC: its timing is the BCM's)."""


class Setpoints:
    """Leg lengths (mm) to target counts, refusing anything outside the stroke."""

    def __init__(self, machine: Machine) -> None:
        self.retracted = machine.retracted
        self.max_counts = p.mm_to_counts(machine.stroke)

    def encode(self, lengths: NDArray[np.float64]) -> NDArray[np.int64]:
        """Counts (n, 6) for lengths (n, 6); StreamError if any is outside 0..stroke."""
        lengths = np.asarray(lengths, dtype=np.float64)
        ext = lengths - self.retracted
        half = 0.5 / p.COUNTS_PER_MM
        inside = (ext >= -half) & (ext < self.max_counts / p.COUNTS_PER_MM + half)  # NaN: False
        counts = np.rint(np.where(inside, ext, 0.0) * p.COUNTS_PER_MM).astype(np.int64)
        bad = ~inside | (counts < 0) | (counts > self.max_counts)
        if bad.any():
            k, leg = np.argwhere(bad)[0]
            raise StreamError(
                f"setpoint {lengths[k, leg]:.4f} mm for leg {leg + 1} is outside the stroke "
                f"{self.retracted:g}..{self.retracted + self.max_counts / p.COUNTS_PER_MM:g} mm"
            )
        return counts


class Master:
    """One bus, six drives. Use as a context manager; :meth:`stream` runs a job."""

    answer_delay = 1
    """A target sent before SYNC k is latched there and due one interpolation period
    (0x60C2, one cycle) later, so the answer at SYNC k+1 shows whether it was reached."""

    def __init__(
        self,
        bus,
        machine: Machine,
        config: MasterConfig | None = None,
        cycle_s: float | None = None,
    ) -> None:
        self.machine = machine
        self.cfg = config or MasterConfig()
        self.cycle_s = cycle_s or machine.cycle_s
        self.setpoints = Setpoints(machine)
        self.network = canopen.Network(bus)
        self.network.notifier = None
        self.ids = self.cfg.node_ids
        self.nodes: dict[int, canopen.RemoteNode] = {}
        self.cond = threading.Condition()
        self.tpdo: dict[int, tuple[int, int, int]] = {}  # node -> (cycle, statusword, counts)
        self.heartbeat: dict[int, float] = {}
        """Each node's latest heartbeat: its bus time with periodic SYNC, else when heard."""
        self.emcy: list[tuple[int, int]] = []
        self.cycle = -1
        self.recorded: list[list[int]] = []
        self._missing = max(
            self.cfg.missing_cycles, math.ceil(4 * self.cfg.heartbeat_ms / 1000.0 / self.cycle_s)
        )
        self.syncs = 0
        self.sync_times: deque[float] = deque(maxlen=SYNCS_KEPT)
        self._sync_sent = 0.0  # perf_counter time of the master's own latest SYNC
        self._start_counts = [0] * len(self.ids)
        self.commanded: dict[int, int] = {}  # node -> the last target sent to it (counts)
        self.record = False
        self.start: NDArray | None = None

    def __enter__(self) -> Master:
        import can

        self.network.notifier = can.Notifier(self.network.bus, self.network.listeners, 0.1)
        eds = str(p.eds_path())
        for nid in self.ids:
            node = canopen.RemoteNode(nid, eds)
            node.sdo.RESPONSE_TIMEOUT = self.cfg.sdo_timeout_s
            self.network.add_node(node)
            self.nodes[nid] = node
            self.network.subscribe(p.TPDO1_BASE + nid, self._on_tpdo)
            self.network.subscribe(p.HEARTBEAT_BASE + nid, self._on_heartbeat)
            self.network.subscribe(p.EMCY_BASE + nid, self._on_emcy)
        self.network.subscribe(p.SYNC_ID, self._on_sync)
        return self

    def __exit__(self, *exc) -> None:
        if self.network.notifier is not None:
            self.network.notifier.stop()
        self.network.notifier = None

    # -- listeners (the notifier's thread) --------------------------------------

    def _on_tpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        nid = can_id - p.TPDO1_BASE
        try:
            word, counts = p.unpack_pdo(data)
        except ValueError:
            return
        with self.cond:
            self.tpdo[nid] = (self.cycle, word, counts)
            self.cond.notify_all()

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        """A SYNC seen on the bus (only heard when periodic: the BCM's, or our own echo)."""
        if not self.cfg.periodic_sync:
            return
        with self.cond:
            self.cycle = self.syncs
            self.syncs += 1
            self.sync_times.append(timestamp or time.time())  # the frame's bus time
            self.cond.notify_all()

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        """With periodic SYNC a heartbeat is timed on the bus's clock, like the SYNCs, so
        that a master whose listener runs behind (a busy host) sees a dead drive's silence
        as it is on the bus, not shortened by its own backlog."""
        at = (timestamp or time.time()) if self.cfg.periodic_sync else time.monotonic()
        with self.cond:
            self.heartbeat[can_id - p.HEARTBEAT_BASE] = at

    def _on_emcy(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) >= 2:
            code = int.from_bytes(data[:2], "little")
            if code:
                with self.cond:
                    self.emcy.append((can_id - p.EMCY_BASE, code))
                    self.cond.notify_all()

    # -- bring-up ---------------------------------------------------------------

    def bring_up(self) -> NDArray[np.float64]:
        """NMT, SDO configuration and the CiA 402 sequence to OPERATION ENABLED.

        Returns the drives' actual lengths (mm).
        """
        net = self.network
        net.nmt.send_command(0x80)  # all nodes: enter PRE-OPERATIONAL
        time.sleep(0.05)
        limits = (0, self.setpoints.max_counts)
        for nid, node in self.nodes.items():
            try:
                sdo = node.sdo
                sdo[0x1017].raw = self.cfg.heartbeat_ms
                sdo[0x6060].raw = p.MODE_CSP
                sdo[0x6065].raw = p.mm_to_counts(self.cfg.following_window_mm)
                period = p.interpolation_period(self.cycle_s)  # a target's due time
                sdo[0x60C2][1].raw, sdo[0x60C2][2].raw = period
                sdo[0x6085].raw = p.mm_to_counts(self.machine.spec.legs.max_accel_mm_s2)
                sdo[0x607D][1].raw = limits[0]
                sdo[0x607D][2].raw = limits[1]
                if p.State.of(sdo[0x6041].raw) in (p.State.FAULT, p.State.FAULT_REACTION_ACTIVE):
                    sdo[0x6040].raw = p.CW_DISABLE_VOLTAGE
                    sdo[0x6040].raw = p.CW_FAULT_RESET
                sdo[0x6040].raw = p.CW_DISABLE_VOLTAGE  # from wherever it was (e.g. quick stop)
                for cw, want in (
                    (p.CW_SHUTDOWN, p.State.READY_TO_SWITCH_ON),
                    (p.CW_SWITCH_ON, p.State.SWITCHED_ON),
                    (p.CW_ENABLE_OPERATION, p.State.OPERATION_ENABLED),
                ):
                    sdo[0x6040].raw = cw
                    got = p.State.of(sdo[0x6041].raw)
                    if got != want:
                        raise StreamError(f"drive went to {got.name}, not {want.name}", nid)
                if sdo[0x6061].raw != p.MODE_CSP:
                    raise StreamError("drive does not report cyclic synchronous position mode", nid)
            except (SdoAbortedError, SdoCommunicationError) as exc:
                raise StreamError(f"SDO failed: {exc}", nid) from None
        net.nmt.state = "OPERATIONAL"  # NMT start, all nodes
        deadline = time.monotonic() + 1.0
        for nid in self.ids:
            while time.monotonic() < deadline and nid not in self.heartbeat:
                time.sleep(0.005)
        counts = [self.nodes[nid].sdo[0x6064].raw for nid in self.ids]
        self._start_counts = counts
        self.start = self.setpoints.retracted + np.array(counts, dtype=np.float64) / p.COUNTS_PER_MM
        return self.start

    # -- streaming ------------------------------------------------------------------

    def stream(self, blocks: Iterable[NDArray[np.float64]], record: bool = False) -> CycleStats:
        """Stream blocks of leg lengths (n, 6), one row per cycle; returns the clock stats.

        With ``record`` the actual lengths answered at every SYNC are kept, to be
        taken with :meth:`take_actual` (the caller may take them between blocks).
        Whatever stops the stream (a StreamError), every drive is quick-stopped
        first, while the periodic SYNC, if any, still runs.
        """
        stats = CycleStats(self.cycle_s)
        self.record = record
        rows = self._rows(blocks)
        task = None
        try:
            first = next(rows, None)
            if first is None:
                return stats
            if self.start is not None:
                gap = np.abs(self.setpoints.retracted + first / p.COUNTS_PER_MM - self.start).max()
                if gap > self.cfg.following_window_mm / 2:
                    raise StreamError(
                        f"the bed is {gap:.3f} mm (leg length) from the program's first pose; "
                        "bring it there before streaming"
                    )
            self._send_targets(p.CW_ENABLE_OPERATION, first)
            if self.cfg.periodic_sync:
                import can

                with self.cond:
                    self.syncs = 0
                    self.sync_times.clear()
                sync = can.Message(arbitration_id=p.SYNC_ID, is_extended_id=False, data=b"")
                task = self.network.bus.send_periodic(sync, self.cycle_s)
            t0 = time.perf_counter()
            k = 0
            for nxt in rows:
                self._cycle(k, t0, stats)
                self._send_targets(p.CW_ENABLE_OPERATION, nxt)
                self._score_response(k, stats)
                k += 1
            self._cycle(k, t0, stats)
        except StreamError as exc:
            self.quick_stop()
            exc.quick_stopped = True
            raise
        finally:
            if task is not None:
                task.stop()
        return stats

    def _rows(self, blocks: Iterable[NDArray[np.float64]]) -> Iterator[NDArray[np.int64]]:
        for block in blocks:
            yield from self.setpoints.encode(block)

    def _send_targets(self, cw: int, counts: NDArray[np.int64]) -> None:
        send = self.network.send_message
        for nid, c in zip(self.ids, counts.tolist(), strict=True):
            send(p.RPDO1_BASE + nid, p.pack_rpdo(cw, c))
            self.commanded[nid] = c

    def _cycle(self, k: int, t0: float, stats: CycleStats) -> None:
        """Cycle k: SYNC (sent now, or awaited from the periodic sender), then the checks."""
        if self.cfg.periodic_sync:
            with self.cond:
                ok = self.cond.wait_for(lambda: self.syncs > k, timeout=10 * self.cycle_s + 1.0)
                heard, before = self._sync_time(k), self._sync_time(k - 1)
            if not ok:
                raise StreamError("the periodic SYNC stopped", cycle=k)
            stats.cycles += 1
            if heard is not None and before is not None:  # the interval's deviation
                stats.jitter.add(abs(heard - before - self.cycle_s))
            self._watch(k)
            return
        due = t0 + k * self.cycle_s
        if not self.cfg.lockstep:
            wait_until(due, self.cfg.spin_s)
        self._sync_sent = time.perf_counter()
        offset = self._sync_sent - due
        with self.cond:
            self.cycle = k
        self.network.send_message(p.SYNC_ID, b"")
        stats.cycles += 1
        if not self.cfg.lockstep:
            stats.jitter.add(abs(offset))
            if offset > self.cfg.late_fraction * self.cycle_s:
                stats.late_cycles += 1
        self._watch(k)

    def _sync_time(self, k: int) -> float | None:
        """Bus time of periodic SYNC k; None if k < 0 or it is no longer kept (call under cond)."""
        at = k - (self.syncs - len(self.sync_times))
        return self.sync_times[at] if 0 <= at < len(self.sync_times) else None

    def _score_response(self, k: int, stats: CycleStats) -> None:
        """Time from SYNC k to the next setpoints sent; with periodic SYNC, cycle k is
        late if they left too near SYNC k+1 (or SYNC k is so old it is no longer kept)."""
        if not self.cfg.periodic_sync:
            stats.response.add(time.perf_counter() - self._sync_sent)
            return
        with self.cond:
            heard = self._sync_time(k)
        response = math.inf if heard is None else time.time() - heard
        stats.response.add(response)
        if response > (1.0 - self.cfg.late_fraction) * self.cycle_s:
            stats.late_cycles += 1

    def _watch(self, k: int) -> None:
        """Check every drive's latest answer, heartbeat and EMCY; StreamError on a fault."""
        limit = self.cfg.answer_timeout_s if self.cfg.lockstep else 0.0
        deadline = time.monotonic() + limit
        with self.cond:
            while (
                self.cfg.lockstep
                and not self.emcy
                and any(self.tpdo.get(nid, (-1,))[0] != k for nid in self.ids)
            ):
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self.cond.wait(left)
            emcy = list(self.emcy)
            answers = dict(self.tpdo)
            beats = dict(self.heartbeat)
            # silence up to now, or with periodic SYNC up to the bus time of the latest
            # SYNC heard (there is one: cycle k's)
            now = self.sync_times[-1] if self.cfg.periodic_sync else time.monotonic()
        problem = None
        if emcy:
            nid, code = emcy[0]
            problem = StreamError(f"EMCY 0x{code:04X} ({_emcy_name(code)})", nid, k)
        for nid in self.ids:
            if problem:
                break
            cycle, word, _ = answers.get(nid, (-1, 0, 0))  # -1: none since the stream began
            silent = now - beats.get(nid, now)
            if silent > 3 * self.cfg.heartbeat_ms / 1000.0:
                problem = StreamError(f"heartbeat lost (none for {1000 * silent:.0f} ms)", nid, k)
            elif k - cycle > (0 if self.cfg.lockstep else self._missing):
                problem = StreamError(f"no TPDO1 answer for {k - cycle} cycles", nid, k)
            elif word & p.SW_FAULT:
                problem = StreamError(f"drive in {p.State.of(word).name}", nid, k)
            elif word & p.SW_FOLLOWING_ERROR:
                problem = StreamError("following error beyond the window", nid, k)
        if problem is not None:
            raise problem
        if self.record:  # the latest answer (in real time it may be the last cycle's)
            start = self._start_counts
            self.recorded.append(
                [answers.get(nid, (0, 0, start[i]))[2] for i, nid in enumerate(self.ids)]
            )

    def quick_stop(self) -> None:
        """Quick stop every drive (controlword 0x0002) without commanding anything new.

        The RPDO carries the last target this master sent the drive; a drive that was
        never sent one gets the position it reported at bring-up (where it stands),
        and one never brought up gets the controlword alone, by SDO.
        """
        brought_up = (
            dict(zip(self.ids, self._start_counts, strict=True)) if self.start is not None else {}
        )
        for nid in self.ids:
            target = self.commanded.get(nid, brought_up.get(nid))
            if target is not None:
                self.network.send_message(p.RPDO1_BASE + nid, p.pack_rpdo(p.CW_QUICK_STOP, target))
                continue
            # a node that never answered cannot be stopped from here
            with contextlib.suppress(KeyError, SdoAbortedError, SdoCommunicationError):
                self.nodes[nid].sdo[0x6040].raw = p.CW_QUICK_STOP

    def take_actual(self) -> NDArray[np.float64]:
        """The actual lengths (mm) recorded since the last call, one row per cycle."""
        rows, self.recorded = self.recorded, []
        counts = np.array(rows, dtype=np.float64).reshape(-1, 6)
        return self.setpoints.retracted + counts / p.COUNTS_PER_MM


def _emcy_name(code: int) -> str:
    return {
        p.EMCY_FOLLOWING_ERROR: "following error",
        p.EMCY_REFERENCE_LIMIT: "target outside the software position limits",
        p.EMCY_HEARTBEAT: "heartbeat error",
    }.get(code, "drive error")

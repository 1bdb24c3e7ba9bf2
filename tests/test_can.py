"""CANopen CiA 402 streaming against the simulated drives, on python-can buses."""

import math
import socket
import subprocess
import sys
import threading
import time
import uuid

import can
import canopen
import cantools
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil_sim.actuator import Loop, Motor
from hil_sim.drive import DriveBank
from postproc import machine as machine_mod
from postproc.canbus import dbc
from postproc.canbus import protocol as p
from postproc.canbus.master import SYNCS_KEPT, Master, MasterConfig, Setpoints, StreamError
from postproc.machine import kinematics as kin

from .service_server import free_port

M = machine_mod.load("paper")
HOME = kin.inverse(M, M.home)[0]


class Rig:
    """Drives and a master on one fresh virtual channel, plus a listener that keeps frames."""

    def __init__(self, loop: Loop | None = None, **cfg) -> None:
        ch = f"t-{uuid.uuid4().hex[:8]}"
        self.sim_bus = can.Bus(interface="virtual", channel=ch)
        self.net = canopen.Network(self.sim_bus)
        self.net.notifier = can.Notifier(self.sim_bus, self.net.listeners, 0.05)
        self.bank = DriveBank(self.net, M, start_mm=HOME - M.retracted, loop=loop)
        self.bank.boot()
        self.spy_bus = can.Bus(interface="virtual", channel=ch)
        self.frames: list[can.Message] = []
        self.spy = can.Notifier(self.spy_bus, [self.frames.append], 0.05)
        self.master_bus = can.Bus(interface="virtual", channel=ch)
        self.master = Master(self.master_bus, M, MasterConfig(lockstep=True, **cfg))

    def close(self) -> None:
        for node in self.bank.nodes.values():
            node.nmt.stop_heartbeat()
        self.net.notifier.stop()
        self.spy.stop()
        for b in (self.sim_bus, self.spy_bus, self.master_bus):
            b.shutdown()

    def rpdos(self, node=None):
        out = []
        for f in list(self.frames):
            nid = f.arbitration_id - p.RPDO1_BASE
            if 1 <= nid <= 6 and (node is None or nid == node):
                out.append(p.unpack_pdo(f.data))
        return out


@pytest.fixture()
def rig():
    r = Rig()
    yield r
    r.close()


def test_state_machine_transitions(rig):
    S = p.State
    d = rig.bank.drives[1]
    ctl = rig.bank._control
    steps = [
        (p.CW_SHUTDOWN, S.READY_TO_SWITCH_ON),
        (p.CW_SWITCH_ON, S.SWITCHED_ON),
        (p.CW_ENABLE_OPERATION, S.OPERATION_ENABLED),
        (p.CW_QUICK_STOP, S.QUICK_STOP_ACTIVE),
        (p.CW_ENABLE_OPERATION, S.OPERATION_ENABLED),
        (p.CW_DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED),
        (p.CW_SWITCH_ON, S.SWITCH_ON_DISABLED),  # not allowed from here: stays
    ]
    assert d.state == S.SWITCH_ON_DISABLED
    for cw, state in steps:
        ctl(1, cw)
        assert d.state == state, (hex(cw), d.state)
        assert S.of(rig.bank._statusword(d)) == state
    rig.bank._fault(1, p.EMCY_FOLLOWING_ERROR)
    ctl(1, p.CW_ENABLE_OPERATION)
    assert d.state == S.FAULT  # only a fault reset leaves FAULT
    ctl(1, p.CW_FAULT_RESET)
    assert d.state == S.SWITCH_ON_DISABLED


def test_bring_up_over_sdo_and_nmt(rig):
    with rig.master as master:
        start = master.bring_up()
    np.testing.assert_allclose(start, HOME, atol=1e-3)
    for nid in range(1, 7):
        assert rig.bank.drives[nid].state == p.State.OPERATION_ENABLED
        assert rig.bank.nodes[nid].nmt.state == "OPERATIONAL"
        assert rig.bank.nodes[nid].sdo[0x6060].raw == p.MODE_CSP
        assert rig.bank.nodes[nid].sdo[0x607D][2].raw == 150_000
    assert {f.arbitration_id for f in rig.frames} >= {0x000, *(0x700 + n for n in range(1, 7))}


def test_ramp_is_tracked_with_the_papers_lag(rig):
    v, n = 5.0, 750  # mm/s on every leg, 3 s at 250 Hz
    t = np.arange(n) * M.cycle_s
    targets = HOME + v * t[:, None] * np.ones(6)
    with rig.master as master:
        master.bring_up()
        stats = master.stream([targets[:300], targets[300:]], record=True)
        actual = master.take_actual()
    assert stats.cycles == n and actual.shape == (n, 6)
    K_Kp = Motor().gain * 43.0
    # steady lag of a P loop behind a ramp v/(K·Kp), plus the cycle the drive latches ahead
    lag = targets[-1] - actual[-1]
    np.testing.assert_allclose(lag, v / K_Kp + v * M.cycle_s, rtol=0.02)
    # each cycle: SYNC, then six RPDOs, and the RPDOs carry exactly the planned counts
    sent = [c for _, c in rig.rpdos(node=2)]
    planned = Setpoints(M).encode(targets)[:, 1].tolist()
    assert sent == planned


def test_feed_forward_removes_the_ramp_lag():
    r = Rig(loop=Loop(feed_forward=True))
    try:
        t = np.arange(750) * M.cycle_s
        targets = HOME + 5.0 * t[:, None] * np.ones(6)
        with r.master as master:
            master.bring_up()
            master.stream([targets], record=True)
            actual = master.take_actual()
        assert np.abs(targets[-1] - actual[-1]).max() < 5.0 * M.cycle_s * 1.5
    finally:
        r.close()


def test_following_error_jump_faults_and_stops_safely(rig):
    targets = np.repeat(HOME[None], 50, axis=0)
    targets[10:, 3] += 25.0  # a 25 mm step on leg 4, beyond the 20 mm window
    with rig.master as master:
        master.bring_up()
        with pytest.raises(StreamError) as err:
            master.stream([targets])
    assert err.value.node == 4
    assert "0x8611" in str(err.value) or "following error" in str(err.value)
    assert rig.bank.drives[4].state == p.State.FAULT
    emcy = [f for f in rig.frames if f.arbitration_id == p.EMCY_BASE + 4]
    assert emcy and int.from_bytes(emcy[0].data[:2], "little") == p.EMCY_FOLLOWING_ERROR
    quick = [cw for cw, _ in rig.rpdos()[-6:]]
    assert quick == [p.CW_QUICK_STOP] * 6
    assert all(
        rig.bank.drives[n].state in (p.State.QUICK_STOP_ACTIVE, p.State.FAULT) for n in range(1, 7)
    )


def test_target_beyond_the_software_limit_faults(rig):
    with rig.master as master:
        master.bring_up()
        raw = rig.spy_bus  # a third party writes an out-of-range target straight to node 2
        raw.send(
            can.Message(
                arbitration_id=p.RPDO1_BASE + 2,
                is_extended_id=False,
                data=p.pack_rpdo(p.CW_ENABLE_OPERATION, 200_000),
            )
        )
        raw.send(can.Message(arbitration_id=p.SYNC_ID, is_extended_id=False, data=b""))
        time.sleep(0.2)
        assert rig.bank.drives[2].state == p.State.FAULT
        with pytest.raises(StreamError) as err:
            master.stream([np.repeat(HOME[None], 20, axis=0)])
    assert err.value.node == 2 and "0x8612" in str(err.value)
    emcy = [f for f in rig.frames if f.arbitration_id == p.EMCY_BASE + 2]
    assert int.from_bytes(emcy[0].data[:2], "little") == p.EMCY_REFERENCE_LIMIT


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=6, max_size=60))
def test_setpoints_never_leave_the_stroke(values):
    n = len(values) // 6
    lengths = np.array(values[: 6 * n]).reshape(n, 6) if n else np.zeros((0, 6))
    sp = Setpoints(M)
    try:
        counts = sp.encode(lengths)
    except StreamError:
        assert not np.all((lengths >= M.min_length - 5e-4) & (lengths <= M.max_length + 5e-4))
        return
    assert counts.dtype == np.int64
    assert np.all((counts >= 0) & (counts <= 150_000))


def test_a_bad_row_stops_the_stream_before_it_is_sent(rig):
    good = np.repeat(HOME[None], 30, axis=0)
    bad = good.copy()
    bad[5, 0] = M.max_length + 1.0
    with rig.master as master:
        master.bring_up()
        with pytest.raises(StreamError, match="outside the stroke") as err:
            master.stream([good, bad])
        time.sleep(0.1)  # the drives' notifier takes the quick stop
    assert all(0 <= c <= 150_000 for _, c in rig.rpdos())
    # a refused row stops the stream like a fault does: every drive quick-stopped,
    # holding the last target it was sent (the good rows before the bad one)
    assert err.value.quick_stopped
    sent = rig.rpdos()
    assert [cw for cw, _ in sent[-6:]] == [p.CW_QUICK_STOP] * 6
    assert [c for _, c in sent[-6:]] == [c for _, c in sent[-12:-6]]
    assert all(rig.bank.drives[n].state == p.State.QUICK_STOP_ACTIVE for n in range(1, 7))


def test_a_refused_stream_quick_stops_where_the_drives_stand(rig):
    """The bed far from the first pose: nothing was commanded, so the quick stop holds
    each drive where it reported itself at bring-up (never a target of 0: retraction)."""
    with rig.master as master:
        actual = master.bring_up()
        with pytest.raises(StreamError, match="first pose") as err:
            master.stream([np.repeat((HOME + 30.0)[None], 10, axis=0)])
        time.sleep(0.1)
    assert err.value.quick_stopped
    sent = rig.rpdos()
    assert [cw for cw, _ in sent] == [p.CW_QUICK_STOP] * 6
    expected = np.round((actual - M.retracted) * p.COUNTS_PER_MM).astype(int).tolist()
    assert [c for _, c in sent] == expected
    assert min(expected) > 0
    assert all(rig.bank.drives[n].state == p.State.QUICK_STOP_ACTIVE for n in range(1, 7))


def test_heartbeat_loss_stops_the_stream(rig):
    targets = np.repeat(HOME[None], 20_000, axis=0)
    with rig.master as master:
        master.bring_up()
        threading.Timer(0.3, rig.bank.nodes[3].nmt.stop_heartbeat).start()
        t0 = time.monotonic()
        with pytest.raises(StreamError) as err:
            master.stream([targets])
        stopped = time.monotonic() - t0
    assert err.value.node == 3 and "heartbeat lost" in str(err.value)
    assert stopped < 0.3 + 4 * 0.05 + 0.2  # three 50 ms periods, detected within a cycle
    assert [cw for cw, _ in rig.rpdos()[-6:]] == [p.CW_QUICK_STOP] * 6


def test_a_dead_drive_is_heard_as_such_by_a_master_running_behind():
    """Periodic SYNC: silence is judged on the bus's clock. A master whose listener ran
    behind (a busy host) handles a dead drive's last heartbeat and the SYNCs after it
    all at once; the drive's silence on the bus still reads as a lost heartbeat after
    three periods, before the missing-answer rule (four periods) would speak."""
    bus = can.Bus(interface="virtual", channel=f"t-{uuid.uuid4().hex[:8]}")
    try:
        cycle = 0.004
        m = Master(bus, M, MasterConfig(periodic_sync=True, heartbeat_ms=20), cycle_s=cycle)
        t0, dead = 1000.0, 10  # the drives answer SYNCs 0..9, their last heartbeat at t0
        for nid in range(1, 7):
            m._on_heartbeat(p.HEARTBEAT_BASE + nid, bytearray(b"\x05"), t0)
        with pytest.raises(StreamError) as err:
            for k in range(200):
                m._on_sync(p.SYNC_ID, bytearray(), t0 + k * cycle)
                if k < dead:
                    for nid in range(1, 7):
                        m._on_tpdo(p.TPDO1_BASE + nid, bytearray(p.pack_tpdo(0x0237, 0)), 0.0)
                m._watch(k)
        assert "heartbeat lost" in str(err.value), err.value
        # the first SYNC more than three 20 ms periods after the last heartbeat
        assert err.value.cycle == math.floor(3 * 0.020 / cycle) + 1
    finally:
        bus.shutdown()


def test_dbc_is_derived_from_the_eds_and_decodes_the_stream(rig):
    assert p.dbc_path().read_text() == dbc.dbc_text().replace("\r\n", "\n")
    db = cantools.database.load_file(str(p.dbc_path()))
    targets = HOME + np.linspace(0, 2, 40)[:, None] * np.ones(6)
    with rig.master as master:
        master.bring_up()
        master.stream([targets])
    decoded = [
        db.decode_message(f.arbitration_id, f.data)
        for f in rig.frames
        if f.arbitration_id == p.RPDO1_BASE + 5
    ]
    got = [d["target_position"] for d in decoded]
    assert got == Setpoints(M).encode(targets)[:, 4].tolist()
    tp = [
        db.decode_message(f.arbitration_id, f.data)
        for f in rig.frames
        if f.arbitration_id == p.TPDO1_BASE + 5
    ]
    assert tp and all(p.State.of(d["statusword"]) == p.State.OPERATION_ENABLED for d in tp)


def test_hil_command_reports_tracking(tmp_path):
    prog = tmp_path / "p.ngc"
    prog.write_text("G21 G90 G0 X0 Y0 Z50\nG1 X10 F600\nG1 Y5\nM2\n")
    out = tmp_path / "hil.json"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "postproc.cli",
            "hil",
            str(prog),
            "--report",
            str(out),
            "--log",
            str(tmp_path / "bus.log"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    import json

    r = json.loads(out.read_text())
    for key in (
        "max_position_error_um",
        "rms_position_error_um",
        "max_orientation_error_deg",
        "cycles",
        "late_cycles",
    ):
        assert key in r
    assert r["cycles"] > 100 and r["stopped"] is None
    # the P loop lags ≈ v/(K·Kp): at 10 mm/s about 2.4 mm, never much more
    assert 1000 < r["max_position_error_um"] < 4000
    assert {d["line"] for d in r["per_line"]} >= {2, 3}
    assert "701#" in (tmp_path / "bus.log").read_text()


def test_two_processes_through_the_bus_hub(tmp_path):
    port = free_port()
    hub = subprocess.Popen(
        [sys.executable, "-m", "postproc.cli", "bus-hub", "--port", str(port)],
        stdout=subprocess.PIPE,
        text=True,
    )
    bus = [
        "--interface",
        "socketcand",
        "--channel",
        "hx",
        "--bus-option",
        "host=127.0.0.1",
        "--bus-option",
        f"port={port}",
    ]
    sim = None
    try:
        assert "socketcand protocol" in hub.stdout.readline()
        sim = subprocess.Popen(
            [sys.executable, "-m", "postproc.cli", "sim", *bus], stdout=subprocess.PIPE, text=True
        )
        assert "6 drives" in sim.stdout.readline()
        prog = tmp_path / "p.ngc"
        prog.write_text("G21 G90 G1 X2 F600\nG1 Y1\nM2\n")
        run = subprocess.run(
            [sys.executable, "-m", "postproc.cli", "stream", str(prog), *bus],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert run.returncode == 0, run.stdout + run.stderr
        assert "streamed" in run.stdout and "late" in run.stdout
    finally:
        for proc in (sim, hub):
            if proc is not None:
                proc.terminate()
                proc.wait(10)


def _af_can() -> bool:
    if not hasattr(socket, "AF_CAN"):
        return False
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except OSError:
        return False
    return True


@pytest.mark.skipif(
    not _af_can(),
    reason="this kernel has no AF_CAN (no vcan0): SocketCAN "
    "runs where it exists; see README 'Running on a real bus'",
)
def test_socketcan_vcan0_roundtrip():
    bus = can.Bus(interface="socketcan", channel="vcan0")
    other = can.Bus(interface="socketcan", channel="vcan0")
    try:
        bus.send(can.Message(arbitration_id=p.SYNC_ID, is_extended_id=False, data=b""))
        got = other.recv(1.0)
        assert got is not None and got.arbitration_id == p.SYNC_ID
    finally:
        bus.shutdown()
        other.shutdown()


def test_counts_unit():
    assert p.mm_to_counts(52.4632888) == 52463 and p.counts_to_mm(52463) == 52.463
    assert math.isclose(p.counts_to_mm(p.mm_to_counts(0.0014)), 0.001)


def test_stream_refuses_a_program_that_does_not_fit(tmp_path):
    prog = tmp_path / "deep.ngc"
    prog.write_text("G0 Z50\nG1 Z160 F600\nM2\n")
    run = subprocess.run(
        [sys.executable, "-m", "postproc.cli", "stream", str(prog)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 1
    assert "refused" in run.stderr and "line 2" in run.stderr and "length" in run.stderr


def test_periodic_sync_from_send_periodic():
    ch = f"t-{uuid.uuid4().hex[:8]}"
    sim_bus = can.Bus(interface="virtual", channel=ch)
    net = canopen.Network(sim_bus)
    net.notifier = can.Notifier(sim_bus, net.listeners, 0.05)
    bank = DriveBank(net, M, start_mm=HOME - M.retracted)
    bank.boot()
    bus = can.Bus(interface="virtual", channel=ch, receive_own_messages=True)
    try:
        targets = HOME + np.linspace(0, 1, 100)[:, None] * np.ones(6)
        with Master(bus, M, MasterConfig(periodic_sync=True)) as master:
            master.bring_up()
            stats = master.stream([targets], record=True)
            actual = master.take_actual()
        # the drives hear the last SYNC on their own notifier thread, maybe after the
        # stream has returned: wait for it (a busy machine delays that thread)
        heard = time.monotonic() + 10.0
        while bank.syncs < 100 and time.monotonic() < heard:
            time.sleep(0.01)
        assert stats.cycles == 100 and bank.syncs >= 100
        assert actual.shape == (100, 6) and np.all(np.diff(actual[:, 0]) >= 0)
        gaps = np.diff(master.sync_times)
        assert abs(float(np.median(gaps)) - M.cycle_s) < 0.002
        assert stats.response.n == 99  # each SYNC but the last is answered by setpoints

        def stalled():  # the next setpoints held up for 100 periods after row 20
            for k, row in enumerate(targets):
                if k == 21:
                    time.sleep(100 * M.cycle_s)
                yield row[None, :]

        with Master(bus, M, MasterConfig(periodic_sync=True)) as master:
            master.bring_up()
            stats = master.stream(stalled())
        # the setpoints after the stall answer SYNCs heard long before (more of them
        # than the master keeps): late, and the response time says by how much
        assert stats.cycles == 100 and stats.late_cycles >= 10
        assert stats.response.quantile(1.0) >= 50 * M.cycle_s
        assert len(master.sync_times) <= SYNCS_KEPT
    finally:
        for node in bank.nodes.values():
            node.nmt.stop_heartbeat()
        net.notifier.stop()
        sim_bus.shutdown()
        bus.shutdown()


def test_the_sdo_timeout_is_the_masters_not_canopens():
    r = Rig(sdo_timeout_s=2.5)
    try:
        with r.master as master:
            assert {n.sdo.RESPONSE_TIMEOUT for n in master.nodes.values()} == {2.5}
            master.bring_up()  # and the drives still answer within it
    finally:
        r.close()

"""Real SocketCAN: simulator and streamer as two processes on vcan0 inside a QEMU guest.

The guest (tests/vcan/run-vm.sh) boots a stock Debian kernel, which has SocketCAN,
with this machine's file system read-only; tests/vcan/guest.sh runs the two
processes there at a cycle that follows the guest's measured speed (8-12 Hz when
Python runs its usual 12-20x slower under emulation) with the SYNC from python-can's
send_periodic (the kernel's BCM), and records the bus with
candump. Here the log is decoded with the project's DBC and compared with the
setpoints the pipeline plans for the same program.
"""

import itertools
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import cantools
import numpy as np
import pytest

from postproc import machine as machine_mod
from postproc.canbus import protocol as p
from postproc.canbus.master import Setpoints

HERE = Path(__file__).parent / "vcan"
MAX_RATE = 12
"""The fastest cycle (Hz) the guest is given. The cycle follows the guest's measured
speed (tests/vcan/calibrate.py: a period of at least 0.75 times its work, where the
master's response takes 0.18-0.30 times it) and its timers' lateness, down to
MIN_RATE. The report's response p99 (SYNC to the next setpoints sent) is printed
beside the period: the margin as it was."""
MIN_RATE = 3
"""The slowest: the margin (the response under 80 % of the period) holds up to a guest
about four times slower than usual (its work 0.9 s), and the kill (after 20 SYNCs: 7 s)
still falls inside the long job (10.5 s)."""
SLACK_CYCLES = 4.5
"""Emulation slack on top of the heartbeat timeout when detecting a killed simulator."""


def calibration(guest: Path) -> dict[str, float]:
    """What the guest measured and chose: work and lateness (s), rate (Hz), heartbeat (ms)."""
    work, late, rate, heartbeat = (guest / "calibration").read_text().split()
    return {
        "work": float(work),
        "late": float(late),
        "rate": int(rate),
        "heartbeat": int(heartbeat),
    }


def rate_of(guest: Path) -> int:
    """The cycle the guest chose from its calibration."""
    return calibration(guest)["rate"]


def detect_cycles(rate: int, heartbeat_ms: int) -> int:
    """Stated bound: a killed simulator is detected within this many cycles of its last
    frame (the master's timeout of three heartbeat periods, in cycles, plus the slack:
    9 at 12 Hz and a 105 ms heartbeat)."""
    return math.ceil(3 * heartbeat_ms / 1000 * rate + SLACK_CYCLES)


pytestmark = pytest.mark.skipif(
    os.geteuid() != 0 or shutil.which("apt-get") is None,
    reason="the QEMU vcan0 test needs root and apt-get to install its tools",
)


@pytest.fixture(scope="module")
def guest(tmp_path_factory):
    out = tmp_path_factory.mktemp("vcan")
    prog, long = out / "short.ngc", out / "long.ngc"
    prog.write_text("G21 G90 G1 X10 F300\nG1 Y5\nG1 X0 Y0\nM2\n")  # 5.2 s: 26 cycles at 5 Hz
    long.write_text("G21 G90 G1 X20 F300\nG1 Y10\nG1 X0 Y0\nM2\n")
    # the compiled kernels, cached for a generic CPU so the emulated guest loads them
    # instead of compiling them again (minutes under emulation)
    generic = {**os.environ, "NUMBA_CPU_NAME": "generic", "NUMBA_CACHE_DIR": str(out / "numba")}
    subprocess.run(
        [sys.executable, "-m", "postproc.cli", "post", str(prog), "-o", str(out / "warm.npy")],
        env=generic,
        check=True,
        capture_output=True,
    )
    (out / "job.env").write_text(
        f"PY={sys.executable}\nPROG={prog}\nLONG={long}\n"
        f"CALIBRATE={HERE / 'calibrate.py'}\nMAX_RATE={MAX_RATE}\nMIN_RATE={MIN_RATE}\n"
    )
    run = subprocess.run(
        ["bash", str(HERE / "run-vm.sh"), str(HERE / "guest.sh"), str(out)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    if run.returncode == 97:
        pytest.skip(f"the VM could not be prepared here: {run.stderr.strip()[-300:]}")
    assert run.returncode == 0, run.stderr + _tail(out / "console.log")
    return out


def _tail(path: Path) -> str:
    return path.read_text(errors="replace")[-3000:] if path.exists() else ""


def _frames(log: Path):
    """(time, id, data) of a candump -L log."""
    out = []
    for line in log.read_text().splitlines():
        parts = line.split()
        if len(parts) == 3 and "#" in parts[2]:
            ident, data = parts[2].split("#", 1)
            out.append((float(parts[0].strip("()")), int(ident, 16), bytes.fromhex(data)))
    return out


def test_job_runs_to_the_end_on_vcan0(guest):
    assert (guest / "stream1.rc").read_text().strip() == "0", _tail(guest / "stream1.log")
    report = json.loads((guest / "stream1.json").read_text())
    assert report["stopped"] is None and report["cycles"] > 0
    assert "max_position_error_um" in report
    frames = _frames(guest / "bus1.log")
    emcy = [f for f in frames if p.EMCY_BASE < f[1] <= p.EMCY_BASE + 6 and any(f[2][:2])]
    assert emcy == []
    db = cantools.database.load_file(str(p.dbc_path()))
    last = {}
    for _, ident, data in frames:
        if p.TPDO1_BASE < ident <= p.TPDO1_BASE + 6:
            last[ident - p.TPDO1_BASE] = db.decode_message(ident, data)["statusword"]
    assert set(last) == set(range(1, 7))
    assert all(p.State.of(w) == p.State.OPERATION_ENABLED for w in last.values())
    # on time, independently from the log: the six setpoints a SYNC consumes reached the
    # bus before it. The master's rule (sent with 20 % of a period to go) is stricter.
    syncs = [k for k, f in enumerate(frames) if f[1] == p.SYNC_ID]
    first_rpdo = next(k for k, f in enumerate(frames) if p.RPDO1_BASE < f[1] <= p.RPDO1_BASE + 6)
    streamed = [k for k in syncs if k > first_rpdo][: report["cycles"]]
    fed = [
        sum(p.RPDO1_BASE < f[1] <= p.RPDO1_BASE + 6 for f in frames[a + 1 : b]) == 6
        for a, b in itertools.pairwise(streamed)
    ]
    on_bus = sum(fed) / len(fed)
    master_share, jitter = report["on_time_share"], report["jitter_p99_ms"]
    print(
        f"vcan0 at {rate_of(guest)} Hz (guest calibration {calibration(guest)}): "
        f"{report['cycles']} cycles, on time {100 * master_share:.1f} %"
        f" (master), {100 * on_bus:.1f} % (bus log), SYNC jitter p99 {jitter:.2f} ms, "
        f"response p99 {report['response_p99_ms']:.1f} ms of {report['period_ms']:.1f}"
    )
    assert on_bus >= report["on_time_share"] - 2 / len(fed)
    assert report["on_time_share"] >= 0.8  # the guest holds the cycle


def test_every_rpdo_is_the_planned_setpoint_in_order(guest, tmp_path):
    m = machine_mod.load("paper")
    ref = tmp_path / "legs.npy"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "postproc.cli",
            "post",
            str(guest / "short.ngc"),
            "--rate",
            str(rate_of(guest)),
            "-o",
            str(ref),
        ],
        check=True,
        capture_output=True,
    )
    rec = np.load(ref)
    planned = Setpoints(m).encode(np.column_stack([rec[f"l{i}"] for i in range(1, 7)]))
    db = cantools.database.load_file(str(p.dbc_path()))
    frames = _frames(guest / "bus1.log")
    start = next(k for k, f in enumerate(frames) if f[1] == p.SYNC_ID)
    for node in range(1, 7):
        sent = [
            db.decode_message(i, d)["target_position"]
            for _, i, d in frames
            if i == p.RPDO1_BASE + node
        ]
        # the RPDOs of the stream (after bring-up): one per planned sample, in order
        assert sent[-len(planned) :] == planned[:, node - 1].tolist(), node
    syncs = [t for t, i, _ in frames[start:] if i == p.SYNC_ID]
    assert len(syncs) >= len(planned)


def test_killing_the_simulator_stops_the_stream(guest):
    rc = (guest / "stream2.rc").read_text().strip()
    log = (guest / "stream2.log").read_text()
    assert rc != "0" and "heartbeat lost" in log, log
    frames = _frames(guest / "bus2.log")
    drive_ids = {p.TPDO1_BASE + n for n in range(1, 7)} | {
        p.HEARTBEAT_BASE + n for n in range(1, 7)
    }
    last_drive = max(t for t, i, _ in frames if i in drive_ids)
    quick = [
        t
        for t, i, d in frames
        if p.RPDO1_BASE < i <= p.RPDO1_BASE + 6 and p.unpack_pdo(d)[0] == p.CW_QUICK_STOP
    ]
    assert quick, "no quick stop on the bus"
    syncs_between = [t for t, i, _ in frames if i == p.SYNC_ID and last_drive < t < quick[0]]
    print(f"simulator killed: stream stopped {len(syncs_between)} SYNCs after its last frame")
    cal = calibration(guest)
    assert len(syncs_between) <= detect_cycles(cal["rate"], cal["heartbeat"]), len(syncs_between)

"""The servo drive: its plant against an ODE solver, its interpolation against closed forms,
its limits, its mismatch, its quick stop, and its tracking in the HIL beside the paper's loop."""

import ast
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hil_sim import servo
from hil_sim.servo import NOMINAL, SIMULATED, ServoLoop, ServoPhysics, mismatched, plant_maps
from postproc import machine as machine_mod
from postproc.canbus import protocol as p
from postproc.checks.tracking import Tracker, stream_tracked

from .test_can import HOME, M, Rig

ROOT = Path(__file__).resolve().parents[1]


def test_plant_map_matches_an_ode_solver():
    """The exact ZOH map over one period against the ODE integrated numerically."""
    plant = SIMULATED
    m = plant.motor
    c = m.lead_mm / (2 * math.pi)
    h = 1.0 / 8000
    u, friction = 20.0, plant.coulomb_nm  # moving forward throughout: friction opposes

    def rhs(_, s):
        _, v, i = s
        return [
            v,
            c / m.Jm * (m.Kt * i - m.Dm * v / c - friction),
            (u - m.Ra * i - m.Kb * v / c) / m.La,
        ]

    s0 = np.array([10.0, 40.0, 1.0])
    phi, gam = plant_maps(plant, h)
    s = s0.copy()
    for _ in range(40):
        s = phi @ s + gam @ np.array([u, friction])
    ode = solve_ivp(rhs, (0, 40 * h), s0, rtol=1e-11, atol=1e-12).y[:, -1]
    np.testing.assert_allclose(s, ode, rtol=1e-8, atol=1e-9)


def test_coulomb_friction_stops_the_screw_and_never_reverses_it():
    physics = ServoPhysics(1, 0.004, ServoLoop(), 150.0, 2000.0)
    physics.state[0] = (50.0, 30.0, 0.0)  # coasting at 30 mm/s, unpowered
    off = np.zeros(1, dtype=bool)
    speeds = []
    for _ in range(100):
        physics.step(np.array([50.0]), off, off)
        speeds.append(physics.state[0, 1])
    speeds = np.array(speeds)
    assert np.all(speeds >= 0.0)  # friction stopped it; it did not push it back
    assert speeds[-1] == 0.0 and np.all(np.diff(speeds) <= 0)
    rest = physics.state[0, 0]
    for _ in range(10):
        physics.step(np.array([50.0]), off, off)
    assert physics.state[0, 0] == rest  # at rest it stays (stiction)


def test_interpolation_is_exact_for_a_constant_acceleration_stream():
    """Cubic Hermite segments with backward-difference end speeds reproduce a parabola."""
    T, a, v, x0 = 0.004, 1500.0, -20.0, 3.0
    pos = lambda t: x0 + v * t + 0.5 * a * t * t  # noqa: E731
    targets = [pos(k * T) for k in range(4)]
    v0 = v + a * 2 * T  # the previous segment's end speed, itself exact
    v1 = (3 * targets[3] - 4 * targets[2] + targets[1]) / (2 * T)
    assert v1 == pytest.approx(v + a * 3 * T, abs=1e-9)
    for tau in np.linspace(0, 1, 9):
        pr, vr, ar = servo._hermite(targets[2], v0, targets[3], v1, T, tau)
        t = (2 + tau) * T
        assert pr == pytest.approx(pos(t), abs=1e-12)
        assert vr == pytest.approx(v + a * t, abs=1e-9)
        assert ar == pytest.approx(a, abs=1e-6)


def _sine_error(loop: ServoLoop) -> tuple[float, dict]:
    """RMS error (µm) at SYNC, against the target due then, on a 100 mm/s leg sinusoid."""
    T, n = 0.004, 1500
    physics = ServoPhysics(1, T, loop, 150.0, 2000.0)
    physics.state[0, 0] = 50.0
    physics.reset(0, 50.0)
    t = np.arange(n) * T
    ref = 50.0 + 20.0 * np.sin(5.0 * t) * (1 - np.exp(-((t / 0.3) ** 2)))
    on = np.ones(1, dtype=bool)
    actual = np.empty(n)
    for k in range(n):
        actual[k] = physics.state[0, 0]
        physics.step(ref[k : k + 1], on, ~on)
    return float(np.sqrt(np.mean((actual[1:] - ref[:-1]) ** 2)) * 1000), physics.peaks()


def test_the_drive_is_tuned_on_its_model_and_the_plant_differs():
    exact = ServoLoop(plant=NOMINAL)
    real = ServoLoop()
    assert real.plant != real.nominal and real.plant == mismatched(NOMINAL)
    assert real.plant.motor.Jm == pytest.approx(1.06 * NOMINAL.motor.Jm)
    assert real.plant.coulomb_nm > NOMINAL.coulomb_nm
    assert exact.gains() == real.gains()  # gains from the nominal model only
    e_exact, _ = _sine_error(exact)
    e_real, _ = _sine_error(real)
    assert e_real > 1.5 * e_exact  # the mismatch shows
    assert e_real < 1.0  # and feed-forward from the nominal model still tracks within 1 µm
    no_ff, _ = _sine_error(ServoLoop(feed_forward=False))
    assert no_ff > 100 * e_real


def test_saturation_holds_voltage_and_current_and_the_big_step_does_not_overshoot():
    loop = ServoLoop()
    for step in (1.0, 5.0, 20.0):
        physics = ServoPhysics(1, 0.004, loop, 150.0, 2000.0)
        physics.state[0, 0] = 50.0
        physics.reset(0, 50.0)
        on = np.ones(1, dtype=bool)
        xs = []
        for _ in range(150):  # a step target: far beyond what the legs are ever sent
            physics.step(np.array([50.0 + step]), on, ~on)
            xs.append(physics.state[0, 0])
        peaks = physics.peaks()
        assert peaks["peak_volts"] <= NOMINAL.volts_max
        assert peaks["peak_amps"] <= NOMINAL.amps_max
        assert peaks["peak_volts"] == NOMINAL.volts_max  # it did saturate
        assert abs(xs[-1] - 50.0 - step) < 1e-3


def test_step_response_command_prints_both_loops():
    run = subprocess.run(
        [sys.executable, "-m", "postproc.cli", "sim", "step-response", "--loop", "servo", "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    figures = json.loads(run.stdout)
    assert figures["paper"]["rise_s"] == pytest.approx(0.395, abs=0.001)
    assert figures["servo"]["rise_s"] < figures["paper"]["rise_s"] / 10
    assert figures["servo"]["overshoot_pct"] < 1.0


def test_servo_quick_stop_brakes_within_its_deceleration_and_holds():
    r = Rig(loop=ServoLoop())
    try:
        n = 300
        t = np.arange(n) * M.cycle_s
        targets = HOME + t[:, None] * 40.0 * np.ones(6)  # every leg at 40 mm/s
        with r.master as master:
            master.bring_up()
            master.stream([targets[:150]])
            bank = r.bank
            for nid in bank.ids:
                bank._control(nid, p.CW_QUICK_STOP)
            speeds, positions = [], []
            for _ in range(60):
                bank.sync()
                speeds.append(bank.physics.state[0, 1])
                positions.append(bank.physics.state[0, 0])
        decel = bank.physics.quick_stop
        assert decel == M.spec.legs.max_accel_mm_s2  # 0x6085 as the master set it
        dv = -np.diff(speeds) / M.cycle_s
        assert dv.max() <= 1.1 * decel  # brakes no harder than the deceleration
        assert speeds[0] > 10.0 and abs(speeds[-1]) < 0.05  # it was moving; it stopped
        assert np.ptp(positions[-20:]) < 1e-3  # and holds
        assert bank.drives[1].state == p.State.QUICK_STOP_ACTIVE
    finally:
        r.close()


class _DelayedEcho:
    """A stand-in streamer: answers each setpoint exactly, ``lag`` cycles after its cycle."""

    def __init__(self, answer_delay: int, lag: int) -> None:
        self.answer_delay, self.lag = answer_delay, lag
        self.rows: list = []
        self.answers: list = []

    def stream(self, blocks, record=False):
        for block in blocks:
            for row in block:
                self.rows.append(row)
                k = len(self.rows) - 1 - self.lag
                self.answers.append(self.rows[max(k, 0)])
        return len(self.rows)

    def take_actual(self):
        out, self.answers = np.array(self.answers).reshape(-1, 6), []
        return out


def test_the_servo_kernel_is_ready_before_the_first_bus_cycle():
    # a fresh process: what construction compiled (or loaded), and what the first step
    # adds (nothing: from a cold cache that compile outlasts the master's answer timeout)
    code = (
        "import numpy as np\n"
        "from hil_sim import servo\n"
        "ph = servo.ServoPhysics(6, 0.004, servo.ServoLoop(), 300.0, 500.0)\n"
        "before = list(servo._run.signatures)\n"
        "on = np.ones(6, dtype=bool)\n"
        "ph.step(np.full(6, 0.01), on, ~on)\n"
        "print(len(before), before == list(servo._run.signatures))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["1", "True"]


def test_samples_are_compared_with_the_answer_from_when_they_were_due(tmp_path):
    from postproc.pipeline import Job

    prog = tmp_path / "due.ngc"
    prog.write_text("G21 G90 G1 X10 F600\nG1 Y5\nM2\n")
    m = machine_mod.load("paper")
    due = Tracker(m)
    stream_tracked(_DelayedEcho(answer_delay=1, lag=1), Job(prog, m).frames(), due)
    assert due.report()["max_position_error_um"] < 1e-3  # a pure transport delay
    early = Tracker(m)
    stream_tracked(_DelayedEcho(answer_delay=0, lag=1), Job(prog, m).frames(), early)
    step = 600 / 60 * M.cycle_s * 1000  # one cycle at F600 (10 mm/s), µm
    assert early.report()["max_position_error_um"] == pytest.approx(step, rel=0.05)


def test_hil_servo_loop_tracks_within_15_um_and_100x_better_than_the_paper_loop(tmp_path):
    prog = tmp_path / "part.ngc"
    prog.write_text(
        "G21 G90 G64 P0.01\nG0 X-8 Y-6\nG1 Z-1 F300\nG1 X8 F900\nG3 X8 Y6 R6\n"
        "G1 X-8\nG2 X-8 Y-6 R6 F600\nG0 Z0\nM2\n"
    )
    out, plot = tmp_path / "hil.json", tmp_path / "hil.png"
    options = ["--loop", "servo", "--compare", "--report", str(out), "--plot", str(plot)]
    run = subprocess.run(
        [sys.executable, "-m", "postproc.cli", "hil", str(prog), *options],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    r = json.loads(out.read_text())
    paper = r["compare"]
    assert r["loop"]["kind"] == "servo" and paper["loop"]["kind"] == "paper"
    assert r["stopped"] is None and paper["stopped"] is None
    assert r["rms_position_error_um"] <= 15.0
    assert paper["rms_position_error_um"] >= 100 * r["rms_position_error_um"]
    assert r["rms_ratio_paper_over_servo"] == pytest.approx(
        paper["rms_position_error_um"] / r["rms_position_error_um"]
    )
    # honest: the measurement's own floor (1 µm counts) is stated, and the loop is near it
    assert r["rms_position_error_um"] >= r["resolution_floor_rms_um"] * 0.9
    plant = r["plant"]
    assert plant["simulated_over_nominal"]["Jm"] == pytest.approx(1.06)
    assert plant["peak_volts"] <= plant["nominal"]["volts_max"]
    assert plant["peak_amps"] <= plant["nominal"]["amps_max"]
    assert plot.stat().st_size > 10_000
    # the table ranks lines by the first loop's RMS error
    rows = [ln.split() for ln in run.stdout.splitlines() if ln.strip()[:1].isdigit()]
    rms = [float(row[1]) for row in rows]
    assert rms and rms == sorted(rms, reverse=True)


LIBRARY = [
    "hil_sim/actuator.py",
    "hil_sim/drive.py",
    "hil_sim/servo.py",
    "hil_sim/hil.py",
    "hil_sim/hub.py",
    "postproc/checks/tracking.py",
    *map(str, Path(ROOT, "postproc/canbus").glob("*.py")),
]


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolve against the module's package
                pkg = path.parent.relative_to(ROOT).parts[
                    : len(path.parent.relative_to(ROOT).parts) - node.level + 1
                ]
                base = ".".join([*pkg, base] if base else pkg)
            found.add(base)
    return found


def test_library_modules_never_see_the_command_line_and_hil_sim_has_no_circle():
    for rel in LIBRARY:
        imports = _imports(ROOT / rel)
        assert "argparse" not in imports, rel
        assert not any(
            ".cli" in i or i.startswith("cli") or i.endswith("commands") for i in imports
        ), (
            rel,
            imports,
        )
    graph = {
        f"hil_sim.{f.stem}": {i for i in _imports(f) if i.startswith("hil_sim.")}
        for f in (ROOT / "hil_sim").glob("*.py")
    }

    def reaches(a, b, seen=()):
        return any(
            n == b or (n not in seen and reaches(n, b, (*seen, n))) for n in graph.get(a, ())
        )

    assert not [m for m in graph if reaches(m, m)]


def test_a_servo_rate_below_2_khz_is_refused_at_the_edge():
    run = subprocess.run(
        [sys.executable, "-m", "postproc.cli", "sim", "--loop", "servo", "--servo-hz", "1000"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 2 and "--servo-hz" in run.stderr and "Traceback" not in run.stderr

"""Compiled kernels: working where numba cannot keep a cache, one signature each where it can."""

import os
import pickle
import re
import subprocess
import sys

import numpy as np

from postproc.runtime.compiled import compiled


def test_a_function_numba_cannot_cache_still_compiles():
    # a function with no source file (exec'd text) has no cache location: numba's own
    # njit(cache=True) raises on it, as it does for a read-only install
    scope: dict = {}
    exec("def total(a):\n    s = 0.0\n    for v in a:\n        s += v\n    return s\n", scope)
    fn = compiled()(scope["total"])
    assert fn(np.arange(5.0)) == 10.0
    assert fn.__class__.__name__ == "CPUDispatcher"


def test_kernels_are_compiled_without_the_c_callable_wrapper_and_still_run():
    # numba's njit builds a cfunc.* wrapper per function; ours leave it out (less to
    # compile) and are still called from Python as before
    from numba import njit

    def total(a):
        return a.sum()

    plain, ours = njit(total), compiled(cached=False)(total)
    assert plain(np.arange(4.0)) == ours(np.arange(4.0)) == 6.0
    wrappers = [
        re.findall(r'define[^\n]*@"?cfunc\.', k.overloads[k.signatures[0]].library.get_llvm_str())
        for k in (plain, ours)
    ]
    assert wrappers[0] and not wrappers[1]


SMALL = """G21 G90 G64 P0.02
G1 X5 Y0 F1200
G2 X10 Y5 I0 J5
G1 X10 Y10 A2 B-1
G61 G1 X0 Y10
G4 P0.1
G64 G3 X0 Y0 I0 J-5 C3
M2
"""


def test_a_job_leaves_each_cached_kernel_one_signature(tmp_path):
    # numba's cache is unsafe for a function of several overloads that processes save at
    # once (the path worker and the planner compile side by side on a cold cache): a job
    # in every process it uses, from a cold cache, must leave one overload per index
    cache = tmp_path / "cache"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    prog = tmp_path / "p.ngc"
    prog.write_text(SMALL)
    post = ["post", str(prog), "-o", str(tmp_path / "legs.npy")]
    report = str(tmp_path / "r.json")
    hil = ["hil", str(prog), "--loop", "servo", "--feed-forward", "--report", report]
    said = []
    for args in (post, hil, post):
        run = subprocess.run(
            [sys.executable, "-m", "postproc.cli", *args], env=env, capture_output=True, text=True
        )
        assert run.returncode == 0, run.stderr
        said.append(run.stderr)
    # the cold run said what it waited for, kernel by kernel; the warm one says nothing
    assert "preparing the compiled planner (first run after install)" in said[0]
    assert "compiled 1/" in said[0] and "trajectory._constraints" in said[0]
    assert "preparing" not in said[2] and "compiled" not in said[2]
    indexes = sorted(cache.rglob("*.nbi"))
    assert len(indexes) >= 15, indexes  # the job's kernels were cached there
    several = {}
    for index in indexes:
        with index.open("rb") as f:
            pickle.load(f)  # numba's version
            _stamp, overloads = pickle.loads(f.read())
        if len(overloads) != 1:
            several[index.name] = [str(key[0]) for key in overloads]
    assert not several, several


def test_numba_is_used_as_released():
    """Importing the package and running kernels changes no function of numba's: every
    function and method numba's own modules and classes hold before is the same object
    after, and numba's BLAS probe is left to numba (a kernel calling np.dot compiles and
    agrees with numpy)."""
    code = (
        "import inspect, sys, types\n"
        "import numba, numba.core.targetconfig, numba.core.typing.npydecl\n"
        "def functions():\n"
        "    seen = {}\n"
        "    for name, mod in list(sys.modules.items()):\n"
        "        if not name.startswith('numba') or mod is None:\n"
        "            continue\n"
        "        for k, v in list(vars(mod).items()):\n"
        "            if isinstance(v, types.FunctionType):\n"
        "                seen[(name, k)] = v\n"
        "            elif isinstance(v, type) and v.__module__ == name:\n"
        "                for a, f in list(vars(v).items()):\n"
        "                    if isinstance(f, (types.FunctionType, property)):\n"
        "                        seen[(name, k, a)] = f\n"
        "    return seen\n"
        "before = functions()\n"
        "import numpy as np\n"
        "from postproc.machine import kernels\n"
        "a, b, out = np.zeros((2, 3)), np.ones((2, 3)), np.empty(2)\n"
        "kernels.segment_rows(a, b, a + [0.0, 0.0, 1.0], b, out)\n"
        "import postproc.motion.trajectory, postproc.gcode.lexer_compiled\n"
        "after = functions()\n"
        "changed = [k for k, f in before.items() if after.get(k, f) is not f]\n"
        "assert not changed, changed[:5]\n"
        "from numba import njit\n"
        "f = njit(lambda a: np.dot(a, a.T) + np.linalg.inv(a))\n"
        "a = np.array([[2.0, 1.0], [0.5, 3.0]])\n"
        "assert np.allclose(f(a), a @ a.T + np.linalg.inv(a))\n"
        "print('ok', len(before))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.startswith("ok"), out.stderr
    assert int(out.stdout.split()[1]) > 1000  # numba's functions were looked at


def test_the_compile_report_follows_stderr_and_a_closed_one_breaks_nothing(tmp_path, capsys):
    """The reporter is installed once per process, by the first command run in it. A later
    compile (another command run in-process, a library call) says so on the stderr of
    the time, and one given a stream that has closed since neither fails nor writes."""
    import importlib.util

    from numba.core import event

    from postproc.runtime import compiled as compiled_mod
    from postproc.runtime import compiling

    (tmp_path / "fresh_kernels.py").write_text(
        "from postproc.runtime.compiled import compiled\n"
        "@compiled()\n"
        "def twice(x):\n"
        "    return 2.0 * x\n"
        "@compiled()\n"
        "def thrice(x):\n"
        "    return 3.0 * x\n"
    )
    spec = importlib.util.spec_from_file_location("fresh_kernels", tmp_path / "fresh_kernels.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # their cache is in tmp_path: each compiles on first call
    closed = open(tmp_path / "old-stderr", "w")  # noqa: SIM115 - a command's stream, since closed
    closed.close()
    installed = compiling._reporter  # a command run earlier in this process installed one
    if installed is not None:
        event.unregister("numba:compile", installed)
    try:
        for stream, kernel, factor in ((None, module.twice, 2.0), (closed, module.thrice, 3.0)):
            reporter = compiling._Reporter(stream)
            event.register("numba:compile", reporter)
            try:
                assert kernel(3.0) == 3.0 * factor
            finally:
                event.unregister("numba:compile", reporter)
    finally:
        compiled_mod.KERNELS.remove(module.twice)
        compiled_mod.KERNELS.remove(module.thrice)
        if installed is not None:
            event.register("numba:compile", installed)
    err = capsys.readouterr().err
    assert "fresh_kernels.twice" in err and "fresh_kernels.thrice" not in err


def _plan_pairs(listed):
    return sorted((key, sig) for key, sig, _seconds in listed)


def test_the_compile_plan_is_committed_and_current(tmp_path):
    """kernels.json lists, per group, exactly the kernels and signatures the group's
    command compiles on a cold cache (callees included, which a warm run only loads
    inside their callers): what a first run's helpers compile is what it needs."""
    import json

    from postproc.runtime.precompile import PLAN

    committed = json.loads(PLAN.read_text())
    for group in ("post", "workspace"):
        env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / group)}
        run = subprocess.run(
            [sys.executable, "-m", "postproc.cli.warmup", group],
            env=env, cwd=tmp_path, capture_output=True, text=True, check=True,
        )  # fmt: skip
        assert _plan_pairs(json.loads(run.stdout)) == _plan_pairs(committed[group]), (
            "run `hexapod warmup --record-kernels` and commit postproc/runtime/kernels.json"
        )


def _fresh(folder, name: str, body: str) -> dict[str, str]:
    """A module ``name`` in ``folder`` whose one function (``body``) is a cached kernel,
    and the environment giving it an empty cache there."""
    head = "import numpy as np\nfrom postproc.runtime.compiled import compiled\n@compiled()\n"
    (folder / f"{name}.py").write_text(head + body)
    return {**os.environ, "NUMBA_CACHE_DIR": str(folder / "cache")}


LOCKED = """
import sys, time
from pathlib import Path
sys.path.insert(0, sys.argv[1])
from numba.core import event
from postproc.runtime.compiled import holding
import fresh_lock
out = Path(sys.argv[1])
compiles = []
class Count(event.Listener):
    def on_start(self, ev): pass
    def on_end(self, ev): compiles.append(ev.data["dispatcher"].py_func.__name__)
event.register("numba:compile", Count())
if sys.argv[2] == "first":
    with holding(fresh_lock.halve):
        (out / "held").touch()
        while not (out / "calling").exists():
            time.sleep(0.01)
        time.sleep(0.3)  # the second is waiting on the lock by now, or not at all
        assert fresh_lock.halve(3.0) == 1.5
        released = time.time()
    print(len(compiles), released)
else:
    while not (out / "held").exists():
        time.sleep(0.01)
    called = time.time()
    (out / "calling").touch()
    assert fresh_lock.halve(3.0) == 1.5
    print(len(compiles), called)
"""


def test_a_kernel_another_process_is_compiling_is_waited_for_and_loaded(tmp_path):
    """Two processes needing one uncached kernel at once: the second waits on the first's
    lock instead of compiling it too, then loads what the first saved."""
    env = _fresh(tmp_path, "fresh_lock", "def halve(x):\n    return 0.5 * x\n")
    (tmp_path / "locked.py").write_text(LOCKED)
    pipe = subprocess.PIPE
    procs = [
        subprocess.Popen(
            [sys.executable, str(tmp_path / "locked.py"), str(tmp_path), role],
            env=env,
            stdout=pipe,
            stderr=pipe,
            text=True,
        )
        for role in ("first", "second")
    ]
    (first, first_err), (second, second_err) = (p.communicate(timeout=120) for p in procs)
    assert all(p.returncode == 0 for p in procs), first_err + second_err
    first_compiles, released = first.split()
    second_compiles, called = second.split()
    assert float(called) < float(released)  # the second asked while the first held it
    assert (int(first_compiles), int(second_compiles)) == (1, 0)


HELPED = """
import contextlib, os, sys
from numba.core import event
from postproc.cli.main import main
from postproc.runtime.compiled import KERNELS
mine = []
class Count(event.Listener):
    def on_start(self, ev): pass
    def on_end(self, ev):
        if os.getpid() == pid and any(ev.data["dispatcher"] is k for k in KERNELS):
            mine.append(ev.data["dispatcher"].py_func.__name__)
pid = os.getpid()
event.register("numba:compile", Count())
with contextlib.redirect_stdout(sys.stderr):
    assert main(["post", "-o", "legs.npy"]) == 0
print(len(mine))
"""


def test_a_first_run_shares_its_compiling_with_helpers_and_compiles_nothing_twice(tmp_path):
    """A first `hexapod post` on a cold cache: helper processes compile part of the plan
    (the command compiles fewer than all), every kernel is compiled once in all, and the
    progress counts them all, whoever compiled them."""
    import json

    from postproc.runtime.precompile import PLAN

    planned = {key.split(":")[1] for key, _, _ in json.loads(PLAN.read_text())["post"]}
    env = {
        **os.environ,
        "NUMBA_CACHE_DIR": str(tmp_path / "cache"),
        "HEXAPOD_COMPILE_HELPERS": "1",
    }
    run = subprocess.run(
        [sys.executable, "-c", HELPED], env=env, cwd=tmp_path, capture_output=True, text=True
    )
    assert run.returncode == 0, run.stderr
    assert f"compiling {len(planned)} kernels, once, 2 processes side by side" in run.stderr
    compiled = [
        line.split(": ", 1)[1].split(" (")[0].split(".")[-1]
        for line in run.stderr.splitlines()
        if line.startswith("  compiled ")
    ]
    assert sorted(compiled) == sorted(planned)  # each once, by one process or the other
    assert 0 < int(run.stdout) < len(planned)
    assert f"compiled {len(planned)}/{len(planned)}:" in run.stderr


def test_a_stale_compile_plan_only_loses_the_head_start(tmp_path, monkeypatch):
    """Entries of kernels.json that no longer resolve (a renamed kernel, a bad type) are
    left out, and a signature the kernel no longer takes fails quietly in the helper:
    the command compiles what it calls, as without a plan."""
    import json

    from postproc.gcode import lexer_compiled as lexer
    from postproc.runtime import precompile

    stale = tmp_path / "kernels.json"
    stale.write_text(
        json.dumps(
            {
                "post": [
                    ["postproc.gcode.lexer_compiled:_gone", "(float64,)", 1.0],
                    ["postproc.nowhere:_lex", "(float64,)", 1.0],
                    ["postproc.gcode.lexer_compiled:_lex", "(NoSuchType,)", 1.0],
                    ["postproc.gcode.lexer_compiled:_lex", "(float64, float64)", 1.0],
                    "not an entry",
                ]
            }
        )
    )
    monkeypatch.setattr(precompile, "PLAN", stale)
    precompile.plan.cache_clear()
    try:
        entries = precompile.plan("post")
        assert [(k, str(sig)) for k, sig, _ in entries] == [(lexer._lex, "(float64, float64)")]
        precompile.load("post")  # the wrong signature: a typing error, swallowed
        assert precompile.plan("workspace") == []
    finally:
        precompile.plan.cache_clear()


COLLECTED = """
import gc, sys
sys.path.insert(0, sys.argv[1])
from numba.core import event
from postproc.runtime.compiled import COMPILE_GC_THRESHOLD
import fresh_gc
seen = []
class Threshold(event.Listener):
    def on_start(self, ev): seen.append(gc.get_threshold())
    def on_end(self, ev): pass
event.register("numba:compile", Threshold())
before = gc.get_threshold()
assert fresh_gc.total(fresh_gc.np.arange(4.0)) == 6.0
print(before == gc.get_threshold(), len(seen), all(t[0] == COMPILE_GC_THRESHOLD for t in seen),
      before[1:] == seen[0][1:], before[0] < COMPILE_GC_THRESHOLD)
"""


def test_the_collector_runs_less_often_inside_a_compile_and_as_before_after_it(tmp_path):
    """Inside every compile (the kernel's and those nested in it: np.empty's, say) the
    first threshold is raised; the thresholds are as they were once it returns."""
    body = "def total(x):\n    y = np.empty(len(x))\n    y[:] = x\n    return y.sum()\n"
    env = _fresh(tmp_path, "fresh_gc", body)
    (tmp_path / "collected.py").write_text(COLLECTED)
    run = subprocess.run(
        [sys.executable, str(tmp_path / "collected.py"), str(tmp_path)],
        env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    restored, compiles, raised, rest_kept, default_lower = run.stdout.split()
    assert int(compiles) >= 2  # the kernel and at least one nested compile
    assert (restored, raised, rest_kept, default_lower) == ("True",) * 4


def test_a_portable_cache_is_built_for_the_generic_cpu_and_loads_without_compiling(tmp_path):
    """``hexapod warmup --portable`` compiles for numba's generic CPU (each cached kernel's
    key names it) and marks the cache; a later process given only the cache folder
    finds the mark, compiles for that CPU too, and so loads every kernel (it says
    nothing of compiling). The same program through a host-CPU cache gives the same
    legs to within the planner's fast-math rounding."""
    cache = tmp_path / "cache"
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_CPU")}
    env["NUMBA_CACHE_DIR"] = str(cache)
    cli = [sys.executable, "-m", "postproc.cli"]
    warm = subprocess.run([*cli, "warmup", "--portable"], env=env, capture_output=True, text=True)
    assert warm.returncode == 0, warm.stderr
    assert (cache / "hexapod-portable-cache").is_file()
    keys = set()
    for index in cache.rglob("*.nbi"):
        with index.open("rb") as f:
            pickle.load(f)  # numba's version
            _stamp, overloads = pickle.loads(f.read())
        keys |= {key[1][1:] for key in overloads}  # (cpu name, features)
    assert keys == {("generic", "")}
    prog = tmp_path / "p.ngc"
    prog.write_text(SMALL)
    run = subprocess.run(
        [*cli, "post", str(prog), "-o", str(tmp_path / "legs.npy")],
        env=env, capture_output=True, text=True,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "preparing" not in run.stderr and "compiled" not in run.stderr
    host = {**env, "NUMBA_CACHE_DIR": str(tmp_path / "host")}
    run = subprocess.run(
        [*cli, "post", str(prog), "-o", str(tmp_path / "host.npy")],
        env=host, capture_output=True, text=True,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "preparing the compiled planner" in run.stderr  # (no mark there: its own CPU)
    legs, theirs = np.load(tmp_path / "legs.npy"), np.load(tmp_path / "host.npy")
    assert legs.shape == theirs.shape and legs.dtype == theirs.dtype
    for name in legs.dtype.names:
        assert np.allclose(legs[name], theirs[name], rtol=0, atol=1e-9), name

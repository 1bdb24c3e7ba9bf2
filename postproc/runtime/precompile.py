"""Compiling ahead of a first run: helper processes compile the kernels a command is
about to need while the command itself runs, so idle cores share the wait.

numba compiles a kernel when it is first called, with the types of that call, so a
fresh install's first ``hexapod post`` compiles its kernels one after another on one
core. ``kernels.json`` (beside this module) lists, per command group, each kernel
with the signature the group's command calls it with, in the order the command
first needs them: ``hexapod warmup --record-kernels`` writes it from a run on a cold
cache, and a test keeps it current. A command of a group that finds some of them
not yet cached starts helpers that walk that list, each taking the next kernel
nobody is compiling (the kernels' lock files, see ``compiled``), while the command
runs as it always does: where it reaches a kernel a helper is compiling, it waits
for it and loads what the helper saved. A kernel missing from the list (another
signature, a newer kernel) the command compiles itself, as before.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import signal
from functools import cache
from pathlib import Path
from typing import Any

from numba.core import types

from .compiled import KERNELS, holding, index_path
from .processes import cores, worker_context

PLAN = Path(__file__).with_name("kernels.json")

_TYPES = {name: getattr(types, name) for name in dir(types)} | {"bool": types.boolean}

_helpers: list[Any] = []


@cache
def plan(group: str) -> list[tuple[Any, Any, float]]:
    """The group's kernels (the kernel, its signature's types, the seconds it took to
    compile when recorded), in the order its command needs them. An entry that no
    longer resolves (a kernel renamed since the file was written: a test says so) is
    left out: the command compiles what it calls either way."""
    try:
        listed = json.loads(PLAN.read_text()).get(group, [])
    except (OSError, ValueError, AttributeError):  # none, or unreadable
        return []
    entries = []
    for entry in listed:
        try:
            key, sig, took = entry
            entries.append((kernel(str(key)), eval(str(sig), _TYPES), float(took)))
        except Exception:  # any stale or malformed entry is skipped alike
            continue
    # (a kernel numba cannot cache here compiles in each process: nothing to share)
    return [e for e in entries if any(e[0] is k for k in KERNELS)]


def kernel(key: str) -> Any:
    """The kernel named ``module:function`` (its module imported)."""
    module, _, name = key.partition(":")
    return getattr(importlib.import_module(module), name)


def pending(group: str) -> list[Any]:
    """The group's kernels whose cache holds nothing yet."""
    return [k for k in dict.fromkeys(e[0] for e in plan(group)) if not cached(k)]


def cached(k: Any) -> bool:
    """Whether ``k``'s cache index exists (a cached kernel has one signature)."""
    return index_path(k).exists()


def helpers_for(left: list[Any], most: int | None = None) -> int:
    """How many helpers to start for ``left`` kernels: one per core (the command waits
    for them much of the time), at most ``most``, never more than the kernels beside
    the command's own."""
    return max(0, min(len(left) - 1, cores() if most is None else most))


def start(group: str, helpers: int) -> None:
    """Start ``helpers`` processes compiling ``group``'s kernels ahead of the command.

    numba's compiler is set up first (half a second: LLVM, and its tables of what it
    can compile), which the command needs anyway, so that forked helpers start with
    it instead of each repeating it."""
    from numba.core.registry import cpu_target

    cpu_target.typing_context.refresh()
    cpu_target.target_context.refresh()
    ctx = worker_context()
    for _ in range(helpers):
        p = ctx.Process(target=_helper, args=(group,), name=f"precompile-{group}", daemon=True)
        p.start()
        _helpers.append(p)


def stop() -> None:
    """End the helpers still running (a command that needed fewer kernels than listed):
    a kernel half compiled is simply not saved (numba writes its files whole)."""
    while _helpers:
        p = _helpers.pop()
        if p.is_alive():
            p.terminate()
        p.join()


def load(group: str) -> None:
    """Have every kernel of ``group`` ready in this process now (a long-lived worker
    warming up): those nobody is compiling compiled here, the rest waited for, then
    each loaded from the cache."""
    _help(group)
    for k, sig, _ in plan(group):
        _compile(k, sig)


def _help(group: str) -> None:
    """A helper: each listed kernel that nobody is compiling and the cache lacks, the
    longest to compile first (the command itself takes them in the order it needs
    them; a callee another process is compiling is waited for)."""
    for k, sig, _ in sorted(plan(group), key=lambda e: -e[2]):
        if cached(k):
            continue
        with holding(k, wait=False) as mine:
            if mine and not cached(k):
                _compile(k, sig)


def _compile(k: Any, sig: Any) -> None:
    """Compile (or load) ``k`` for ``sig``; a signature the kernel no longer takes (a
    plan older than the code) only loses the head start: the command compiles what it
    calls."""
    with contextlib.suppress(Exception):  # numba's typing errors, among others
        k.compile(sig)


def _helper(group: str) -> None:
    """A helper process's life: the plan's kernels, as :func:`_help` takes them. Ctrl-C
    is the command's to handle (it ends its helpers on its way out)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _help(group)

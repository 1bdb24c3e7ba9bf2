"""numba set up for compiling this package's kernels: three changes to how its compiler
works, each making a first run's compiling cheaper and none changing what it compiles.

numba's own code is changed in place, at import of ``compiled`` and before any kernel
is compiled; each change checks that numba is laid out as it expects and otherwise
leaves it alone (another numba release), and a test checks each against numba's own
reading of the same thing.
"""

from __future__ import annotations

import sys
from typing import Any


def adjust_numba() -> None:
    """All three changes, each made once."""
    _arraymath_without_blas_probe()
    _flags_compared_directly()
    _scalar_operators_skip_array_rules()


def _arraymath_without_blas_probe() -> None:
    """Import numba's array-math module with its probe for scipy's BLAS failing.

    numba imports that module when a process loads its first kernel, and the module
    imports scipy.linalg at once to learn whether np.convolve and np.correlate may call
    BLAS: 0.13-0.28 s of every command's start-up, spent before the job's first worker
    exists, for two functions no kernel here uses (they fall back to a plain loop).
    Kernels that call np.dot or np.linalg still import scipy when they are compiled.
    Nothing changes where scipy.linalg is loaded already.
    """
    if "scipy.linalg" in sys.modules or "numba.np.arraymath" in sys.modules:
        return
    held = sys.modules.get("scipy")
    sys.modules["scipy"] = None  # type: ignore[assignment]  # import scipy... raises
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        if held is None:
            del sys.modules["scipy"]
        else:
            sys.modules["scipy"] = held


def _flags_compared_directly() -> None:
    """numba's compile flags hashed and compared without a property call per option.

    Typing a call looks its implementation up in a cache keyed by the compile's flags
    (a ``TargetConfig``), whose hash and equality rebuilt a dict of every option through
    one property call apiece (10-12 µs a dict): compiling the post group's kernels
    hashed flags 31 000 times and built 55 000 such dicts to compare them, about 0.6 s
    of 12 s. numba's hash is that of the sorted option names (``sorted`` of a dict
    gives its keys), one per class, so it is computed once per class; values are read
    from the instance's dict, else the option's default, as each property reads them.
    Equality is unchanged (every option's value), known at once where both have the
    same options set alike. Nothing changes where numba's flags are not laid out so
    (another numba release): a test compares all three with a plain reading.
    """
    from numba.core.targetconfig import Option, TargetConfig

    if "_values" not in getattr(TargetConfig, "__slots__", ()) or "_default" not in getattr(
        Option, "__slots__", ()
    ):
        return
    hashes: dict[type, int] = {}

    def values(self: TargetConfig) -> dict[str, Any]:
        own = self._values
        return {k: own.get(k, o._default) for k, o in self.options.items()}

    def hash_(self: TargetConfig) -> int:
        h = hashes.get(type(self))
        if h is None:
            h = hashes[type(self)] = hash(tuple(sorted(self.options)))
        return h

    def eq(self: TargetConfig, other: object) -> bool:
        if not isinstance(other, TargetConfig):
            return NotImplemented
        if type(self) is type(other) and self._values == other._values:
            return True  # the same options set alike (the usual case): the same values
        return values(self) == values(other)

    TargetConfig.values, TargetConfig.__hash__, TargetConfig.__eq__ = values, hash_, eq


def _scalar_operators_skip_array_rules() -> None:
    """A binary operator on scalars is not typed through numpy's array rules.

    numba types ``a + b`` by trying each of the operator's templates; the one for
    arrays looks up the matching numpy ufunc loop for the operands' types before it
    checks that one of them is an array, and returns nothing when none is. Compiling
    the post group's kernels typed 6 860 scalar operators so, all refused, in 0.43 s
    of 10.2 s. The check now comes first, as numba's own unary and in-place array
    rules already have it: with no array among the operands (an optional one counts
    as its type), nothing, as before.
    """
    from numba.core import types
    from numba.core.typing.npydecl import NumpyRulesArrayOperator

    if "generic" not in vars(NumpyRulesArrayOperator):
        return
    typed = NumpyRulesArrayOperator.generic

    def generic(self: Any, args: tuple, kws: dict) -> Any:
        for a in args:
            if isinstance(a.type if isinstance(a, types.Optional) else a, types.ArrayCompatible):
                return typed(self, args, kws)
        return None

    NumpyRulesArrayOperator.generic = generic

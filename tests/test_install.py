"""An install the user cannot write: the package built as a wheel, installed (not
editable) into folders of mode 555 and files of 444, and `hexapod post` run twice by a
process that the permission bits bind. numba cannot cache beside such a package; the
kernels must land in the user's cache folder on the first run and load from there on
the second, never compiled again.

Python here lives under /root, which no other user may read, so the process is not
another user's: it is root's with the capabilities that override permission bits
taken away (``setpriv``), which can no more write the install than a user could."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BOUND = "-dac_override,-dac_read_search,-fowner"
"""The capabilities dropped: what lets root write where the permission bits say no."""


def _bound(home: Path, *command: str, **env: str) -> subprocess.CompletedProcess:
    """``command`` run bound by permission bits, with only the environment a login gives."""
    keep = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(home), **env}
    return subprocess.run(
        ["setpriv", f"--bounding-set={BOUND}", "--", "env", "-i",
         *[f"{k}={v}" for k, v in keep.items()], *command],
        cwd=home, capture_output=True, text=True, timeout=600,
    )  # fmt: skip


@pytest.fixture
def read_only_install():
    """(the install's folder, the user's home), or a skip saying what is missing."""
    if os.geteuid() != 0 or shutil.which("setpriv") is None:
        pytest.skip("needs root and setpriv to drop the permission override")
    base = Path(tempfile.mkdtemp(prefix="hexapod-ro-"))
    try:
        deps = sysconfig.get_paths()["purelib"]  # numpy, numba... as this venv has them
        home = base / "home"
        home.mkdir()
        base.chmod(0o555)
        probe = _bound(home, "touch", str(base / "probe"))
        base.chmod(0o755)
        if probe.returncode == 0:
            pytest.skip("dropping the capabilities does not bind this process here")
        src = base / "src"
        for part in ("postproc", "service", "hil_sim"):
            shutil.copytree(ROOT / part, src / part, ignore=shutil.ignore_patterns("__pycache__"))
        for name in ("pyproject.toml", "README.md"):
            shutil.copy(ROOT / name, src / name)
        wheels, site = base / "wheels", base / "site"
        pip = [sys.executable, "-m", "pip", "--quiet"]
        built = subprocess.run([*pip, "wheel", "--no-deps", "-w", wheels, src], capture_output=True)
        assert built.returncode == 0, built.stderr.decode()[-2000:]
        (wheel,) = wheels.glob("*.whl")
        put = [*pip, "install", "--no-deps", "--no-compile", "--target", site, wheel]
        installed = subprocess.run(put, capture_output=True)
        assert installed.returncode == 0, installed.stderr.decode()[-2000:]
        for d in (*site.rglob("*"), site):
            d.chmod(0o555 if d.is_dir() else 0o444)  # nobody may write, root bound alike
        yield site, home, deps
    finally:
        for d in base.rglob("*"):
            if d.is_dir():
                d.chmod(0o755)
        shutil.rmtree(base, ignore_errors=True)


def test_a_read_only_install_compiles_once_into_the_users_cache(read_only_install):
    site, home, deps = read_only_install
    path = f"{site}{os.pathsep}{deps}"
    out = home / "legs.npy"
    post = [sys.executable, "-m", "postproc.cli", "post", "-o", str(out)]
    where = _bound(home, sys.executable, "-c", "import postproc; print(postproc.__file__)",
                     PYTHONPATH=path)  # fmt: skip
    assert where.stdout.strip().startswith(str(site)), where  # the installed copy runs
    first = _bound(home, *post, PYTHONPATH=path)
    assert first.returncode == 0, first.stderr
    assert "preparing the compiled planner (first run after install)" in first.stderr
    cached = list((home / ".cache").rglob("*.nbi"))
    assert len(cached) >= 15  # kept in the user's cache folder...
    assert not list(site.rglob("*.nbi"))  # ...never beside the package it cannot write
    second = _bound(home, *post, PYTHONPATH=path)
    assert second.returncode == 0, second.stderr
    assert "preparing" not in second.stderr and "compiled" not in second.stderr
    assert sorted((home / ".cache").rglob("*.nbi")) == sorted(cached)  # nothing compiled again

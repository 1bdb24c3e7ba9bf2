"""The package's layout: stages that import only the stages below them, public names that
kept working through the move into stage folders, and the legs it made unchanged by it."""

from __future__ import annotations

import ast
import hashlib
import importlib
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from postproc.cli.main import main
from postproc.cli.post import DEMO

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "postproc"

# The stages of the main job, lowest first: a module may import its own stage and the
# stages of lower layers only (stages on one layer know nothing of each other).
LAYERS = {
    "runtime": 0,
    "errors": 0,
    "canon": 0,
    "machine": 1,
    "gcode": 1,
    "motion": 2,
    "workspace": 2,
    "kinematics": 2,  # the public name of machine.kinematics, an alias of it
    "checks": 3,
    "output": 4,
    "canbus": 4,
    "pipeline": 5,
    "placement": 6,
    "cli": 7,
}

# sha256 of the legs and poses `hexapod post` wrote at e858c03, the commit before the
# files moved into their stage folders (numpy's .npy arrays: t, line, l1..l6; and
# t, line, x..yaw), and of the generated program itself.
BEFORE_THE_MOVE = {
    "demo": (
        "23091266debdc0e64d4c8a6f0490cf63b667e67ab054b83a2490ccb539868452",
        "7d784076f6ed4c37a11a19fa130e630322337e0229794626c17f5605a2ba2941",
    ),
    "cam100k": (
        "d4fbe1a7020a71a04c6b61849cf057f63402b509ef4a5fae79bb43fd344d6e67",
        "e16b5be744fcae3cda82059b852eaa8c91666d6ce30f9e3bafa394420e3daf62",
    ),
}
CAM100K_PROGRAM = "e909a2a77e2681f65582a88e51c0f130e845d8a1efaf47262b7e4a918a0a4643"


def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path, root: Path) -> list[tuple[int, str]]:
    """(line, absolute module) of every import in a module, relative ones resolved; a
    ``from PACKAGE import NAME`` counts as an import of ``PACKAGE.NAME`` where that is a
    module of the tree."""
    mod = _module_name(path, root)
    package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join([*base, node.module] if node.module else base)
            else:
                target = node.module or ""
            for a in node.names:
                sub = root / f"{target}.{a.name}".replace(".", "/")
                is_module = sub.with_suffix(".py").exists() or sub.is_dir()
                found.append((node.lineno, f"{target}.{a.name}" if is_module else target))
    return found


def _stage(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if parts[0] == "postproc" and len(parts) > 1 else None


def _slips(root: Path) -> list[str]:
    """Every import in ``root/postproc`` of a stage on the same layer or above, or of
    ``service`` or ``hil_sim``, as ``FILE:LINE: ...``."""
    slips = []
    package = root / "postproc"
    for path in sorted(package.rglob("*.py")):
        if path == package / "__init__.py":
            continue  # the package's face: it only names what the stages hold
        here = _stage(_module_name(path, root))
        for line, target in _imports(path, root):
            where = f"{path.relative_to(root)}:{line}"
            if target.split(".")[0] in ("service", "hil_sim"):
                slips.append(f"{where}: postproc imports {target}")
            there = _stage(target)
            if there is not None and there != here and LAYERS[there] >= LAYERS[here]:
                slips.append(f"{where}: {here} imports {target}")
    return slips


def test_every_module_of_postproc_belongs_to_a_stage():
    for path in PACKAGE.rglob("*.py"):
        if path != PACKAGE / "__init__.py":
            assert _stage(_module_name(path, ROOT)) in LAYERS, path


def test_no_stage_imports_a_stage_above_it_or_beside_it():
    assert _slips(ROOT) == []


def test_the_layering_check_sees_each_kind_of_slip(tmp_path):
    """The check itself, on a small tree: an import up a layer, one across a layer, one of
    the service, relative and absolute, are each found at their line."""
    for rel in ("postproc/machine", "postproc/gcode", "postproc/motion"):
        (tmp_path / rel).mkdir(parents=True)
        (tmp_path / rel / "__init__.py").write_text("")
    (tmp_path / "postproc/__init__.py").write_text("")
    (tmp_path / "postproc/pipeline.py").write_text("")
    (tmp_path / "postproc/machine/model.py").write_text("import math\nfrom ..pipeline import Job\n")
    (tmp_path / "postproc/gcode/reader.py").write_text("from postproc.machine import model\n")
    (tmp_path / "postproc/motion/path.py").write_text(
        "from ..gcode import reader\nfrom .. import machine\nimport service.app\n"
    )
    assert _slips(tmp_path) == [
        "postproc/gcode/reader.py:1: gcode imports postproc.machine.model",
        "postproc/machine/model.py:2: machine imports postproc.pipeline",
        "postproc/motion/path.py:3: postproc imports service.app",
    ]


def _circles(folder: Path, root: Path) -> list[list[str]]:
    """The import circles among the modules of ``folder`` (imports for type checking
    count: a circle of names is one of modules), each as its modules in order."""
    mods = {_module_name(p, root): p for p in folder.glob("*.py") if p.name != "__init__.py"}
    graph = {m: {t for _, t in _imports(p, root) if t in mods and t != m} for m, p in mods.items()}
    found, state = [], {}

    def visit(m: str, path: list[str]) -> None:
        state[m] = "open"
        for t in sorted(graph[m]):
            if state.get(t) == "open":
                found.append([*path[path.index(t) :], t])
            elif t not in state:
                visit(t, [*path, t])
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    return found


def test_the_interpreter_is_built_around_its_state_without_circles():
    """gcode/: no import circle (the helpers take the state, never the driver), no module
    over 700 lines, no class over 400."""
    folder = PACKAGE / "gcode"
    assert _circles(folder, ROOT) == []
    for path in folder.glob("*.py"):
        text = path.read_text()
        assert len(text.splitlines()) <= 700, path.name
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ClassDef):
                assert node.end_lineno - node.lineno + 1 <= 400, (path.name, node.name)


def test_the_circle_check_finds_a_circle_through_a_type_only_import(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from . import b\n")
    (pkg / "b.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .c import X\n"
    )
    (pkg / "c.py").write_text("from .a import Y\n")
    (pkg / "d.py").write_text("from . import a\n")
    assert _circles(pkg, tmp_path) == [["pkg.a", "pkg.b", "pkg.c", "pkg.a"]]


def test_each_stage_folder_says_what_it_takes_and_gives():
    for folder in sorted(p for p in PACKAGE.iterdir() if (p / "__init__.py").exists()):
        doc = ast.get_docstring(ast.parse((folder / "__init__.py").read_text()))
        assert doc and len(doc.split()) >= 8, folder


def test_the_public_names_keep_working():
    import postproc
    import postproc.gcode
    import postproc.machine
    import postproc.pipeline
    from postproc import kinematics
    from postproc.machine import kinematics as moved

    assert kinematics is moved is postproc.kinematics
    assert callable(postproc.kinematics.inverse) and callable(postproc.kinematics.forward)
    assert callable(postproc.gcode.parse_file)
    m = postproc.machine.load("paper")
    assert isinstance(m, postproc.machine.Machine)
    assert postproc.pipeline.Job and postproc.pipeline.Options
    with pytest.raises(AttributeError):
        _ = postproc.no_such_name


def test_import_postproc_kinematics_works_in_a_fresh_process():
    code = (
        "import postproc.kinematics as k, postproc.machine.kinematics as m; "
        "assert k is m and callable(k.inverse); print('ok')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "ok", out.stderr


def test_every_dotted_name_the_readme_and_docs_use_resolves():
    """Each ``postproc.…`` name in README.md and docs/*.md is a module or an attribute of
    one, and each ``from postproc… import a, b`` imports."""
    texts = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    names, froms = set(), set()
    for path in texts:
        text = path.read_text()
        names |= set(re.findall(r"\bpostproc(?:\.[a-z_][a-z0-9_]*)+", text))
        froms |= set(re.findall(r"from (postproc[a-z0-9_.]*) import ([A-Za-z0-9_, ]+)", text))
    assert names and froms
    for name in sorted(names):
        parts = name.split(".")
        for cut in range(len(parts), 0, -1):  # the longest importable head, then attributes
            try:
                obj = importlib.import_module(".".join(parts[:cut]))
            except ModuleNotFoundError:
                continue
            for attr in parts[cut:]:
                obj = getattr(obj, attr)
            break
        else:
            pytest.fail(f"{name} does not resolve")
    for module, imported in sorted(froms):
        mod = importlib.import_module(module)
        for attr in imported.replace(" ", "").split(","):
            assert hasattr(mod, attr), (module, attr)


def _sha(path: Path) -> str:
    return hashlib.sha256(np.ascontiguousarray(np.load(path)).tobytes()).hexdigest()


def test_the_legs_are_those_written_before_the_move(tmp_path):
    """Moves only: the demo's and a generated 100 k-line program's legs and poses are the
    bytes the commit before the move wrote."""
    path = ROOT / "benchmarks" / "post.py"  # its CAM-like generator (benchmarks/ is no package)
    spec = importlib.util.spec_from_file_location("benchmark_post", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    cam = tmp_path / "cam100k.ngc"
    bench.write_program(cam, 100_000)
    assert hashlib.sha256(cam.read_bytes()).hexdigest() == CAM100K_PROGRAM
    for name, program in (("demo", DEMO), ("cam100k", cam)):
        legs, poses = tmp_path / f"{name}.npy", tmp_path / f"{name}-poses.npy"
        assert main(["post", str(program), "-o", str(legs), "--poses", str(poses)]) == 0
        assert (_sha(legs), _sha(poses)) == BEFORE_THE_MOVE[name], name


def _loaded_after(code: str) -> tuple[bool, bool]:
    """(numpy loaded, numba loaded) in a fresh process after ``code``."""
    probe = f"import sys\n{code}\nprint('numpy' in sys.modules, 'numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    numpy, numba = out.stdout.split()[-2:]
    return numpy == "True", numba == "True"


def test_help_loads_neither_numpy_nor_the_compiler(tmp_path):
    code = (
        "from postproc.cli.main import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass"
    )
    assert _loaded_after(code) == (False, False)


@pytest.mark.parametrize(
    "argv",
    [
        ["machine", "show", "paper"],
        ["machine", "check", "paper"],
        ["machine", "list"],
        ["ik", "--pose", "0", "0", "50", "1", "-2", "3"],
        ["fk", "--legs", "450", "450", "450", "450", "450", "450"],
    ],
)
def test_commands_that_run_no_kernel_load_no_compiler(argv):
    """The bed's geometry at a pose or two is element-wise numpy (the conventions of
    machine/convention.py): these commands never load numba."""
    code = f"from postproc.cli.main import main\nmain({argv!r})"
    assert _loaded_after(code)[1] is False


def test_a_short_parse_loads_no_compiled_code_and_a_long_one_does(tmp_path):
    """A program of a few lines is read in Python, without numpy (nothing in it needs
    an array: a program placed, or SIN, COS and TAN, load it); past the lexer's
    PYTHON_LINES the compiled reader takes over (and reads the same moves)."""
    from postproc.gcode.lexer import COMPILED_BYTES, PYTHON_LINES

    short, long = tmp_path / "short.ngc", tmp_path / "long.ngc"
    short.write_text("N10 G1 X1 F100 (cut)\nG1 X2\nM2\n")
    long.write_text(
        "".join(f"N{k} G1 X{k % 7}.5 Y-{k % 3} F300.\n" for k in range(PYTHON_LINES * 2))
    )
    parse = "from postproc.cli.main import main\nmain(['parse', {!r}])"
    assert _loaded_after(parse.format(str(short))) == (False, False)
    assert _loaded_after(parse.format(str(long)))[1] is True
    # more lines than PYTHON_LINES in fewer bytes than COMPILED_BYTES: read in Python to
    # its end (the compiler loaded for its last lines would cost more than them)
    mid = tmp_path / "mid.ngc"
    mid.write_text("".join(f"G1 X{k % 7}.5 F300\n" for k in range(PYTHON_LINES + 5000)))
    assert mid.stat().st_size < COMPILED_BYTES
    assert _loaded_after(parse.format(str(mid)))[1] is False
    trig = tmp_path / "trig.ngc"
    trig.write_text("G1 X[COS[60]] F100\nM2\n")
    assert _loaded_after(parse.format(str(trig))) == (True, False)

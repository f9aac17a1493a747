"""The house rules of docs/architecture.md, enforced: what may import what, and the wheel.

Every module of ``rastflow/``, ``blocks/`` and ``controllers/`` is parsed (no import is
executed) and every ``import`` in it, at module level or inside a function, is checked
against the stage ranks below: a module may import its own stage and the stages ranked
below it, never one above. Blocks and controllers may import only the block toolkit.
"""

from __future__ import annotations

import ast
import os
import pathlib
import shutil
import subprocess
import sys
import zipfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]

# Stage (first component below ``rastflow.``) -> rank. A module imports only from its own
# stage or a lower rank. Keep this table and docs/architecture.md's in step.
RANKS = {
    "errors": 0,          # foundation: the error types with their file:line locations
    "cache": 0,           # foundation: the per-user cache folder (generated code, units)
    "units": 1,           # foundation: pint quantities -> SI, once, at load time
    "files": 1,           # foundation: output folders of regular files, atomic replacement
    "block": 2,           # block toolkit: the Block protocol, ports, states, params
    "numerics": 2,        # block toolkit: njit-able helpers (friction, saturation, ...)
    "tables": 2,          # block toolkit: lookup tables read at build time
    "expr": 2,            # block toolkit: checked expressions (the expr block), dimensions
    "_user": 2,           # block toolkit: block classes from Python files beside a diagram
    "registry": 3,        # block toolkit: @register and type lookup (entry points)
    "diagram": 4,         # YAML -> DiagramSpec
    "solvers": 5,         # fixed-step and variable-step integrators (model-agnostic)
    "recording": 6,       # Recorder protocol, MCAP/CSV writers and readers, Result
    "model": 7,           # DiagramSpec + registry -> CompiledModel
    "codegen": 8,         # CompiledModel -> generated Python / numba kernels and loops
    "engine": 9,          # CompiledModel + solver + Recorder -> a run
    "analysis": 10,       # questions asked of a CompiledModel (stiffness, steady state)
    "api": 11,            # rastflow.load (a steady start, if asked) / rastflow.simulate
    "runs": 12,           # many runs: pool, executors, sweeps (a client of the api)
    "views": 12,          # inspect, plot, graph, replay of run files and diagrams
    "ra": 13,             # the RA paper's application: a client of the engine
    "cli": 14,            # argv -> the library calls; the only place that prints
}
TOOLKIT = {"block", "numerics", "tables", "registry", "errors", "units", "cache", "expr"}
PLUGIN_PACKAGES = {"blocks", "controllers"}        # installed as rastflow.blocks / .controllers
# A block knows nothing of YAML, MCAP or the command line (STYLE.md, the brief's standards).
PLUGIN_FORBIDDEN_THIRD_PARTY = {"yaml", "mcap", "foxglove", "click", "networkx", "matplotlib"}
# Nor does the generic core: the engine runs a CompiledModel into a Recorder.
CORE_FORBIDDEN_THIRD_PARTY = {
    "diagram": {"mcap", "foxglove", "click", "matplotlib"},
    "solvers": {"yaml", "mcap", "foxglove", "click", "matplotlib", "networkx"},
    "model": {"yaml", "mcap", "foxglove", "click", "matplotlib"},
    "codegen": {"yaml", "mcap", "foxglove", "click", "matplotlib"},
    "engine": {"yaml", "mcap", "foxglove", "click", "matplotlib"},
}


def _module_name(path: pathlib.Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[0] in PLUGIN_PACKAGES:
        parts.insert(0, "rastflow")
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _sources() -> list[pathlib.Path]:
    out = []
    for top in ("rastflow", *sorted(PLUGIN_PACKAGES)):
        out += sorted(p for p in (ROOT / top).rglob("*.py") if "__pycache__" not in p.parts)
    return out


def _imports(path: pathlib.Path) -> list[tuple[int, str, tuple[str, ...]]]:
    """(line, imported module, names) for every import in the file, nested ones too."""
    module = _module_name(path)
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name, ()) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.append((node.lineno, target, tuple(a.name for a in node.names)))
    return out


def _stage(module: str) -> str | None:
    """``rastflow.engine.runner`` -> ``engine``; the package root itself -> None."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def _violations() -> list[str]:
    bad = []
    for path in _sources():
        module = _module_name(path)
        own = _stage(module)
        rel = path.relative_to(ROOT)
        if own is not None and own not in RANKS and own not in PLUGIN_PACKAGES:
            bad.append(f"{rel}: stage `{own}` has no rank in tests/test_layout.py")
            continue
        for line, target, names in _imports(path):
            where = f"{rel}:{line}: {module} imports {target}"
            top = target.split(".")[0]
            if top != "rastflow":
                forbidden = (PLUGIN_FORBIDDEN_THIRD_PARTY if own in PLUGIN_PACKAGES
                             else CORE_FORBIDDEN_THIRD_PARTY.get(own, set()))
                if top in forbidden:
                    bad.append(f"{where} (stage `{own}` must not use {top})")
                continue
            theirs = _stage(target)
            if own is None or theirs == own:
                continue                    # the package root is a lazy facade; own stage
            if theirs is None:
                # ``import rastflow`` / ``from rastflow import __version__`` read the version;
                # the root's other names are the public API, for blocks and clients only.
                if names and set(names) != {"__version__"} and own not in PLUGIN_PACKAGES:
                    bad.append(f"{where} {names} (stages import the module that defines a "
                               f"name, not the public facade)")
                continue
            if own in PLUGIN_PACKAGES:
                if theirs not in TOOLKIT and theirs not in PLUGIN_PACKAGES:
                    bad.append(f"{where} (blocks and controllers import only the block "
                               f"toolkit: {', '.join(sorted(TOOLKIT))})")
                continue
            if theirs in PLUGIN_PACKAGES:
                bad.append(f"{where} (the engine finds blocks through the registry, "
                           f"never by import)")
                continue
            if theirs not in RANKS:
                bad.append(f"{where} (unknown stage `{theirs}`)")
            elif RANKS[theirs] >= RANKS[own]:
                bad.append(f"{where} (`{own}` rank {RANKS[own]} may not import "
                           f"`{theirs}` rank {RANKS[theirs]})")
    return bad


def test_every_import_goes_down_the_stages():
    assert _violations() == []


def test_the_rule_checker_sees_violations(tmp_path, monkeypatch):
    """The checker is not vacuous: an upward import, a nested one and a block importing
    the engine are all reported."""
    fake = tmp_path
    (fake / "rastflow" / "engine").mkdir(parents=True)
    (fake / "rastflow" / "engine" / "__init__.py").write_text("")
    (fake / "rastflow" / "engine" / "bad.py").write_text(
        "def f():\n    from rastflow.ra.report import run_case\n")
    (fake / "rastflow" / "solvers").mkdir()
    (fake / "rastflow" / "solvers" / "__init__.py").write_text("from ..engine import bad\n")
    (fake / "blocks").mkdir()
    (fake / "blocks" / "__init__.py").write_text("")
    (fake / "blocks" / "pump.py").write_text(
        "import yaml\nfrom rastflow.engine.runner import run\nfrom rastflow.block import Block\n")
    (fake / "controllers").mkdir()
    monkeypatch.setattr(sys.modules[__name__], "ROOT", fake)
    found = "\n".join(_violations())
    assert "rastflow/engine/bad.py:2: rastflow.engine.bad imports rastflow.ra.report" in found
    assert "rastflow/solvers/__init__.py:1: rastflow.solvers imports rastflow.engine" in found
    assert "blocks/pump.py:1" in found and "must not use yaml" in found
    assert "blocks/pump.py:2" in found and "block toolkit" in found
    assert "blocks/pump.py:3" not in found


def test_nothing_outside_ra_and_cli_imports_the_ra_application():
    users = set()
    for path in _sources():
        for _, target, _ in _imports(path):
            if target == "rastflow.ra" or target.startswith("rastflow.ra."):
                users.add(_stage(_module_name(path)))
    assert users <= {"ra", "cli"}


def _source_packages() -> set[str]:
    return {_module_name(p) for p in _sources() if p.name == "__init__.py"}


def test_pyproject_lists_every_package():
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())
                 ["tool"]["setuptools"]["packages"])
    assert listed == _source_packages()


def _build_backend_ok() -> bool:
    try:
        import setuptools
    except ImportError:
        return False
    return tuple(int(x) for x in setuptools.__version__.split(".")[:2]) >= (77, 0)


@pytest.mark.skipif(not _build_backend_ok(), reason="needs setuptools>=77 (in the dev extra)")
def test_wheel_holds_every_module(tmp_path):
    """An editable install hides a package missing from pyproject's list; a wheel does not.
    The build runs on a copy of the sources, so the checkout gains no build/ or egg-info."""
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc")
    for top in ("rastflow", *sorted(PLUGIN_PACKAGES)):
        shutil.copytree(ROOT / top, src / top, ignore=ignore)
    out = tmp_path / "dist"
    out.mkdir()
    code = ("import sys; from setuptools import build_meta; "
            "print(build_meta.build_wheel(sys.argv[1]))")
    proc = subprocess.run([sys.executable, "-c", code, str(out)], cwd=src,
                          capture_output=True, text=True, env={**os.environ,
                                                               "PYTHONWARNINGS": "ignore"})
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    wheel = out / proc.stdout.strip().splitlines()[-1]
    with zipfile.ZipFile(wheel) as zf:
        inside = {n for n in zf.namelist() if n.endswith(".py")}
    expected = {_module_name(p).replace(".", "/") + ("/__init__.py" if p.name == "__init__.py"
                                                      else ".py") for p in _sources()}
    assert expected - inside == set()
    # and the generic top-level names stay out of site-packages
    assert not any(n.startswith(("blocks/", "controllers/")) for n in inside)

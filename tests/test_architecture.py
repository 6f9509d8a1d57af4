"""The rooms' rules, held by the code itself (docs/ARCHITECTURE.md):

* the control core is pure: `firmware_py.core` (and the app, the joint that runs it) imports
  and runs one cycle per controller kind with python-can, cantools, sockets and file I/O made
  unavailable (a subprocess, so the blocks cannot leak into other tests);
* the import direction between rooms, read from the source (every import statement, those
  inside functions and `TYPE_CHECKING` blocks too): the core, and the app that joins it to the
  link, import only the core and a few pure standard modules; the link never imports the
  runtime, the app, the field logger or the plant; the plant's physics imports of the project
  only itself and the firmware's core; the firmware never imports the plant emulator;
* one importer each of `can` (firmware_py/link/canlink.py) and `cantools`
  (firmware_py/link/codec.py) in the shipped packages and scripts.
"""

from __future__ import annotations

import ast
import json
import math
import os
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from firmware_py.runtime.timing import CONTROL_PERIOD_S

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("firmware_py", "plant_emulator")

#: What the core may import besides itself: standard modules without clock, I/O or randomness.
#: A new one is a decision, so it is added here by hand.
CORE_STDLIB = frozenset({"__future__", "abc", "collections", "dataclasses", "enum", "functools",
                         "itertools", "math", "numbers", "operator", "typing"})


# --- the import graph, from the source -----------------------------------------------------
def module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def source_files(*tops: str) -> list[Path]:
    return sorted(p for top in tops for p in (REPO / top).rglob("*.py"))


MODULES = {module_name(p): p for p in source_files(*PACKAGES)}


def imports_of(path: Path) -> Iterator[tuple[int, str]]:
    """(line, module) of every import in `path`; `from a import b` gives `a.b` when that is a
    module of this project (a submodule, not a name), else `a`; relative imports resolved."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            for alias in node.names:
                sub = f"{module}.{alias.name}"
                yield node.lineno, sub if sub in MODULES else module


def in_room(module: str, room: str) -> bool:
    return module == room or module.startswith(room + ".")


def violations(room: str, allowed: Callable[[str], bool]) -> list[str]:
    """`file:line imports module` for each import of a module in `room` that `allowed` (a
    predicate on the imported module's name) refuses."""
    return [f"{MODULES[m].relative_to(REPO)}:{line} imports {target}"
            for m in sorted(MODULES) if in_room(m, room)
            for line, target in imports_of(MODULES[m]) if not allowed(target)]


def _core_allowed(target: str) -> bool:
    return in_room(target, "firmware_py.core") or target.split(".")[0] in CORE_STDLIB


def _link_allowed(target: str) -> bool:
    return not any(in_room(target, r) for r in (
        "firmware_py.runtime", "firmware_py.app", "firmware_py.fieldlog", "firmware_py.deploy",
        "plant_emulator"))


def _physics_allowed(target: str) -> bool:
    if target.split(".")[0] not in PACKAGES:
        return True  # the standard library, numpy, numba
    return in_room(target, "plant_emulator.physics") or in_room(target, "firmware_py.core")


def _firmware_allowed(target: str) -> bool:
    return not in_room(target, "plant_emulator")


RULES = {
    "core imports only the core and pure standard modules": ("firmware_py.core", _core_allowed),
    "the app imports only the core": ("firmware_py.app", _core_allowed),
    "link imports neither runtime, app, fieldlog nor the plant": ("firmware_py.link",
                                                                   _link_allowed),
    "physics imports only physics and the firmware's core": ("plant_emulator.physics",
                                                              _physics_allowed),
    "the firmware never imports the plant emulator": ("firmware_py", _firmware_allowed),
}


@pytest.mark.parametrize("rule", list(RULES))
def test_import_direction(rule: str) -> None:
    room, allowed = RULES[rule]
    assert any(in_room(m, room) for m in MODULES), f"no module in {room}: the room moved?"
    assert violations(room, allowed) == [], rule


@pytest.mark.parametrize(("library", "home"), [("can", "firmware_py/link/canlink.py"),
                                               ("cantools", "firmware_py/link/codec.py")])
def test_one_importer_of_each_bus_library(library: str, home: str) -> None:
    importers = sorted({str(p.relative_to(REPO))
                        for p in source_files(*PACKAGES, "scripts")
                        for _, target in imports_of(p) if in_room(target, library)})
    assert importers == [home]


def test_the_graph_sees_relative_function_level_and_submodule_imports() -> None:
    """The reader itself: the imports it must not miss are there."""
    codec = {t for _, t in imports_of(MODULES["firmware_py.link.codec"])}
    assert "firmware_py.link.e2e" in codec  # `from .e2e import ...`
    node = {t for _, t in imports_of(MODULES["firmware_py.link.node"])}
    assert "firmware_py.link.canlink" in node  # inside a function
    sim = {t for _, t in imports_of(MODULES["plant_emulator.sim_cli"])}
    assert "plant_emulator.closed_loop_cli" in sim  # `from plant_emulator import closed_loop_cli`


# --- purity, by running it ------------------------------------------------------------------
PURITY_PROBE = r'''
import builtins, importlib, importlib.abc, io, json, os, sys

BLOCKED = ("can", "cantools", "socket", "_socket")
reached = []

class Blocker(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            reached.append(f"import {name}")
            raise ImportError(f"blocked by the purity test: {name}")
        return None

def no_file_io(*args, **kwargs):
    reached.append(f"open {args[:1]!r}")
    raise PermissionError("file I/O blocked by the purity test")

modules, period_s = json.loads(sys.argv[1]), float(sys.argv[2])
assert not any(m.split(".")[0] in BLOCKED for m in sys.modules), "loaded before the test"
sys.meta_path.insert(0, Blocker())
builtins.open = io.open = os.open = no_file_io

for name in modules:
    importlib.import_module(name)
from firmware_py.app import ControllerApp
from firmware_py.core.controllers import ControllerConfig, ControllerKind
from firmware_py.core.signals import Measurements, SensorReading

meas = Measurements(sprung_accel_mps2=0.3, roll_rad=0.001, spool_position_m=1e-5,
                    pressure_drop_pa=2e5, stroke_m=0.01)
result = {}
for kind in ControllerKind:
    app = ControllerApp(ControllerConfig(kind=kind), period_s=period_s)
    for step in range(100):
        out = app.cycle(SensorReading(meas, step))
    result[kind.value] = [out.mode.name, out.spool_command_m, out.diagnostics is not None]
loaded = sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED)
print(json.dumps({"file": sys.modules["firmware_py"].__file__, "reached": reached,
                  "loaded": loaded, "result": result}))
'''


def test_core_runs_without_bus_libraries_sockets_or_files() -> None:
    core = sorted(m for m in MODULES if in_room(m, "firmware_py.core"))
    done = subprocess.run(
        [sys.executable, "-c", PURITY_PROBE, json.dumps(core), repr(CONTROL_PERIOD_S)],
        capture_output=True, text=True, timeout=120, cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO), "PYTHONDONTWRITEBYTECODE": "1"})
    assert done.returncode == 0, done.stderr[-3000:]
    probe = json.loads(done.stdout)
    assert Path(probe["file"]).resolve().is_relative_to(REPO)  # this tree's code, not another
    assert probe["reached"] == [] and probe["loaded"] == []
    for kind, (mode, command_m, controlled) in probe["result"].items():
        assert mode == "ACTIVE" and controlled, kind  # a real control cycle, not INIT
        assert isinstance(command_m, float) and math.isfinite(command_m), kind

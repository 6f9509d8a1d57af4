"""The compiled build of the per-cycle modules (setup.py with SEAT_COMPILE=1) gives the
interpreted build's commands bit for bit (docs/TIMING.md, "The compiled core").

The test builds `firmware_py.COMPILED_MODULES` with the project's own setup.py
(`SEAT_COMPILE=1 python setup.py build_ext --inplace`, about a minute here) in a scratch copy of
the package, then runs this file as a script under each build. The script drives the real
`Cycle` on the real `EcuLink` with frames the real `PlantLink` encoded: INIT, the ramp-in,
ACTIVE, a CRC-damaged frame, a 20-period sensor gap (SAFE) and the recovery; then the
credible truck's in-process closed loop (`run_closed_loop`, 2 s of class C at 60 km/h, which
also runs the plant's own interpreted code). Every command, mode, fault and diagnostic is
printed by repr (a float's repr is its exact value), so the two outputs must be equal as text.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CYCLES = 6000
GAP = range(4000, 4020)  # plant steps whose frames never arrive: stale -> SAFE -> recovery
DAMAGED = 3000  # this step's SEAT_SENSORS_B arrives with a wrong CRC


def _trace(closed_loop: bool = True) -> list[str]:
    """The trace of the module docstring, one line per cycle (`closed_loop`: with the closed
    loop's lines; scripts/aarch64-check leaves them out, as the plant needs numba)."""
    from firmware_py import core_build
    from firmware_py.core.controllers import ControllerKind
    from plant_emulator.memory_bus import MemoryCycle

    lines = [f"build {core_build()}"]
    rig = MemoryCycle(CYCLES, gap=GAP, damaged=(DAMAGED,), keep_sent=True)
    for k in range(CYCLES):
        out = rig.step()
        d = out.diagnostics
        lines.append(f"{k} {out.spool_command_m!r} {out.mode.name} {out.fault.name} "
                     f"{out.echo_step} {tuple(d) if d is not None else None!r}")
    sent = rig.transport.sent
    assert sent is not None
    lines.append(f"frames {[data.hex() for data in sent[-30:]]}")
    lines.append(f"counters {sorted(rig.link.counters.items())} {rig.app.counters.as_dict()}")
    if not closed_loop:
        return lines
    from plant_emulator.closed_loop import run_closed_loop
    from plant_emulator.scenario import Scenario

    result = run_closed_loop(Scenario(duration_s=2.0), ControllerKind.SMC_QFT)
    lines.append(f"closed loop {sorted(result.metrics.items())!r}")
    lines.append(f"closed loop phi {[repr(float(x)) for x in result.phi[::50]]}")
    return lines


def _run(build_root: Path, tmp: Path) -> list[str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(build_root), str(ROOT)])}
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve())], cwd=tmp, env=env,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout.splitlines()


@pytest.mark.slow
def test_the_compiled_core_gives_the_interpreted_commands_bit_for_bit(tmp_path: Path) -> None:
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler (cc/gcc) to build the compiled core with")
    if not (Path(sysconfig.get_paths()["include"]) / "Python.h").exists():
        pytest.skip("no Python.h for this interpreter (Debian: python3-dev)")
    pytest.importorskip("mypyc", reason="mypy (the test extra) builds the compiled core")
    build = tmp_path / "compiled"
    build.mkdir()
    # the package as installed would have it: the DBC's symlink resolved into a file
    shutil.copytree(ROOT / "firmware_py", build / "firmware_py", symlinks=False,
                    ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    for name in ("setup.py", "pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, build / name)
    proc = subprocess.run([sys.executable, "setup.py", "-q", "build_ext", "--inplace"],
                          cwd=build, env={**os.environ, "SEAT_COMPILE": "1"},
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    built = sorted(p.relative_to(build).as_posix() for p in build.glob("firmware_py/**/*.so"))
    assert len(built) == 12, built

    compiled = _run(build, tmp_path)
    interpreted = _run(ROOT, tmp_path)
    assert compiled[0] == "build mypyc" and interpreted[0] == "build python"
    assert len(compiled) == len(interpreted) == CYCLES + 5
    modes = {line.split()[2] for line in interpreted[1:CYCLES + 1]}
    assert {"INIT", "ACTIVE", "SAFE"} <= modes, modes  # the trace went through every state
    differ = [(a, b) for a, b in zip(compiled[1:], interpreted[1:], strict=True) if a != b]
    assert not differ, f"{len(differ)} lines differ; first: {differ[0]}"


if __name__ == "__main__":
    print("\n".join(_trace(closed_loop="--no-closed-loop" not in sys.argv)))

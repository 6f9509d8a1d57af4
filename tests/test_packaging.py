"""The wheel carries what an operator installs: the units and their companions, the shipped
config, the docs and the LICENSE; and seat-install run from an installed wheel (not from this
checkout) finds them and puts them in place.

Builds the wheel from a copy of the source (so that no build/ directory of the checkout leaks
stale files into it), offline, with this environment's setuptools (`--no-build-isolation`):
a few seconds, and the only check of what a wheel ships."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARE = "active_truck_seat-0.1.0.data/data/share"
DOCS = [p.relative_to(ROOT).as_posix() for p in sorted((ROOT / "docs").rglob("*"))
        if p.is_file()]
UNIT_FILES = sorted(p.name for p in (ROOT / "systemd").iterdir() if p.is_file())


def _setuptools_version() -> tuple[int, ...]:
    try:
        import setuptools
    except ImportError:
        return (0,)
    return tuple(int(x) for x in setuptools.__version__.split(".")[:2] if x.isdigit())


pytestmark = pytest.mark.skipif(_setuptools_version() < (77,),
                                reason="needs setuptools>=77 (pip install -e '.[test]')")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "dist", "out", "*.egg-info", "__pycache__", ".*_cache",
        ".hypothesis", ".vm"))
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-build-isolation",
                           "--no-deps", "--no-index", "-q", str(src), "-w", str(tmp / "dist")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (built,) = (tmp / "dist").glob("active_truck_seat-*.whl")
    return built


def test_wheel_ships_units_config_docs_and_license(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {f"{SHARE}/active-truck-seat/systemd/{n}" for n in UNIT_FILES}
    expected |= {f"{SHARE}/doc/active-truck-seat/{n}" for n in ["README.md", "LICENSE", *DOCS]}
    expected |= {"firmware_py/data/seat-controller.toml", "firmware_py/data/seat.dbc",
                 "firmware_py/deploy.py", "active_truck_seat-0.1.0.dist-info/licenses/LICENSE"}
    assert expected <= names, sorted(expected - names)
    assert "docs/DEPLOYMENT.md" in DOCS and "seat-controller.service" in UNIT_FILES
    meta = zipfile.ZipFile(wheel).read("active_truck_seat-0.1.0.dist-info/METADATA").decode()
    assert "License-Expression: MIT" in meta and "License-File: LICENSE" in meta
    entry_points = zipfile.ZipFile(wheel).read(
        "active_truck_seat-0.1.0.dist-info/entry_points.txt").decode()
    assert "seat-install = firmware_py.deploy:main" in entry_points
    license_text = zipfile.ZipFile(wheel).read(
        "active_truck_seat-0.1.0.dist-info/licenses/LICENSE").decode()
    assert "Copyright (c) 2026 The active-truck-seat developers" in license_text


def _installed_here(cwd: Path) -> bool:
    """This environment has the package installed (looked up away from the checkout, whose
    egg-info would answer for it)."""
    code = "import importlib.metadata as m; m.distribution('active-truck-seat')"
    return subprocess.run([sys.executable, "-c", code], capture_output=True,
                          cwd=cwd).returncode == 0


def test_seat_install_from_the_installed_wheel(wheel: Path, tmp_path: Path) -> None:
    prefix = tmp_path / "prefix"
    was_installed = _installed_here(tmp_path)
    # --ignore-installed: with --prefix alone, pip uninstalls this environment's own copy first
    proc = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                           "--ignore-installed", "--no-index", "--prefix", str(prefix),
                           str(wheel)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert _installed_here(tmp_path) == was_installed  # this environment's own copy is untouched
    site = Path(sysconfig.get_path("purelib", vars={"base": str(prefix),
                                                    "platbase": str(prefix)}))
    root = tmp_path / "root"
    stub = root / "usr/local/bin"
    stub.mkdir(parents=True)
    for name in ("seat-controller", "seat-log"):
        (stub / name).write_text("#!/bin/sh\n")
        (stub / name).chmod(0o755)
    env = {**os.environ, "PYTHONPATH": str(site)}
    where = subprocess.run([sys.executable, "-c", "import firmware_py.deploy as d; "
                            "print(d.__file__)"], capture_output=True, text=True, env=env,
                           cwd=tmp_path, check=True).stdout.strip()
    assert Path(where).is_relative_to(prefix), where  # the wheel's copy, not this checkout
    proc = subprocess.run([sys.executable, "-m", "firmware_py.deploy", "--root", str(root),
                           "--bindir", "/usr/local/bin"], capture_output=True, text=True,
                          env=env, cwd=tmp_path, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert f"from the installation {prefix / 'share'}" in proc.stderr
    doc = root / "usr/local/share/doc/active-truck-seat"
    assert (doc / "LICENSE").read_bytes() == (ROOT / "LICENSE").read_bytes()
    assert (doc / "docs/DEPLOYMENT.md").is_file()
    unit = (root / "usr/local/lib/systemd/system/seat-controller.service").read_text()
    assert "ExecStart=/usr/local/bin/seat-controller " in unit

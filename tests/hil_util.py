"""HIL plans for the tests: the steps and the runner are plant_emulator.harness's (the one
harness seat-hil and seat-bench use too); this module only adapts its names for the tests."""

from __future__ import annotations

from pathlib import Path

from plant_emulator.harness import (  # noqa: F401 - re-exported for the tests
    NETNS_BUS,
    Kill,
    Monitor,
    PlanResult,
    Sleep,
    Start,
    Step,
    Stop,
    Wait,
    WaitLine,
    netns_unavailable_reason,
    run_plan,
)

BUS = NETNS_BUS


def hil_skip_reason() -> str | None:
    """None when a plan can run in a private network namespace here, else why not."""
    return netns_unavailable_reason()


def run_hil(out_dir: Path, plan: list[Step], timeout_s: float = 300.0,
            bus: str = BUS) -> PlanResult:
    """`plan` in a fresh network namespace; outputs in `out_dir`; fails on a failed plan."""
    return run_plan(out_dir, plan, bus=bus, netns=True, timeout_s=timeout_s).check()


def paper_controller(out_dir: Path) -> list[str]:
    """seat-controller's arguments for the paper's truck's configuration (PAPER_CONTROLLER):
    its default is the credible truck's (the shipped file), so a test whose plant runs
    `--vehicle paper` gives the controller this, and the two halves are one vehicle."""
    from firmware_py.runtime.command import to_toml
    from firmware_py.runtime.config import PAPER_CONTROLLER, controller_tables

    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "paper-controller.toml"
    path.write_text(to_toml(controller_tables(PAPER_CONTROLLER)))
    return ["--config", str(path)]

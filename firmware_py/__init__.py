"""Active driver-seat controller firmware: SMC with a time-varying boundary layer ("QFT").

The package is in rooms (docs/ARCHITECTURE.md; tests/test_architecture.py holds the rules):

* `core`: the law, estimator, force loop, controllers, safety monitor, signals and the error
  family. Pure: no clock, no I/O, no cantools, no python-can; imports only itself.
* `link`: the wire: the DBC codec (cantools), E2E, the receive checks, the transports, and
  `link.canlink`, the only module that imports `can`. Imports the core, never the runtime.
* `app`: one control cycle, the joint between what the link takes off the bus and the core.
* `runtime`: the `seat-controller` process: the 1 kHz loop, config, sd_notify, and `timing`,
  the one home of the period.
* `fieldlog`: `seat-log`, the recorder process and the offline summarizer of its logs.
* `deploy`: `seat-install`.
"""

import sys

__version__ = "0.1.0"

#: The modules a control cycle runs through (runtime.loop.Cycle.run and what it calls, the
#: plant's send path too), which setup.py compiles with mypyc when SEAT_COMPILE=1 (docs/TIMING.md,
#: "The compiled core"). This file is setup.py's source for the list: it imports only sys.
COMPILED_MODULES = (
    "firmware_py.core.signals",
    "firmware_py.core.smc",
    "firmware_py.core.estimator",
    "firmware_py.core.force_loop",
    "firmware_py.core.controllers",
    "firmware_py.core.safety",
    "firmware_py.app",
    "firmware_py.link.e2e",
    "firmware_py.link.receiver",
    "firmware_py.link.transport",
    "firmware_py.link.node",
    "firmware_py.runtime.loop",
)


def core_build() -> str:
    """Which build of COMPILED_MODULES this process runs: "mypyc" (every one an extension
    module), "python" (every one interpreted), or "mixed" (a broken install: some of each).
    Imports them, so call it once the process is set up, not at import time."""
    import importlib

    kinds = set()
    for name in COMPILED_MODULES:
        module = sys.modules.get(name) or importlib.import_module(name)
        kinds.add(str(getattr(module, "__file__", "") or "").endswith((".so", ".pyd")))
    return "mixed" if len(kinds) > 1 else "mypyc" if kinds == {True} else "python"

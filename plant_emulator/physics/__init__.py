"""The plant's physics, one module per component (truck, seat, hydraulics, road, sensors) and
their composition (`model`): `f(t, x, u, params) -> dx/dt` plus output functions, with the
integrator apart. Imports the firmware's core signals and errors only, never its runtime
(tests/test_architecture.py).
"""

import importlib.util as _importlib_util
import sys as _sys
from pathlib import Path as _Path

if _importlib_util.find_spec("numba") is None:
    # Every command that runs the plant (seat-sim, seat-plant, seat-hil, seat-bench) imports
    # this package before its argument parser exists: after a plain `pip install .` it ends
    # here in one line naming the extra, with the usage status, not a ModuleNotFoundError
    # traceback: the commands' own `prog: message` line (runtime.command.setup_logging), worded
    # as the study and MF4 extras' hints are. The firmware (seat-controller, seat-log,
    # seat-install) never imports it.
    _sys.stderr.write(f"{_Path(_sys.argv[0]).name}: the plant model needs numba: "
                      "pip install 'active-truck-seat[bench]'\n")
    raise SystemExit(2)

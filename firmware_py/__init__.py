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

__version__ = "0.1.0"

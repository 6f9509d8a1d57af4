"""Plant emulator: the seat's world and the processes that run it (docs/ARCHITECTURE.md).

`physics/` holds the plant itself (truck, cab, chassis, driver, seat, hydraulics, road, sensors
and their composition) and imports of the firmware only its core; the modules here are the
shells around it: scenarios, the in-process closed loop (`seat-sim run`), the paper's case, fault
injection, the plant process (`seat-plant`), the one HIL harness, `seat-hil` and `seat-bench`;
`study/` runs sets of scenarios on Dask and tunes with Optuna.
"""

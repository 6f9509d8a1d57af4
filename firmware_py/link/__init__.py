"""The wire: the DBC codec (cantools is the source of the layout), E2E protection, and the bus
adapter (`canlink`, the only module of the project that imports `can`). Imports the core's
signals and errors; never the runtime (tests/test_architecture.py).
"""

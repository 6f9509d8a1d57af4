"""The plant's physics, one module per component (truck, seat, hydraulics, road, sensors) and
their composition (`model`): `f(t, x, u, params) -> dx/dt` plus output functions, with the
integrator apart. Imports the firmware's core signals and errors only, never its runtime
(tests/test_architecture.py).
"""

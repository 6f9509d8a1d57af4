"""The pure control core: the law (eq. 8-24), the estimator, the force loop (eq. 2-3 inverted),
the controllers, the safety monitor, the measurements, modes and fault codes.

No clock, no I/O, no cantools, no python-can, no numpy in the cycle: each object is a step that
takes its inputs and its period and hands back a command and its diagnostics. The same objects
run in the offline simulation, the 1 kHz loop and the HIL. Imports nothing outside this room
(tests/test_architecture.py).
"""

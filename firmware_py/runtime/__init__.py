"""The controller process: the 1 kHz loop, its configuration, sd_notify, and the one home of
timing (`timing`: the period, the rate keeper, the real-time setup).
"""

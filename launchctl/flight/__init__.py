"""The flight layer: the simulator (:func:`launchctl.flight.sim.simulate`), guidance, sensors,
estimation, the flight computer, the gain schedules and the run metrics.
"""

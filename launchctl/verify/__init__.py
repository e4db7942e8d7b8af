"""The verification workflows: nominal verification flights, dispersed Monte Carlo and
frequency-domain robustness campaigns. They fly and return results; writers are
called by the caller.
"""

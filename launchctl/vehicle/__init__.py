"""The vehicle layer: the vehicle file (TOML -> frozen SI dataclasses) and its rules, the
dispersions drawn on it, and the structural models (slosh, bending) built from it.
"""

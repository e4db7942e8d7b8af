"""Vehicle file: TOML loaded once into frozen dataclasses with SI fields.

The built-in vehicle is ``launchctl/data/angara12.toml`` (paper Table 1). A user file
has the same sections and keys; every key is required, unknown keys are rejected, and
each value is checked against the rule in its field's metadata. Variants for sweeps are
made with :func:`dataclasses.replace`, never by mutation.

A file may instead name a base (``base = "builtin:angara12"`` or a path, relative to the
file that names it) and hold only the keys it changes; ``--set SECTION.KEY=VALUE`` on the
command line (:func:`parse_set`) does the same. Tables merge key by key (:func:`merge_tables`),
bases chain, and the merged result is validated exactly like a full file, so its
:meth:`Vehicle.config_hash` is that of the vehicle it describes.

Rules (``metadata["rule"]``):

``pos``
    finite and > 0
``nonneg``
    finite and >= 0
``frac``
    finite, 0 <= value < 1
``any``
    finite
``bool``
    ``true`` or ``false``
``count``
    a whole number >= 1
``pos_list``, ``increasing_list``
    a list of at least two finite numbers, all > 0 / strictly increasing from >= 0

The sections ``[slosh]`` and ``[flex]`` (issue 17) are optional: a file without them has
them switched off (:data:`OPTIONAL_SECTIONS`), and while a section is switched off it is
left out of :meth:`Vehicle.config_hash` (it changes no result).
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import json
import math
import os
import re
import tomllib
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from launchctl.errors import ConfigError

DATA_DIR = Path(__file__).resolve().parents[1] / "data"
DEFAULT_VEHICLE = DATA_DIR / "angara12.toml"


def _f(unit: str, rule: str, doc: str) -> Any:
    return field(metadata={"unit": unit, "rule": rule, "doc": doc})


@dataclass(frozen=True)
class MassConfig:
    """Mass data of paper Table 1 (Eqs. 21-28). Stations are measured from the base."""

    structure_mass_kg: float = _f("kg", "pos", "m_s, all mass that is not propellant")
    oxidizer_mass_kg: float = _f("kg", "pos", "initial oxidizer mass m_o,ini")
    fuel_mass_kg: float = _f("kg", "pos", "initial fuel mass m_f,ini")
    propellant_flow_kgps: float = _f("kg/s", "pos", "total propellant flow mdot_p")
    mixture_ratio: float = _f("-", "pos", "oxidizer-to-fuel mass ratio alpha_f")
    structure_cg_m: float = _f("m", "pos", "CG station of the structure z_CG_s")
    fuel_cg_initial_m: float = _f("m", "pos", "fuel CG station, full tank")
    fuel_cg_final_m: float = _f("m", "pos", "fuel CG station, empty tank")
    oxidizer_cg_initial_m: float = _f("m", "pos", "oxidizer CG station, full tank")
    oxidizer_cg_final_m: float = _f("m", "pos", "oxidizer CG station, empty tank")


@dataclass(frozen=True)
class GeometryConfig:
    """Reference geometry (paper Table 1)."""

    reference_area_m2: float = _f("m^2", "pos", "aerodynamic reference area S_ref")
    length_m: float = _f("m", "pos", "vehicle length L_ref")
    diameter_m: float = _f("m", "pos", "diameter D_ref (Eq. 25)")
    nozzle_separation_m: float = _f("m", "pos", "distance d_T between the two nozzles")


@dataclass(frozen=True)
class EngineConfig:
    """Thrust law of paper Eq. 18 (both nozzles together)."""

    thrust_sl_N: float = _f("N", "pos", "total sea-level thrust T_SL")
    thrust_vac_N: float = _f("N", "pos", "total vacuum thrust T_vac")


@dataclass(frozen=True)
class NozzleConfig:
    """Nozzle servos (paper Eqs. 30-32, model-notes rate-limited servo)."""

    max_deflection_rad: float = _f("rad", "pos", "deflection limit of each nozzle angle")
    max_rate_rad_s: float = _f("rad/s", "pos", "rate limit lambda")
    servo_bandwidth_rad_s: float = _f("rad/s", "pos", "servo bandwidth w_a")


@dataclass(frozen=True, eq=False)
class AeroTable:
    """Aerodynamic tables versus Mach (see ``data/AERO_PROVENANCE.md``)."""

    mach: np.ndarray
    cl_alpha_per_rad: np.ndarray
    cd0: np.ndarray
    cop_station_m: np.ndarray
    cop_shape_b: np.ndarray
    source: str = ""

    def as_dict(self) -> dict[str, list[float]]:
        """The table as plain lists, under the column names of the aero table file.

        Returns
        -------
        dict of str to list of float
            ``mach``, ``CL_alpha_per_rad`` (1/rad), ``CD0``, ``cop_station_m`` (m) and
            ``cop_shape_b``, one value per Mach row.
        """
        return {
            "mach": self.mach.tolist(),
            "CL_alpha_per_rad": self.cl_alpha_per_rad.tolist(),
            "CD0": self.cd0.tolist(),
            "cop_station_m": self.cop_station_m.tolist(),
            "cop_shape_b": self.cop_shape_b.tolist(),
        }


@dataclass(frozen=True)
class AeroConfig:
    """Aerodynamic model of paper Eqs. 10-14."""

    table: AeroTable = field(metadata={"unit": "-", "rule": "table", "doc": "CSV of Mach tables, path relative to the vehicle file"})
    drag_alpha_k1: float = _f("-", "nonneg", "k1 of Eq. 11b")
    drag_alpha_k2: float = _f("-", "pos", "k2 of Eq. 11b")


@dataclass(frozen=True)
class DisturbanceConfig:
    """One-sigma disturbance magnitudes (paper Eqs. 12, 13, 20, 32; model-notes defaults)."""

    sample_rate_hz: float = _f("Hz", "pos", "rate at which noise is drawn and then held")
    mach_spread: float = _f("-", "pos", "delta of Eq. 12")
    lift_fraction: float = _f("-", "frac", "sigma of C_L at Ma = 1 as a fraction of nominal C_L")
    drag_fraction: float = _f("-", "frac", "sigma of C_D at Ma = 1 as a fraction of nominal C_D")
    cop_fraction: float = _f("-", "frac", "sigma of the CoP arm at Ma = 1 as a fraction of the arm")
    thrust_fraction: float = _f("-", "frac", "sigma of each nozzle's thrust, fraction of nominal")
    nozzle_vibration_rad: float = _f("rad", "nonneg", "sigma of each nozzle angle's vibration")
    buffet_cn: float = _f("-", "nonneg", "sigma of the transonic buffet normal-force coefficient at Ma = 1, per transverse axis")
    aero_correlation_time_s: float = _f("s", "nonneg", "correlation time of the aerodynamic fluctuations (first-order Gauss-Markov; 0: white, held)")


@dataclass(frozen=True)
class SensorConfig:
    """Rate gyros and the attitude measurement (inertial-navigation-like).

    Defaults: a tactical-grade fibre-optic-gyro IMU of the class flown on small and
    medium launchers (angle random walk 0.05 deg/sqrt(h), turn-on bias 1 deg/h, bias
    instability as a random walk of 0.05 deg/h/sqrt(h)), the attitude output of the
    navigation solution with 0.02 deg white noise and a 0.01 deg mounting misalignment.
    """

    gyro_arw_deg_per_rt_h: float = _f("deg/sqrt(h)", "nonneg", "gyro angle random walk (white rate noise)")
    gyro_bias_deg_per_h: float = _f("deg/h", "nonneg", "1-sigma constant (turn-on) gyro bias, drawn per run and axis")
    gyro_bias_rw_deg_per_h_per_rt_h: float = _f("deg/h/sqrt(h)", "nonneg", "gyro bias random walk")
    gyro_rate_hz: float = _f("Hz", "pos", "gyro sample rate (the flight computer runs at it)")
    gyro_latency_s: float = _f("s", "nonneg", "gyro latency (a whole number of simulation steps)")
    attitude_noise_deg: float = _f("deg", "nonneg", "1-sigma white noise of the attitude measurement, per axis")
    attitude_misalignment_deg: float = _f("deg", "nonneg", "1-sigma constant misalignment, drawn per run and axis")
    attitude_rate_hz: float = _f("Hz", "pos", "attitude measurement rate")
    attitude_latency_s: float = _f("s", "nonneg", "attitude measurement latency (whole steps)")
    initial_attitude_error_deg: float = _f("deg", "nonneg", "1-sigma alignment error of the estimator at liftoff, per axis")


@dataclass(frozen=True)
class WindConfig:
    """Winds (our extension; the paper has none): see ``launchctl.core.model.wind_model_E``.

    All zero in the built-in vehicle; the Monte Carlo dispersions draw them.
    """

    peak_speed_mps: float = _f("m/s", "nonneg", "steady wind at the jet-stream peak")
    azimuth_rad: float = _f("rad", "any", "direction the wind blows toward (0: +Y downrange, pi/2: +X)")
    peak_altitude_m: float = _f("m", "pos", "altitude of the steady profile's peak")
    shear_base_altitude_m: float = _f("m", "nonneg", "bottom of the linear shear layer")
    shear_depth_m: float = _f("m", "pos", "depth of the shear layer")
    shear_delta_mps: float = _f("m/s", "any", "wind-speed change across the shear layer")
    gust_start_altitude_m: float = _f("m", "nonneg", "bottom of the 1-cos gust layer")
    gust_length_m: float = _f("m", "pos", "gust half-length d_m (the layer is 2 d_m thick)")
    gust_amplitude_mps: float = _f("m/s", "any", "gust amplitude V_m")
    turbulence_sigma_mps: float = _f("m/s", "nonneg", "Dryden turbulence intensity (0: off)")
    turbulence_length_m: float = _f("m", "pos", "Dryden scale length (MIL-F-8785C: 1750 ft above 2000 ft)")
    turbulence_top_altitude_m: float = _f("m", "pos", "turbulence fades out linearly from this altitude to twice it")


@dataclass(frozen=True)
class AdjustConfig:
    """Model adjustments, nominal 1.0 / 0.0: what the dispersions act on."""

    inertia_scale: float = _f("-", "pos", "factor on J_s and J_zz")
    cl_alpha_scale: float = _f("-", "nonneg", "factor on C_L_alpha(Ma) (0: no lift)")
    cd0_scale: float = _f("-", "nonneg", "factor on C_D0(Ma) (0: no zero-alpha drag)")
    cop_shift_m: float = _f("m", "any", "shift of the CoP station toward the nose")
    nozzle_misalignment_xi_rad: float = _f("rad", "any", "constant offset of xi")
    nozzle_misalignment_zeta_L_rad: float = _f("rad", "any", "constant offset of zeta_L")
    nozzle_misalignment_zeta_R_rad: float = _f("rad", "any", "constant offset of zeta_R")


@dataclass(frozen=True)
class EnvironmentConfig:
    """Gravity of paper Eq. 29 (the atmosphere is US 1976, fixed)."""

    g_sl_mps2: float = _f("m/s^2", "pos", "sea-level gravity g_SL")
    earth_radius_m: float = _f("m", "pos", "Earth radius R_e")


@dataclass(frozen=True)
class SimulationConfig:
    """Simulator defaults."""

    step_s: float = _f("s", "pos", "fixed RK4 integration step")
    output_rate_hz: float = _f("Hz", "pos", "rate of the recorded time histories")
    controller_rate_hz: float = _f("Hz", "pos", "flight-computer rate")
    t_max_s: float = _f("s", "pos", "hard stop of any run")
    max_body_rate_rad_s: float = _f("rad/s", "pos", "body-rate magnitude above which the run stops as tumbling")


@dataclass(frozen=True)
class SloshConfig:
    """Propellant slosh: one pendulum analog per tank and lateral plane (issue 17).

    The liquid of each tank is the column of the mass table (paper Eq. 26: a rod of length
    ``2 (z_cg - z_cg_final)`` standing on ``z_cg_final``) in a circular cylinder of
    ``tank_radius_m``; its first antisymmetric mode is a pendulum
    (:func:`launchctl.core.slosh.cylinder_slosh`, ``docs/slosh.md``).
    """

    enabled: bool = _f("-", "bool", "slosh analogs in the plant (lvctl simulate --slosh switches them on)")
    tank_radius_m: float = _f("m", "pos", "inner radius of both propellant tanks")
    damping_ratio: float = _f("-", "nonneg", "damping ratio of each slosh mode (baffles; Abramson NASA SP-106 ch. 4)")


@dataclass(frozen=True)
class FlexConfig:
    """Lateral bending: the first modes of a free-free Euler-Bernoulli beam (issue 17).

    The mass along the vehicle is the structure (a rod whose mass per length varies
    linearly so that its CG is ``mass.structure_cg_m``) plus the two liquid columns of the
    mass table; the stiffness ``EI(station)`` is the table below, linear between its rows
    (:mod:`launchctl.vehicle.structure`).
    """

    enabled: bool = _f("-", "bool", "bending modes in the plant (lvctl simulate --flex switches them on)")
    n_modes: int = _f("-", "count", "bending modes per lateral plane (1 to 3)")
    damping_ratio: float = _f("-", "nonneg", "modal damping ratio of each bending mode")
    imu_station_m: float = _f("m", "nonneg", "station of the gyros and the attitude sensor (they see the mode slope there)")
    stiffness_station_m: tuple = _f("m", "increasing_list", "stations of the bending-stiffness table, 0 to geometry.length_m")
    stiffness_EI_Nm2: tuple = _f("N m^2", "pos_list", "bending stiffness EI at those stations (linear between them)")
    n_elements: int = _f("-", "count", "beam finite elements along the vehicle")
    table_dt_s: float = _f("s", "pos", "time spacing of the mode table along the flight (interpolated linearly)")
    step_s: float = _f("s", "pos", "integration step when the bending modes are on (the step study: docs/flex.md)")


#: The optional sections and their values when a file leaves them out (switched off).
OPTIONAL_SECTIONS: dict[str, dict[str, Any]] = {
    "slosh": {"enabled": False, "tank_radius_m": 1.45, "damping_ratio": 0.02},
    "flex": {"enabled": False, "n_modes": 3, "damping_ratio": 0.005, "imu_station_m": 36.0,
             "stiffness_station_m": [0.0, 41.0], "stiffness_EI_Nm2": [5.0e9, 5.0e9], "n_elements": 40,
             "table_dt_s": 2.0, "step_s": 0.0025},
}


@dataclass(frozen=True)
class Vehicle:
    """A whole vehicle file. All fields SI; see ``docs/vehicle-file.md``."""

    name: str
    mass: MassConfig
    geometry: GeometryConfig
    engine: EngineConfig
    nozzle: NozzleConfig
    aero: AeroConfig
    disturbances: DisturbanceConfig
    sensors: SensorConfig
    wind: WindConfig
    adjust: AdjustConfig
    environment: EnvironmentConfig
    simulation: SimulationConfig
    slosh: SloshConfig = field(default_factory=lambda: _default_section("slosh"))
    flex: FlexConfig = field(default_factory=lambda: _default_section("flex"))
    dispersions: tuple = ()
    source: str = ""

    @property
    def burn_time_s(self) -> float:
        """Time at which the propellant is over, s (paper Eq. 21)."""
        m = self.mass
        return (m.oxidizer_mass_kg + m.fuel_mass_kg) / m.propellant_flow_kgps

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (the aero table inlined), the basis of :meth:`config_hash`.

        Returns
        -------
        dict
            ``vehicle`` (``{"name": ...}``), one table per section (fields to values; an
            optional section switched off is left out) and ``dispersions`` (name to
            :meth:`Dispersion.to_dict <launchctl.vehicle.dispersions.Dispersion.to_dict>`).
        """
        out: dict[str, Any] = {"vehicle": {"name": self.name}}
        for sec in _SECTIONS:
            obj = getattr(self, sec)
            if sec in OPTIONAL_SECTIONS and not obj.enabled:
                continue  # switched off: it changes no result (and old files keep their hash)
            d: dict[str, Any] = {}
            for f in fields(obj):
                v = getattr(obj, f.name)
                d[f.name] = v.as_dict() if isinstance(v, AeroTable) else v
            out[sec] = d
        out["dispersions"] = {d.name: d.to_dict() for d in self.dispersions}
        return out

    def config_hash(self) -> str:
        """SHA-256 of the canonical JSON of :meth:`to_dict` (first 16 hex digits), taken under
        the key names of the first file format (:func:`_hash_form`): renaming a key does not
        orphan the designs, paths and stores made before it.

        Returns
        -------
        str
            16 lowercase hex digits.
        """
        blob = json.dumps(_hash_form(self.to_dict()), sort_keys=True, separators=(",", ":")).encode()
        return hashlib.sha256(blob).hexdigest()[:16]

    def design_hash(self) -> str:
        """SHA-256 (16 hex digits) of what a design, a targeted program and a linear path depend
        on: :meth:`to_dict` without :data:`OFF_DESIGN_SECTIONS` (the name, the environment a
        flight meets and the dispersion table). Files record it beside :meth:`config_hash`, so
        gains flown in a windy or dispersed variant of their vehicle are not refused
        (:mod:`launchctl.apps.workspace`).

        Returns
        -------
        str
            16 lowercase hex digits.
        """
        d = {k: v for k, v in self.to_dict().items() if k not in OFF_DESIGN_SECTIONS}
        for sec, keys in OFF_DESIGN_KEYS.items():
            d[sec] = {k: v for k, v in d[sec].items() if k not in keys}
        d = _hash_form(d)
        blob = json.dumps(d, sort_keys=True, separators=(",", ":")).encode()
        return hashlib.sha256(blob).hexdigest()[:16]

    def hashes(self) -> dict[str, str]:
        """``{"config_hash": ..., "design_hash": ...}``: what every output file records of the
        vehicle it was made for.

        Returns
        -------
        dict of str to str
            :meth:`config_hash` and :meth:`design_hash`.
        """
        return {"config_hash": self.config_hash(), "design_hash": self.design_hash()}


#: Keys renamed since the first file format, ``(section, old): new`` (the one rad/s spelling,
#: ``_rad_s``). A file, a ``--set`` item or an embedded vehicle may still use the old name:
#: it is read as the new one (files and ``--set`` with a ``FutureWarning`` naming both), and
#: the hashes are taken under the old names, so every file made before the rename keeps its
#: configuration and design hash.
RENAMED_KEYS: dict[tuple[str, str], str] = {
    ("nozzle", "max_rate_radps"): "max_rate_rad_s",
    ("nozzle", "servo_bandwidth_radps"): "servo_bandwidth_rad_s",
    ("simulation", "max_body_rate_radps"): "max_body_rate_rad_s",
}


def _hash_form(d: dict[str, Any]) -> dict[str, Any]:
    """``d`` (a :meth:`Vehicle.to_dict` or part of it) with the renamed keys under their old
    names (:data:`RENAMED_KEYS`), the form the hashes are taken of."""
    out = dict(d)
    for (sec, old), new in RENAMED_KEYS.items():
        if isinstance(out.get(sec), dict) and new in out[sec]:
            out[sec] = {(old if k == new else k): v for k, v in out[sec].items()}
    return out


def migrate_keys(raw: dict[str, Any], where: str | None) -> dict[str, Any]:
    """Rename the old keys of :data:`RENAMED_KEYS` in parsed vehicle data, in place.

    Parameters
    ----------
    raw : dict
        Parsed TOML of one vehicle file (or an embedded vehicle).
    where : str or None
        The file, named in the ``FutureWarning`` each old key gets; None renames silently
        (a vehicle embedded by launchctl itself, e.g. in an older campaign store).

    Returns
    -------
    dict
        ``raw``, with each old key under its new name.

    Raises
    ------
    ConfigError
        When a section holds a key under both its old and its new name.
    """
    for (sec, old), new in RENAMED_KEYS.items():
        table = raw.get(sec)
        if not isinstance(table, dict) or old not in table:
            continue
        if new in table:
            raise ConfigError(f"{sec}.{old} and {sec}.{new} are both given{'' if where is None else f' in {where}'}: "
                              f"{old} is the old name of {new}; keep {new} only")
        table[new] = table.pop(old)
        if where is not None:
            warnings.warn(f"{where}: {sec}.{old} is now called {sec}.{new}; it was read as {new} "
                          f"(rename it in the file)", FutureWarning, stacklevel=2)
    return raw


#: Vehicle sections a nominal design does not depend on: the name, the winds and the
#: disturbances a flight meets (a nominal flight, the targeting and the linearization fly
#: none), the Monte Carlo dispersions, and the slosh and bending models (the attitude design
#: is made on the rigid vehicle, and its gains are flown and checked on the same vehicle with
#: them on: docs/flex.md).
OFF_DESIGN_SECTIONS = ("vehicle", "wind", "disturbances", "dispersions", "slosh", "flex")
#: ... and keys: the sizes of the sensor errors (the flights of a design and a targeting
#: fly the truth; the flown loop models the sensors' rates and latencies, which stay in), and
#: what the simulation records (its output rate, its time limit).
OFF_DESIGN_KEYS = {
    "sensors": ("gyro_arw_deg_per_rt_h", "gyro_bias_deg_per_h", "gyro_bias_rw_deg_per_h_per_rt_h",
                "attitude_noise_deg", "attitude_misalignment_deg", "initial_attitude_error_deg"),
    "simulation": ("output_rate_hz", "t_max_s"),
}


_SECTIONS: dict[str, type] = {
    "mass": MassConfig,
    "geometry": GeometryConfig,
    "engine": EngineConfig,
    "nozzle": NozzleConfig,
    "aero": AeroConfig,
    "disturbances": DisturbanceConfig,
    "sensors": SensorConfig,
    "wind": WindConfig,
    "adjust": AdjustConfig,
    "environment": EnvironmentConfig,
    "simulation": SimulationConfig,
    "slosh": SloshConfig,
    "flex": FlexConfig,
}


def _default_section(name: str) -> Any:
    """The optional section ``name`` with the values of :data:`OPTIONAL_SECTIONS`."""
    return _build_section(name, _SECTIONS[name], dict(OPTIONAL_SECTIONS[name]), Path("."))


#: Physical ranges of the vehicle keys (on top of their rule, checked with it wherever a
#: value is given: the file, ``--set``, :func:`replace` and so a dispersion's draw):
#: ``key: (lower bound or None, upper bound or None, why)``, both bounds inclusive. Each
#: is far outside any real launcher first stage and well inside what the model can
#: integrate: a value beyond one is a typo or a unit mistake (1e300, degrees for radians),
#: not a design. The keys not listed have a cross-field rule instead
#: (:func:`validate_vehicle`: CG stations within the length, rates and latencies against
#: the step, ``nozzle.max_deflection_rad`` < pi/4, ...).
RANGES: dict[str, tuple[float | None, float | None, str]] = {
    "mass.structure_mass_kg": (None, 1e7, "10,000 t, beyond any launcher stage"),
    "mass.oxidizer_mass_kg": (None, 1e7, "10,000 t, beyond any launcher stage"),
    "mass.fuel_mass_kg": (None, 1e7, "10,000 t, beyond any launcher stage"),
    "mass.propellant_flow_kgps": (None, 1e5, "100 t/s, five times the largest stage flown"),
    "mass.mixture_ratio": (None, 20.0, "oxidizer-to-fuel ratios of real propellants are 1 to 8"),
    "geometry.reference_area_m2": (None, 1000.0, "a 35 m diameter"),
    "geometry.length_m": (None, 200.0, "the largest launchers are about 120 m long"),
    "geometry.diameter_m": (None, 30.0, "the largest launchers are about 10 m wide"),
    "engine.thrust_sl_N": (None, 1e9, "1 GN, ten times the largest stage flown"),
    "engine.thrust_vac_N": (None, 1e9, "1 GN, ten times the largest stage flown"),
    "nozzle.max_rate_rad_s": (None, 10.0, "about 570 deg/s; servos slew at 0.3 to 1 rad/s"),
    "nozzle.servo_bandwidth_rad_s": (None, 1000.0, "servos have 10 to 100 rad/s"),
    "aero.drag_alpha_k1": (None, 100.0, "C_D = C_D0 + k1 alpha^k2 with C_D of order 1"),
    "aero.drag_alpha_k2": (None, 10.0, "an exponent of the drag polar, 1 to 3"),
    "disturbances.mach_spread": (None, 10.0, "the width of the transonic peak, in Mach"),
    "disturbances.nozzle_vibration_rad": (None, 0.05, "about 3 deg: a vibration is a fraction of a degree"),
    "disturbances.buffet_cn": (None, 1.0, "a normal-force coefficient"),
    "disturbances.aero_correlation_time_s": (None, 100.0, "aerodynamic fluctuations decorrelate within seconds"),
    "sensors.gyro_arw_deg_per_rt_h": (None, 100.0, "consumer MEMS gyros have about 1 deg/sqrt(h)"),
    "sensors.gyro_bias_deg_per_h": (None, 3600.0, "1 deg/s"),
    "sensors.gyro_bias_rw_deg_per_h_per_rt_h": (None, 1000.0, "consumer MEMS gyros have about 10"),
    "sensors.attitude_noise_deg": (None, 10.0, "a navigation attitude is good to a fraction of a degree"),
    "sensors.attitude_misalignment_deg": (None, 10.0, "a mounting misalignment is a fraction of a degree"),
    "sensors.initial_attitude_error_deg": (None, 30.0, "an alignment error is a fraction of a degree"),
    "wind.peak_speed_mps": (None, 200.0, "jet-stream peaks reach about 110 m/s"),
    "wind.azimuth_rad": (-2 * math.pi, 2 * math.pi, "an angle: one turn either way"),
    "wind.peak_altitude_m": (None, 1e5, "the atmosphere that carries wind ends below 100 km"),
    "wind.shear_base_altitude_m": (None, 1e5, "the atmosphere that carries wind ends below 100 km"),
    "wind.shear_depth_m": (None, 1e5, "the atmosphere that carries wind ends below 100 km"),
    "wind.shear_delta_mps": (-200.0, 200.0, "design shears are tens of m/s"),
    "wind.gust_start_altitude_m": (None, 1e5, "the atmosphere that carries wind ends below 100 km"),
    "wind.gust_length_m": (None, 1e4, "MIL-F-8785C discrete gusts are 100 to 1000 m long"),
    "wind.gust_amplitude_mps": (-100.0, 100.0, "design gusts are 10 to 30 m/s"),
    "wind.turbulence_sigma_mps": (None, 50.0, "severe turbulence is about 7 m/s"),
    "wind.turbulence_length_m": (None, 1e4, "Dryden scale lengths are 100 to 1000 m"),
    "wind.turbulence_top_altitude_m": (None, 1e5, "the atmosphere that carries wind ends below 100 km"),
    "adjust.inertia_scale": (None, 10.0, "a factor on the computed inertia"),
    "adjust.cl_alpha_scale": (None, 10.0, "a factor on the table's C_L_alpha"),
    "adjust.cd0_scale": (None, 10.0, "a factor on the table's C_D0"),
    "adjust.cop_shift_m": (-100.0, 100.0, "a shift of the CoP along a vehicle of at most 200 m"),
    "adjust.nozzle_misalignment_xi_rad": (-0.05, 0.05, "about 3 deg: a misalignment is a fraction of a degree"),
    "adjust.nozzle_misalignment_zeta_L_rad": (-0.05, 0.05, "about 3 deg: a misalignment is a fraction of a degree"),
    "adjust.nozzle_misalignment_zeta_R_rad": (-0.05, 0.05, "about 3 deg: a misalignment is a fraction of a degree"),
    "environment.g_sl_mps2": (None, 100.0, "Jupiter has 25 m/s^2"),
    "environment.earth_radius_m": (1e5, 1e8, "from a small moon to beyond Jupiter"),
    "simulation.max_body_rate_rad_s": (None, 1000.0, "a tumbling limit; the vehicle cannot spin faster"),
    "slosh.damping_ratio": (None, 1.0, "a slosh mode with baffles is damped by a few percent"),
    "flex.n_modes": (1, 3, "the plant carries up to three bending modes per plane"),
    "flex.damping_ratio": (None, 1.0, "structural damping is a fraction of a percent to a few percent"),
    "flex.n_elements": (4, 400, "four elements resolve three modes coarsely; 400 converge far beyond need"),
    "flex.table_dt_s": (0.1, 60.0, "the mass changes over tens of seconds"),
}

#: Ranges of the aerodynamic table's columns (besides Mach strictly increasing from >= 0,
#: C_L_alpha and C_D0 >= 0, the CoP station > 0 and <= the length): ``column: (lo, hi, why)``.
AERO_RANGES: dict[str, tuple[float | None, float | None, str]] = {
    "mach": (None, 100.0, "a first stage flies below Mach 20"),
    "CL_alpha_per_rad": (None, 50.0, "slender bodies have about 2/rad, wings about 6/rad"),
    "CD0": (None, 10.0, "a drag coefficient of order 1"),
    "cop_shape_b": (-2.0, 2.0, "x_cp = cop_station_m (1 + alpha)^b: beyond b = +-2 the CoP leaves a slender "
                               "body at a few degrees of alpha"),
}


def range_text(lo: float | None, hi: float | None) -> str:
    """``<= 1e+07``, ``in [-0.05, 0.05]``, ``>= 100000`` or ``""``: a range as the docs and
    the messages write it.

    Parameters
    ----------
    lo, hi : float or None
        Lower and upper bounds (None: unbounded on that side).

    Returns
    -------
    str
        The range in words, empty when both are None.
    """
    if lo is not None and hi is not None:
        return f"in [{lo:g}, {hi:g}]"
    if hi is not None:
        return f"<= {hi:g}"
    if lo is not None:
        return f">= {lo:g}"
    return ""


def check_number(key: str, value: Any, rule: str,
                 bounds: tuple[float | None, float | None, str] | None = None) -> float:
    """Validate one numeric value against a rule (and a range, ``bounds``: ``(lo, hi, why)``
    as in :data:`RANGES`); return it as float.

    Parameters
    ----------
    key : str
        The value's name in messages (e.g. ``nozzle.max_rate_rad_s``).
    value : Any
        The value; it must be an int or float (not a bool) and finite.
    rule : str
        ``pos`` (> 0), ``nonneg`` (>= 0), ``frac`` (in [0, 1)); any other (e.g. ``any``):
        finite only.
    bounds : tuple, optional
        ``(lo, hi, why)``: the inclusive range (None: unbounded on that side) and the reason
        the message gives.

    Returns
    -------
    float
        ``value`` as a float.

    Raises
    ------
    ConfigError
        Naming ``key`` and the rule broken.
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{key} must be a number, got {type(value).__name__} {str(value)[:40]!r}")
    try:
        v = float(value)
    except OverflowError:
        raise ConfigError(f"{key} must be a finite number, got an integer of {len(str(value))} digits") from None
    if not math.isfinite(v):
        raise ConfigError(f"{key} must be finite, got {value!r}")
    if rule == "pos" and not v > 0:
        raise ConfigError(f"{key} must be > 0, got {value!r}")
    if rule == "nonneg" and not v >= 0:
        raise ConfigError(f"{key} must be >= 0, got {value!r}")
    if rule == "frac" and not 0 <= v < 1:
        raise ConfigError(f"{key} must be >= 0 and < 1, got {value!r}")
    if bounds is not None:
        lo, hi, why = bounds
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise ConfigError(f"{key} must be {range_text(lo, hi)} ({why}), got {value!r}")
    return v


def vehicle_number(key: str, value: Any, rule: str) -> float:
    """:func:`check_number` of a vehicle key ``section.name``: its rule and its range
    (:data:`RANGES`).

    Parameters
    ----------
    key : str
        The key, ``section.name`` (its range looked up in :data:`RANGES`, if any).
    value : Any
        The value.
    rule : str
        The rule of :func:`check_number`.

    Returns
    -------
    float
        ``value`` as a float.
    """
    return check_number(key, value, rule, RANGES.get(key))


#: Longest list value of a vehicle key (a stiffness table of a few dozen rows).
MAX_LIST_LEN = 1000


def vehicle_value(key: str, value: Any, rule: str) -> Any:
    """Validate any vehicle value by its rule: the numbers of :func:`vehicle_number`, and the
    ``bool``, ``count`` and list rules of the module docstring.

    Parameters
    ----------
    key : str
        The key, ``section.name``.
    value : Any
        The value as read from the file.
    rule : str
        ``bool``, ``count`` (a whole number >= 1), ``pos_list`` (2 to :data:`MAX_LIST_LEN`
        numbers > 0), ``increasing_list`` (numbers >= 0, strictly increasing), or a rule
        of :func:`check_number`.

    Returns
    -------
    float, bool, int or tuple of float
        The validated value.

    Raises
    ------
    ConfigError
        Naming ``key`` and the rule broken.
    """
    if rule == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{key} must be true or false, got {str(value)[:40]!r}")
        return value
    if rule == "count":
        v = check_number(key, value, "pos", RANGES.get(key))
        if v != int(v):
            raise ConfigError(f"{key} must be a whole number >= 1, got {value!r}")
        return int(v)
    if rule in ("pos_list", "increasing_list"):
        if not isinstance(value, list | tuple) or not 2 <= len(value) <= MAX_LIST_LEN:
            raise ConfigError(f"{key} must be a list of 2 to {MAX_LIST_LEN} numbers, got {str(value)[:40]!r}")
        out = tuple(check_number(f"{key}[{i}]", v, "pos" if rule == "pos_list" else "nonneg")
                    for i, v in enumerate(value))
        if rule == "increasing_list" and any(b <= a for a, b in zip(out[:-1], out[1:], strict=True)):
            raise ConfigError(f"{key} must be strictly increasing, got {list(out)}")
        return out
    return vehicle_number(key, value, rule)


_AERO_COLUMNS = ["mach", "CL_alpha_per_rad", "CD0", "cop_station_m", "cop_shape_b"]


def load_aero_table(path: Path, key: str = "aero.table") -> AeroTable:
    """Read an aerodynamic CSV (comment lines start with ``#``) and validate it.

    Parameters
    ----------
    path : Path
        The CSV file: header ``mach,CL_alpha_per_rad,CD0,cop_station_m,cop_shape_b``, then
        at least 4 rows with Mach strictly increasing from >= 0.
    key : str, optional
        The vehicle key named in messages (default ``aero.table``).

    Returns
    -------
    AeroTable
        The table (read-only arrays), ``source`` the path.

    Raises
    ------
    ConfigError
        When the file cannot be read or a rule of the table is broken.
    """
    from launchctl.io import read_input_bytes

    raw = read_input_bytes(path, f"{key}: file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{key}: cannot read {str(path)!r} as UTF-8 text ({exc.__class__.__name__})") from None
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ConfigError(f"{key}: {str(path)!r} holds no table")
    try:
        rows = list(csv.reader(io.StringIO("\n".join(lines))))
    except csv.Error as exc:
        raise ConfigError(f"{key}: {str(path)!r} is not a readable CSV table ({exc})") from None
    header = [h.strip() for h in rows[0]]
    if header != _AERO_COLUMNS:
        # the file's own text is never echoed (aero.table = /etc/passwd would print its first line):
        # only where it differs from the expected header
        if len(header) != len(_AERO_COLUMNS):
            differs = f"it has {len(header)} columns, not {len(_AERO_COLUMNS)}"
        else:
            j = next(j for j, (h, c) in enumerate(zip(header, _AERO_COLUMNS, strict=True)) if h != c)
            differs = f"its column {j + 1} is not {_AERO_COLUMNS[j]}"
        raise ConfigError(f"{key}: header must be {','.join(_AERO_COLUMNS)} (the first line of {str(path)!r} that is "
                          f"not a comment; {differs})")
    data = []
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != len(_AERO_COLUMNS):
            raise ConfigError(f"{key}: data row {i - 1} has {len(row)} columns, expected {len(_AERO_COLUMNS)}")
        vals = []
        for col, cell in zip(_AERO_COLUMNS, row, strict=True):
            try:
                vals.append(float(cell))
            except ValueError:
                raise ConfigError(f"{key}: column {col} row {i - 1} must be a number") from None
        data.append(vals)
    return _checked_aero_table(data, key, str(path))


#: Most rows of an aerodynamic table (a CSV of 10^5 rows is far beyond any wind-tunnel set).
MAX_AERO_ROWS = 100_000


def aero_table_from_dict(doc: Any, key: str = "aero.table") -> AeroTable:
    """An aerodynamic table given inline, as :meth:`AeroTable.as_dict` writes it.

    ``{"mach": [...], "CL_alpha_per_rad": [...], "CD0": [...], "cop_station_m": [...],
    "cop_shape_b": [...]}``: the columns of the CSV form, every rule of
    :func:`load_aero_table` applied. This is how a campaign store embeds its vehicle
    (issue 18: a replay never reads a file named in the store).

    Parameters
    ----------
    doc : dict
        The five columns, lists of numbers of equal length.
    key : str, optional
        The vehicle key named in messages (default ``aero.table``).

    Returns
    -------
    AeroTable
        The table (read-only arrays), ``source`` ``"<embedded>"``.

    Raises
    ------
    ConfigError
        For an unknown or missing column, unequal lengths, or a rule of the table broken.
    """
    if not isinstance(doc, dict):
        raise ConfigError(f"{key} must be a file name or a table of columns, got {type(doc).__name__}")
    for k in doc:
        if k not in _AERO_COLUMNS:
            raise ConfigError(f"{key}.{k} is not a known column (known: {', '.join(_AERO_COLUMNS)})")
    cols = []
    for col in _AERO_COLUMNS:
        v = doc.get(col)
        if not isinstance(v, list):
            raise ConfigError(f"{key}.{col} must be a list of numbers, got {type(v).__name__}")
        if len(v) > MAX_AERO_ROWS:
            raise ConfigError(f"{key}.{col} must have at most {MAX_AERO_ROWS} rows, got {len(v)}")
        if any(isinstance(x, bool) or not isinstance(x, int | float) for x in v):
            raise ConfigError(f"{key}.{col} must hold numbers only")
        cols.append(v)
    n = len(cols[0])
    for col, v in zip(_AERO_COLUMNS, cols, strict=True):
        if len(v) != n:
            raise ConfigError(f"{key}.{col} has {len(v)} rows, {_AERO_COLUMNS[0]} has {n}")
    return _checked_aero_table([[float(c[i]) for c in cols] for i in range(n)], key, "<embedded>")


def _checked_aero_table(data: list[list[float]], key: str, source: str) -> AeroTable:
    """The rules of an aerodynamic table (rows of the five columns), and the frozen table."""
    if len(data) > MAX_AERO_ROWS:
        raise ConfigError(f"{key}: must have at most {MAX_AERO_ROWS} rows, got {len(data)}")
    for i, vals in enumerate(data, start=1):
        for col, v in zip(_AERO_COLUMNS, vals, strict=True):
            if not math.isfinite(v):
                raise ConfigError(f"{key}: column {col} row {i} must be finite, got {v!r}")
            lo, hi, why = AERO_RANGES.get(col, (None, None, ""))
            if (lo is not None and v < lo) or (hi is not None and v > hi):
                raise ConfigError(f"{key}: column {col} must be {range_text(lo, hi)} ({why}), got {v!r} "
                                  f"in row {i}")
    if len(data) < 4:
        raise ConfigError(f"{key}: needs at least 4 rows for the spline, got {len(data)}")
    arr = np.array(data, dtype=float)
    mach = arr[:, 0]
    if mach[0] < 0:
        raise ConfigError(f"{key}: column mach must be >= 0, got {mach[0]}")
    if not np.all(np.diff(mach) > 0):
        i = int(np.argmin(np.diff(mach)))
        raise ConfigError(f"{key}: column mach must be strictly increasing, row {i + 2} ({mach[i + 1]}) <= row {i + 1} ({mach[i]})")
    # zero lift and drag are allowed (a vacuum or upper-stage study); the CoP station is an arm
    for j, col in ((1, "CL_alpha_per_rad"), (2, "CD0")):
        if not np.all(arr[:, j] >= 0):
            raise ConfigError(f"{key}: column {col} must be >= 0 in every row (0: no aerodynamics)")
    if not np.all(arr[:, 3] > 0):
        raise ConfigError(f"{key}: column cop_station_m must be > 0 in every row")
    cols = [arr[:, j].copy() for j in range(5)]
    for a in cols:
        a.flags.writeable = False  # frozen vehicle: its tables cannot be edited in place
    return AeroTable(cols[0], cols[1], cols[2], cols[3], cols[4], source=source)


def _build_section(name: str, cls: type, raw: Any, base_dir: Path) -> Any:
    if not isinstance(raw, dict):
        raise ConfigError(f"[{name}] must be a table, got {type(raw).__name__}")
    known = {f.name: f for f in fields(cls)}
    for k in raw:
        if k not in known:
            raise ConfigError(f"{name}.{k} is not a known key (known: {', '.join(known)})")
    kwargs: dict[str, Any] = {}
    for fname, f in known.items():
        key = f"{name}.{fname}"
        if fname not in raw:
            raise ConfigError(f"{key} is missing")
        rule = f.metadata["rule"]
        if rule == "table":
            val = raw[fname]
            if isinstance(val, dict):  # inline columns (a campaign store's embedded vehicle)
                kwargs[fname] = aero_table_from_dict(val, key)
                continue
            if not isinstance(val, str) or not val:
                raise ConfigError(f"{key} must be a file name string, got {val!r}")
            kwargs[fname] = load_aero_table((base_dir / val), key)
        else:
            kwargs[fname] = vehicle_value(key, raw[fname], rule)
    return cls(**kwargs)


#: Longest ``vehicle.name``: it titles reports and plots.
MAX_NAME_CHARS = 200


def vehicle_from_dict(raw: dict[str, Any], base_dir: Path, source: str = "<dict>") -> Vehicle:
    """Build and validate a :class:`Vehicle` from parsed TOML data (old key names of
    :data:`RENAMED_KEYS` read as the new ones).

    Parameters
    ----------
    raw : dict
        The parsed vehicle file: ``[vehicle]`` (``name``), every required section, the
        optional ``[slosh]`` and ``[flex]`` (defaults filled in) and ``[dispersions]``.
    base_dir : Path
        Folder that relative file names (the aerodynamic table) are resolved against.
    source : str, optional
        Where the data came from, kept as :attr:`Vehicle.source` (default ``"<dict>"``).

    Returns
    -------
    Vehicle
        The validated vehicle (:func:`validate_vehicle`).

    Raises
    ------
    ConfigError
        Naming the first unknown, missing or invalid section or key.
    """
    raw = migrate_keys({k: (dict(v) if isinstance(v, dict) else v) for k, v in raw.items()}, None)
    allowed = {"vehicle", "dispersions", *_SECTIONS}
    for k in raw:
        if k not in allowed:
            raise ConfigError(f"[{k}] is not a known section (known: {', '.join(sorted(allowed))})")
    vsec = raw.get("vehicle")
    if not isinstance(vsec, dict):
        raise ConfigError("[vehicle] is missing")
    for k in vsec:
        if k != "name":
            raise ConfigError(f"vehicle.{k} is not a known key (known: name)")
    name = vsec.get("name")
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(f"vehicle.name must be a non-empty string, got {name!r}")
    if len(name) > MAX_NAME_CHARS:
        raise ConfigError(f"vehicle.name must be at most {MAX_NAME_CHARS} characters, got {len(name)}")
    if any(not ch.isprintable() for ch in name):
        raise ConfigError("vehicle.name must be one line of printable characters (no newline, tab or control "
                          "character)")
    secs = {}
    for sname, cls in _SECTIONS.items():
        if sname not in raw and sname in OPTIONAL_SECTIONS:
            secs[sname] = _default_section(sname)
            continue
        if sname not in raw:
            raise ConfigError(f"[{sname}] is missing")
        sec_raw = raw[sname]
        if sname in OPTIONAL_SECTIONS and isinstance(sec_raw, dict):
            sec_raw = {**OPTIONAL_SECTIONS[sname], **sec_raw}  # a partial section keeps the defaults
        secs[sname] = _build_section(sname, cls, sec_raw, base_dir)
    from launchctl.vehicle.dispersions import parse_dispersions

    disp = parse_dispersions(raw.get("dispersions", {}))
    veh = Vehicle(name=name, source=source, dispersions=disp, **secs)
    validate_vehicle(veh)
    return veh


#: Upper limit of ``simulation.t_max_s``, s (docs/vehicle-file.md): the built-in 3000 s covers
#: the fall back to the ground; an hour is far beyond any first-stage flight.
MAX_T_MAX_S = 3600.0
#: Upper limit of ``simulation.t_max_s / simulation.step_s``: the number of RK4 steps a run
#: may take (the recorded histories, the sensor noise and the flight computer's records
#: grow by chunks: ``launchctl.flight.sim``, so this bounds the run's time, not its allocation).
MAX_SIM_STEPS = 10_000_000


def validate_vehicle(v: Vehicle) -> None:
    """Cross-field rules (each names its keys). Called by the loader and by :func:`replace`.

    Parameters
    ----------
    v : Vehicle
        The vehicle to check.

    Raises
    ------
    ConfigError
        Naming the keys of the first rule broken.
    """
    m = v.mass
    ratio = m.oxidizer_mass_kg / m.fuel_mass_kg
    if abs(ratio - m.mixture_ratio) > 0.01 * m.mixture_ratio:
        raise ConfigError(
            f"mass.mixture_ratio must equal mass.oxidizer_mass_kg / mass.fuel_mass_kg within 1 %, "
            f"got {m.mixture_ratio} vs {ratio:.4f}"
        )
    L = v.geometry.length_m
    for k in ("structure_cg_m", "fuel_cg_initial_m", "fuel_cg_final_m", "oxidizer_cg_initial_m", "oxidizer_cg_final_m"):
        if getattr(m, k) > L:
            raise ConfigError(f"mass.{k} must be <= geometry.length_m ({L}), got {getattr(m, k)}")
    if m.fuel_cg_final_m > m.fuel_cg_initial_m:
        raise ConfigError("mass.fuel_cg_final_m must be <= mass.fuel_cg_initial_m (the tank drains toward its outlet)")
    if m.oxidizer_cg_final_m > m.oxidizer_cg_initial_m:
        raise ConfigError("mass.oxidizer_cg_final_m must be <= mass.oxidizer_cg_initial_m (the tank drains toward its outlet)")
    e = v.engine
    if e.thrust_vac_N < e.thrust_sl_N:
        raise ConfigError(f"engine.thrust_vac_N must be >= engine.thrust_sl_N, got {e.thrust_vac_N} < {e.thrust_sl_N}")
    if v.nozzle.max_deflection_rad >= math.pi / 4:
        raise ConfigError(f"nozzle.max_deflection_rad must be < pi/4, got {v.nozzle.max_deflection_rad}")
    if v.geometry.nozzle_separation_m > v.geometry.diameter_m:
        raise ConfigError("geometry.nozzle_separation_m must be <= geometry.diameter_m")
    if np.any(v.aero.table.cop_station_m > L):
        raise ConfigError(f"aero.table: column cop_station_m must be <= geometry.length_m ({L})")
    xcp = v.aero.table.cop_station_m + v.adjust.cop_shift_m
    if np.any(xcp <= 0) or np.any(xcp > L):
        raise ConfigError(f"adjust.cop_shift_m must keep the CoP on the vehicle (aero.table cop_station_m + "
                          f"adjust.cop_shift_m in (0, geometry.length_m = {L}]), got {v.adjust.cop_shift_m}")
    s = v.simulation
    if not 1e-5 <= s.step_s <= 1.0:
        raise ConfigError(f"simulation.step_s must be between 1e-5 and 1 s, got {s.step_s:g}")
    for key, rate in (("simulation.output_rate_hz", s.output_rate_hz),
                      ("simulation.controller_rate_hz", s.controller_rate_hz),
                      ("disturbances.sample_rate_hz", v.disturbances.sample_rate_hz),
                      ("sensors.gyro_rate_hz", v.sensors.gyro_rate_hz),
                      ("sensors.attitude_rate_hz", v.sensors.attitude_rate_hz)):
        if not 1e-6 <= rate <= 1e6:
            raise ConfigError(f"{key} must be between 1e-6 and 1e6 Hz, got {rate:g}")
    for key, rate in (("simulation.output_rate_hz", s.output_rate_hz),
                      ("simulation.controller_rate_hz", s.controller_rate_hz),
                      ("disturbances.sample_rate_hz", v.disturbances.sample_rate_hz)):
        n = 1.0 / (rate * s.step_s)
        if n < 1.0 - 1e-9:
            raise ConfigError(f"{key} must be <= 1/simulation.step_s ({1.0 / s.step_s:g} Hz), got {rate:g}")
        if abs(n - round(n)) > 1e-6:
            raise ConfigError(f"{key}: its period must be a whole number of simulation.step_s steps, got {1.0 / rate:g} s / {s.step_s:g} s")
    se = v.sensors
    for key, rate in (("sensors.gyro_rate_hz", se.gyro_rate_hz), ("sensors.attitude_rate_hz", se.attitude_rate_hz)):
        n = 1.0 / (rate * s.step_s)
        if n < 1.0 - 1e-9:
            raise ConfigError(f"{key} must be <= the simulation rate 1/simulation.step_s ({1.0 / s.step_s:g} Hz), got {rate:g}")
        if abs(n - round(n)) > 1e-6:
            raise ConfigError(f"{key}: its period must be a whole number of simulation.step_s steps, got {1.0 / rate:g} s / {s.step_s:g} s")
    if abs(se.gyro_rate_hz - s.controller_rate_hz) > 1e-9:
        raise ConfigError(f"sensors.gyro_rate_hz must equal simulation.controller_rate_hz ({s.controller_rate_hz:g} Hz): "
                          f"the flight computer runs on the gyro samples, got {se.gyro_rate_hz:g}")
    for key, lat in (("sensors.gyro_latency_s", se.gyro_latency_s), ("sensors.attitude_latency_s", se.attitude_latency_s)):
        n = lat / s.step_s
        if abs(n - round(n)) > 1e-6:
            raise ConfigError(f"{key} must be a whole number of simulation.step_s steps, got {lat:g} s")
        if lat > 1.0:
            raise ConfigError(f"{key} must be <= 1 s, got {lat:g} (milliseconds? 10 ms = 0.01)")
    if s.t_max_s < s.step_s:
        raise ConfigError("simulation.t_max_s must be >= simulation.step_s")
    if s.t_max_s > MAX_T_MAX_S:
        raise ConfigError(f"simulation.t_max_s must be <= {MAX_T_MAX_S:g} s (a first stage is back on the "
                          f"ground within minutes), got {s.t_max_s:g}")
    if s.t_max_s / s.step_s > MAX_SIM_STEPS:
        raise ConfigError(f"simulation.t_max_s / simulation.step_s must be <= {MAX_SIM_STEPS:.0e} steps (a "
                          f"run's length), got {s.t_max_s:g} s / {s.step_s:g} s = "
                          f"{s.t_max_s / s.step_s:.3g}")
    _validate_structure(v)


def _validate_structure(v: Vehicle) -> None:
    """Cross-field rules of ``[slosh]`` and ``[flex]``: the geometry always, the step of the
    bending modes when they are on."""
    if v.slosh.tank_radius_m > 0.5 * v.geometry.diameter_m:
        raise ConfigError(f"slosh.tank_radius_m must be <= geometry.diameter_m / 2 ({0.5 * v.geometry.diameter_m:g}), "
                          f"got {v.slosh.tank_radius_m:g}")
    f = v.flex
    L = v.geometry.length_m
    if len(f.stiffness_station_m) != len(f.stiffness_EI_Nm2):
        raise ConfigError(f"flex.stiffness_EI_Nm2 must have one value per flex.stiffness_station_m "
                          f"({len(f.stiffness_station_m)}), got {len(f.stiffness_EI_Nm2)}")
    if f.stiffness_station_m[0] != 0.0 or abs(f.stiffness_station_m[-1] - L) > 1e-9 * L:
        raise ConfigError(f"flex.stiffness_station_m must run from 0 to geometry.length_m ({L:g}), got "
                          f"{f.stiffness_station_m[0]:g} to {f.stiffness_station_m[-1]:g}")
    if f.imu_station_m > L:
        raise ConfigError(f"flex.imu_station_m must be <= geometry.length_m ({L:g}), got {f.imu_station_m:g}")
    s = v.simulation
    if not f.enabled:
        return  # the step rules bind only the flights that use flex.step_s
    if f.step_s > s.step_s:
        raise ConfigError(f"flex.step_s must be <= simulation.step_s ({s.step_s:g} s), got {f.step_s:g}")
    n = s.step_s / f.step_s
    if abs(n - round(n)) > 1e-6:
        raise ConfigError(f"flex.step_s must divide simulation.step_s ({s.step_s:g} s) into whole steps, "
                          f"got {f.step_s:g}")
    if s.t_max_s / f.step_s > MAX_SIM_STEPS:
        raise ConfigError(f"simulation.t_max_s / flex.step_s must be <= {MAX_SIM_STEPS:.0e} steps, got "
                          f"{s.t_max_s / f.step_s:.3g}")


#: How a vehicle file names a built-in vehicle as its base: ``base = "builtin:angara12"``.
BUILTIN_PREFIX = "builtin:"

#: The longest chain of bases followed (a cycle is reported as a cycle before this).
MAX_BASE_DEPTH = 32

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def builtin_vehicles() -> dict[str, Path]:
    """The built-in vehicle files by the name a base gives them (``builtin:NAME``).

    Returns
    -------
    dict of str to Path
        ``{"angara12": .../launchctl/data/angara12.toml, ...}``.
    """
    return {q.stem: q for q in sorted(DATA_DIR.glob("*.toml"))}


def resolve_base(ref: Any, named_by: Path) -> Path:
    """The file a ``base`` key names.

    Parameters
    ----------
    ref : Any
        The value of the key: ``"builtin:NAME"`` or a path (``~`` expanded), relative
        to the file that names it.
    named_by : Path
        The vehicle file holding the key.

    Returns
    -------
    Path
        The base vehicle file (not yet read).

    Raises
    ------
    ConfigError
        For a value that is not a non-empty string, an unknown built-in name, or a path
        that resolves (symbolic links followed) outside the folder of ``named_by`` while
        :func:`outside_paths_allowed` is off (issue 18: a vehicle file from elsewhere
        cannot make lvctl read ``../../secret.toml``).
    """
    if not isinstance(ref, str) or not ref.strip():
        raise ConfigError(f"base in {str(named_by)!r} must be \"{BUILTIN_PREFIX}NAME\" or a vehicle file path, "
                          f"got {ref!r}")
    if ref.startswith(BUILTIN_PREFIX):
        known = builtin_vehicles()
        name = ref[len(BUILTIN_PREFIX):]
        if name not in known:
            raise ConfigError(f"base = {ref!r} in {str(named_by)!r} is not a built-in vehicle (known: "
                              f"{', '.join(BUILTIN_PREFIX + k for k in known)})")
        return known[name]
    q = Path(ref).expanduser()
    if not outside_paths_allowed() and "\x00" not in ref:
        _require_inside("base", ref, named_by, f"use \"{BUILTIN_PREFIX}NAME\", move the base beside it, or pass "
                        "--allow-outside-paths", expand_user=True)
    return q if q.is_absolute() else named_by.parent / q


def _require_inside(key: str, ref: str, named_by: Path, remedy: str, *, expand_user: bool = False) -> None:
    """ConfigError unless ``ref`` (named by ``key`` in the file ``named_by``) resolves,
    symbolic links followed, inside the folder of that file (``expand_user``: ``~`` is the
    home folder, as :func:`resolve_base` reads it)."""
    try:
        folder = os.path.realpath(named_by.parent)
        target = os.path.realpath(os.path.join(folder, os.path.expanduser(ref) if expand_user else ref))
        inside = os.path.commonpath([folder, target]) == folder
    except (OSError, ValueError):
        folder, inside = str(named_by.parent), False
    if not inside:
        shown = ref if len(ref) <= 120 else ref[:117] + "..."
        raise ConfigError(f"{key} = {shown!r} in {str(named_by)!r} is outside the folder of that file "
                          f"({folder}): a path named in a vehicle file must stay inside its folder ({remedy})")


def merge_tables(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """Merge parsed TOML key by key: tables merge recursively, any other value replaces.

    Parameters
    ----------
    base, over : Mapping
        The base's data and the data that overrides it (neither is modified).

    Returns
    -------
    dict
        A new dict: every key of ``base``, with the keys of ``over`` in their place.

    Notes
    -----
    A ``[dispersions]`` row whose ``distribution`` changes replaces the base's row whole
    (a uniform row has ``half_width`` where a normal one has ``sigma3``); otherwise a row
    merges key by key like any table (``dispersions.cd0.sigma3`` alone changes only the
    sigma). A key cannot be removed.
    """
    out = dict(base)
    for k, v in over.items():
        b = out.get(k)
        if isinstance(b, dict) and isinstance(v, dict):
            out[k] = merge_tables(b, v)
        else:
            out[k] = v
    bd, od, md = base.get("dispersions"), over.get("dispersions"), out.get("dispersions")
    if isinstance(bd, dict) and isinstance(od, dict) and isinstance(md, dict):
        for name, row in od.items():
            b = bd.get(name)
            if isinstance(row, dict) and isinstance(b, dict) and "distribution" in row \
                    and row["distribution"] != b.get("distribution"):
                md[name] = dict(row)
    return out


def _read_toml(p: Path, what: str) -> dict[str, Any]:
    """The parsed TOML of one vehicle file (any error a :class:`ConfigError` naming it)."""
    from launchctl.io import read_input_bytes

    raw_bytes = read_input_bytes(p, what)
    try:
        return tomllib.loads(raw_bytes.decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigError(f"vehicle file {str(p)!r} is not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"vehicle file {str(p)!r} is not valid TOML: {exc}") from None
    except (RecursionError, ValueError) as exc:
        raise ConfigError(f"vehicle file {str(p)!r} cannot be parsed ({exc.__class__.__name__})") from None


def _absolute_table(raw: dict[str, Any], folder: Path) -> None:
    """Make ``aero.table`` of one layer absolute, relative to ``folder`` (in place)."""
    aero = raw.get("aero")
    if isinstance(aero, dict) and isinstance(aero.get("table"), str) and aero["table"] \
            and "\x00" not in aero["table"]:
        aero["table"] = os.path.abspath(folder / aero["table"])


#: The environment variable that lets a path named in a vehicle file leave that file's folder
#: (set by ``lvctl --allow-outside-paths``; inherited by the local worker processes of a
#: campaign; a Dask worker needs it in its own environment).
ALLOW_OUTSIDE_PATHS_ENV = "LAUNCHCTL_ALLOW_OUTSIDE_PATHS"


def outside_paths_allowed() -> bool:
    """True when ``lvctl --allow-outside-paths`` (:data:`ALLOW_OUTSIDE_PATHS_ENV` = 1) is in force.

    Returns
    -------
    bool
        Whether the environment variable :data:`ALLOW_OUTSIDE_PATHS_ENV` is ``"1"``.
    """
    return os.environ.get(ALLOW_OUTSIDE_PATHS_ENV, "") == "1"


def _check_inside(raw: dict[str, Any], named_by: Path) -> None:
    """Refuse an ``aero.table`` of one layer that resolves (symbolic links followed) outside
    the folder of the file naming it: a vehicle file from elsewhere cannot make lvctl open
    ``/etc/passwd`` or ``../../secret``. Off with :func:`outside_paths_allowed`."""
    aero = raw.get("aero")
    table = aero.get("table") if isinstance(aero, dict) else None
    if not isinstance(table, str) or not table or "\x00" in table or outside_paths_allowed():
        return  # a bad value gets its own message from the loader
    _require_inside("aero.table", table, named_by, "pass --allow-outside-paths to allow it")


def _merged_file(p: Path) -> dict[str, Any]:
    """The parsed data of ``p`` merged over its chain of bases (``base`` removed).

    The ``aero.table`` of every base is made absolute (relative to the base that names
    it); the top file's is kept as written (relative to ``p``). Each must stay inside the
    folder of the file naming it (:func:`_check_inside`).
    """
    layers: list[dict[str, Any]] = []
    chain: list[str] = []
    seen: set[str] = set()
    q, what = p, "vehicle file"
    while True:
        raw = migrate_keys(_read_toml(q, what), f"vehicle file {str(q)!r}")
        _check_inside(raw, q)
        try:
            real = os.path.realpath(q)
        except (OSError, ValueError):
            real = str(q)
        chain.append(str(q))
        if real in seen:
            raise ConfigError(f"vehicle file {str(p)!r}: its bases form a cycle ({' -> '.join(chain)})")
        seen.add(real)
        if layers:
            _absolute_table(raw, q.parent)
        ref = raw.pop("base", None)
        layers.append(raw)
        if ref is None:
            break
        if len(layers) > MAX_BASE_DEPTH:
            raise ConfigError(f"vehicle file {str(p)!r}: more than {MAX_BASE_DEPTH} bases in a chain")
        base = resolve_base(ref, q)
        what = f"base = {ref!r} in {str(q)!r}: vehicle file"
        q = base
    merged = layers[-1]
    try:
        for raw in reversed(layers[:-1]):
            merged = merge_tables(merged, raw)
    except RecursionError:
        raise ConfigError(f"vehicle file {str(p)!r} cannot be merged with its base (tables nested too deep)") from None
    return merged


def parse_set(item: str) -> tuple[tuple[str, ...], Any]:
    """Parse one ``--set SECTION.KEY=VALUE`` override (the value in TOML syntax).

    Parameters
    ----------
    item : str
        E.g. ``"engine.thrust_sl_N=2.0e6"``, ``'vehicle.name="test"'``,
        ``"dispersions.cd0.sigma3=0.2"``.

    Returns
    -------
    tuple
        ``(key path, value)``, e.g. ``(("engine", "thrust_sl_N"), 2000000.0)``.

    Raises
    ------
    ConfigError
        One line naming the key: not ``SECTION.KEY=VALUE``, an unknown section or key,
        a value that is not TOML, or a number breaking the key's rule (the cross-field
        rules are checked on the merged vehicle).
    """
    text = str(item)
    shown = text if len(text) <= 80 else text[:77] + "..."
    if "=" not in text:
        raise ConfigError(f"--set {shown!r} must be SECTION.KEY=VALUE (e.g. engine.thrust_sl_N=2.0e6)")
    key, _, value_text = text.partition("=")
    parts = tuple(k.strip() for k in key.split("."))
    key = ".".join(parts)
    if len(parts) < 2 or not all(_BARE_KEY.fullmatch(k) for k in parts):
        raise ConfigError(f"--set {shown!r} must be SECTION.KEY=VALUE with a dotted key of letters, digits, _ and - "
                          f"(e.g. engine.thrust_sl_N=2.0e6)")
    sec = parts[0]
    if len(parts) == 2 and (sec, parts[1]) in RENAMED_KEYS:
        new = RENAMED_KEYS[(sec, parts[1])]
        warnings.warn(f"--set {key}: {sec}.{parts[1]} is now called {sec}.{new}; it was read as {new}",
                      FutureWarning, stacklevel=2)
        parts = (sec, new)
        key = ".".join(parts)
    allowed = ("vehicle", *_SECTIONS, "dispersions")
    if sec not in allowed:
        raise ConfigError(f"--set {key}: [{sec}] is not a known section (known: {', '.join(allowed)})")
    if sec != "dispersions":
        known = ["name"] if sec == "vehicle" else [f.name for f in fields(_SECTIONS[sec])]
        if parts[1] not in known:
            raise ConfigError(f"--set {key}: {sec}.{parts[1]} is not a known key (known: {', '.join(known)})")
        if len(parts) > 2:
            raise ConfigError(f"--set {key}: {sec}.{parts[1]} is a value, not a table: "
                              f"--set {sec}.{parts[1]}=VALUE")
    elif len(parts) > 3:
        raise ConfigError(f"--set {key}: a dispersion is set as dispersions.NAME={{...}} or dispersions.NAME.FIELD=VALUE")
    if key in ("vehicle.name", "aero.table"):
        hint = f"a quoted string: --set '{key}=\"...\"'"
    elif sec == "dispersions":
        hint = "a number, a quoted string or an inline table {distribution = ..., sigma3 = ..., unit = ...}"
    else:
        hint = "a number, e.g. 2.0e6"
    if "\n" in value_text or "\r" in value_text:
        raise ConfigError(f"--set {key}: the value must be one line, got {value_text[:40]!r}")
    try:
        doc = tomllib.loads("v = " + value_text)
    except (tomllib.TOMLDecodeError, RecursionError, ValueError):
        raise ConfigError(f"--set {key}: {value_text[:40]!r} is not a TOML value ({hint})") from None
    if list(doc) != ["v"]:
        raise ConfigError(f"--set {key}: {value_text[:40]!r} is not a TOML value ({hint})")
    value = doc["v"]
    if sec in _SECTIONS:
        rule = next(f for f in fields(_SECTIONS[sec]) if f.name == parts[1]).metadata["rule"]
        if rule != "table":
            vehicle_value(key, value, rule)  # the same message as in a file
    return parts, value


def _apply_sets(raw: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """``raw`` with each ``--set`` override merged in order (the last one wins)."""
    for item in overrides:
        parts, value = parse_set(item)
        layer: dict[str, Any] = {parts[-1]: value}
        for k in reversed(parts[:-1]):
            layer = {k: layer}
        if parts == ("aero", "table") and isinstance(value, str) and value and "\x00" not in value:
            layer = {"aero": {"table": os.path.abspath(value)}}  # relative to the current folder
        raw = merge_tables(raw, layer)
    return raw


def _toml_value(v: Any, where: str) -> str:
    """One value of :func:`vehicle_toml` in TOML syntax (floats round-trip: ``repr``)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        f = float(v)
        if math.isnan(f):
            return "nan"
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        return repr(v) if isinstance(v, int) else repr(f)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string (\uXXXX escapes included)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x, where) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{k} = {_toml_value(x, where)}" for k, x in v.items()) + " }"
    raise ConfigError(f"{where}: cannot write a {type(v).__name__} to TOML")


def vehicle_toml(vehicle: Vehicle, header: str = "") -> str:
    """The vehicle as a self-contained vehicle file (:meth:`Vehicle.to_dict`: every key, the aero
    table inline, no base): loaded again it is the same vehicle, with the same
    :meth:`~Vehicle.config_hash` and dispersion order.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle to write.
    header : str, optional
        Text written on top, each of its lines as a ``#`` comment (default none).

    Returns
    -------
    str
        The TOML text, ending with a newline.
    """
    lines = [f"# {ln}" for ln in header.splitlines()]
    for sec, body in vehicle.to_dict().items():
        lines.append(f"\n[{sec}]")
        sub = []
        for k, v in body.items():
            if isinstance(v, Mapping) and sec == "aero":
                sub.append((k, v))  # [aero.table]: a table of columns
            else:
                lines.append(f"{k} = {_toml_value(v, f'{sec}.{k}')}")
        for k, v in sub:
            lines.append(f"\n[{sec}.{k}]")
            lines += [f"{c} = {_toml_value(x, f'{sec}.{k}.{c}')}" for c, x in v.items()]
    return "\n".join(lines).lstrip("\n") + "\n"


def load_vehicle(path: str | Path | None = None, overrides: Sequence[str] = ()) -> Vehicle:
    """Load a vehicle file (default: the built-in Angara-1.2-like vehicle).

    Parameters
    ----------
    path : str or Path, optional
        The vehicle TOML. A file with a ``base`` key is merged over its chain of bases
        (:func:`merge_tables`); ``base`` is ``"builtin:NAME"`` or a path relative to the
        file that names it.
    overrides : sequence of str
        ``SECTION.KEY=VALUE`` items (the CLI's ``--set``, :func:`parse_set`), merged in
        order over the file; a relative ``aero.table`` given here is relative to the
        current folder.

    Returns
    -------
    Vehicle
        The merged vehicle, validated exactly like a full file: its
        :meth:`Vehicle.config_hash` is that of the vehicle it describes (a variant equal
        to its base has the base's hash).

    Raises
    ------
    ConfigError
        For any unreadable file, unknown or missing key, value breaking its rule, bad
        ``base`` (unknown built-in, missing file, a cycle) or bad override.
    """
    p = Path(path) if path is not None else DEFAULT_VEHICLE
    items = list(overrides)
    for item in items:  # syntax and single-key rules before any file is read
        parse_set(item)
    raw = _apply_sets(_merged_file(p), items)
    return vehicle_from_dict(raw, p.parent, source=str(p))


def replace(obj: Any, **changes: Any) -> Any:
    """``dataclasses.replace`` that re-validates the numbers it is given.

    ``replace(vehicle.engine, thrust_sl_N=2.0e6)``; for a whole vehicle use
    ``replace(vehicle, engine=...)``.

    Parameters
    ----------
    obj : Any
        A frozen dataclass: a :class:`Vehicle` or one of its sections.
    **changes
        Field names and their new values; each field with a validation rule is checked
        like a vehicle file's key.

    Returns
    -------
    Any
        A new object of the same type; a new :class:`Vehicle` is also checked by
        :func:`validate_vehicle`.

    Raises
    ------
    ConfigError
        When a value breaks its rule or the vehicle a cross-field rule.
    """
    section = {cls: name for name, cls in _SECTIONS.items()}.get(type(obj), type(obj).__name__)
    for f in fields(obj):
        if f.name in changes and "rule" in f.metadata and f.metadata["rule"] != "table":
            changes[f.name] = vehicle_value(f"{section}.{f.name}", changes[f.name], f.metadata["rule"])
    new = dataclasses.replace(obj, **changes)
    if isinstance(new, Vehicle):
        validate_vehicle(new)
    return new

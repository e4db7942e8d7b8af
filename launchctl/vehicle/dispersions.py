"""Monte Carlo dispersions: the table of the vehicle file, drawing, and applying them.

Each entry of ``[dispersions]`` is ``name = { distribution = "normal" | "halfnormal" |
"uniform", sigma3 = ... (normal, half-normal) or half_width = ... (uniform), unit = ... }``.
A drawn value ``d`` acts on the vehicle (see :data:`PARAMETERS`): a ``fraction``
multiplies by ``1 + d``, a length or angle adds ``d``. Every parameter name, unit and
target is fixed here; an unknown name is a ConfigError naming it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from launchctl.errors import ConfigError

# name -> (unit, what it acts on, components)
PARAMETERS: dict[str, tuple[str, str, int]] = {
    "thrust_level": ("fraction", "engine.thrust_sl_N and thrust_vac_N x (1 + d)", 1),
    "propellant_flow": ("fraction", "mass.propellant_flow_kgps x (1 + d) (the burn time changes)", 1),
    "structural_mass": ("fraction", "mass.structure_mass_kg x (1 + d)", 1),
    "cg_station": ("m", "mass.structure_cg_m + d", 1),
    "inertia": ("fraction", "adjust.inertia_scale x (1 + d)", 1),
    "cd0": ("fraction", "adjust.cd0_scale x (1 + d)", 1),
    "cl_alpha": ("fraction", "adjust.cl_alpha_scale x (1 + d)", 1),
    "cop_station": ("m", "adjust.cop_shift_m + d (toward the nose)", 1),
    "nozzle_misalignment": ("rad", "adjust.nozzle_misalignment_{xi,zeta_L,zeta_R}_rad + d (3 draws)", 3),
    "servo_bandwidth": ("fraction", "nozzle.servo_bandwidth_rad_s x (1 + d)", 1),
    "servo_rate_limit": ("fraction", "nozzle.max_rate_rad_s x (1 + d)", 1),
    "sensor_noise": ("fraction", "sensors.gyro_arw and attitude_noise x (1 + d), floor 0.1", 1),
    "sensor_bias": ("fraction", "sensors.gyro_bias, bias random walk and misalignment x (1 + d), floor 0.1", 1),
    "initial_attitude": ("rad", "initial (psi, theta, phi) + d (3 draws)", 3),
    "initial_rate": ("rad/s", "initial omega_B + d (3 draws)", 3),
    "wind_peak": ("m/s", "wind.peak_speed_mps = |d|", 1),
    "wind_azimuth": ("rad", "wind.azimuth_rad = d", 1),
    "wind_shear": ("m/s", "wind.shear_delta_mps = d", 1),
    "wind_gust": ("m/s", "wind.gust_amplitude_mps = d", 1),
    "turbulence": ("m/s", "wind.turbulence_sigma_mps = |d|", 1),
    "bending_frequency": ("fraction", "flex.stiffness_EI_Nm2 x (1 + d)^2: every bending frequency x (1 + d), "
                          "floor 0.2", 1),
    "bending_damping": ("fraction", "flex.damping_ratio x (1 + d), floor 0.1", 1),
    "imu_station": ("m", "flex.imu_station_m + d, kept on the vehicle (the mode slopes the sensors see)", 1),
    "slosh_damping": ("fraction", "slosh.damping_ratio x (1 + d), floor 0.1", 1),
}
DISTRIBUTIONS = ("normal", "halfnormal", "uniform")

#: Largest 3-sigma (or half-width) of each parameter that is not a fraction, with the reason
#: (a fraction's is below 1). Beyond it a width is not a dispersion of this vehicle but a
#: typo; inside it, a draw that still leaves the vehicle's valid range is an invalid-draw run.
MAX_WIDTH: dict[str, tuple[float, str]] = {
    "cg_station": (100.0, "more than twice a first stage's length: most draws would put the CG off the vehicle"),
    "cop_station": (100.0, "more than twice a first stage's length"),
    "imu_station": (100.0, "more than twice a first stage's length"),
    "nozzle_misalignment": (0.05, "the range of adjust.nozzle_misalignment_*_rad (about 3 deg)"),
    "initial_attitude": (2 * np.pi, "one turn"),
    "initial_rate": (10.0, "a launcher leaves the pad at a fraction of a degree per second"),
    "wind_peak": (200.0, "the range of wind.peak_speed_mps (jet-stream peaks reach about 110 m/s)"),
    "wind_azimuth": (2 * np.pi, "one turn"),
    "wind_shear": (200.0, "the range of wind.shear_delta_mps"),
    "wind_gust": (100.0, "the range of wind.gust_amplitude_mps"),
    "turbulence": (50.0, "the range of wind.turbulence_sigma_mps"),
}


@dataclass(frozen=True)
class Dispersion:
    """One row of the dispersion table."""

    name: str
    distribution: str
    scale: float  # 3-sigma (normal, half-normal) or half-width (uniform)
    unit: str

    def to_dict(self) -> dict[str, Any]:
        """The row as in the vehicle file's ``[dispersions]`` table.

        Returns
        -------
        dict
            ``distribution``, ``sigma3`` (normal, half-normal) or ``half_width`` (uniform),
            and ``unit``.
        """
        key = "half_width" if self.distribution == "uniform" else "sigma3"
        return {"distribution": self.distribution, key: self.scale, "unit": self.unit}

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` random values of this dispersion.

        Parameters
        ----------
        rng : numpy.random.Generator
            The random generator drawn from.
        n : int
            Number of values (the parameter's component count).

        Returns
        -------
        numpy.ndarray (n,)
            Normal with sigma ``scale / 3``, its absolute value (half-normal), or uniform
            in ``[-scale, scale]``; in the parameter's unit.
        """
        if self.distribution == "normal":
            return rng.standard_normal(n) * (self.scale / 3.0)
        if self.distribution == "halfnormal":
            return np.abs(rng.standard_normal(n)) * (self.scale / 3.0)
        return rng.uniform(-self.scale, self.scale, n)


def parse_dispersions(raw: Any) -> tuple[Dispersion, ...]:
    """Validate the ``[dispersions]`` table (unknown names, bad sigmas: ConfigError).

    Parameters
    ----------
    raw : dict
        The table as read from TOML: parameter name (:data:`PARAMETERS`) to an inline
        table of ``distribution``, ``sigma3`` or ``half_width`` (>= 0; a fraction < 1, others
        at most :data:`MAX_WIDTH`) and ``unit`` (the parameter's own).

    Returns
    -------
    tuple of Dispersion
        One per entry, in table order.

    Raises
    ------
    ConfigError
        Naming the first bad entry or key.
    """
    if not isinstance(raw, dict):
        raise ConfigError(f"[dispersions] must be a table, got {type(raw).__name__}")
    out = []
    for name, spec in raw.items():
        key = f"dispersions.{name}"
        if name not in PARAMETERS:
            raise ConfigError(f"{key} is not a known parameter (known: {', '.join(PARAMETERS)})")
        if not isinstance(spec, dict):
            raise ConfigError(f"{key} must be an inline table {{ distribution = ..., sigma3 = ..., unit = ... }}")
        dist = spec.get("distribution")
        if dist not in DISTRIBUTIONS:
            raise ConfigError(f"{key}.distribution must be one of {', '.join(DISTRIBUTIONS)}, got {dist!r}")
        skey = "half_width" if dist == "uniform" else "sigma3"
        allowed = {"distribution", skey, "unit"}
        for k in spec:
            if k not in allowed:
                raise ConfigError(f"{key}.{k} is not a known key for a {dist} dispersion (known: {', '.join(sorted(allowed))})")
        if skey not in spec:
            raise ConfigError(f"{key}.{skey} is missing")
        from launchctl.vehicle.config import check_number

        v = check_number(f"{key}.{skey}", spec[skey], "any")
        if v < 0:
            raise ConfigError(f"{key}.{skey} must be >= 0, got {v!r}")
        unit = spec.get("unit")
        if unit != PARAMETERS[name][0]:
            raise ConfigError(f"{key}.unit must be {PARAMETERS[name][0]!r}, got {unit!r}")
        if PARAMETERS[name][0] == "fraction" and v >= 1.0:
            raise ConfigError(f"{key}.{skey} must be < 1 (a fraction), got {v}")
        if name in MAX_WIDTH and v > MAX_WIDTH[name][0]:
            hi, why = MAX_WIDTH[name]
            raise ConfigError(f"{key}.{skey} must be <= {hi:.6g} {unit} ({why}), got {v!r}")
        out.append(Dispersion(name, dist, float(v), unit))
    return tuple(out)


def draw(vehicle: Any, rng: np.random.Generator, table: tuple[Dispersion, ...] | None = None,
         only: str | None = None, fixed: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """One draw of every parameter (arrays of their component count), in table order.

    Every parameter is always drawn (so a run's draws do not depend on which are later
    switched off); ``only`` keeps one parameter and zeroes the others (sensitivity runs);
    ``fixed`` overrides values.

    Parameters
    ----------
    vehicle : launchctl.vehicle.config.Vehicle
        The vehicle whose ``dispersions`` table is drawn (unless ``table`` is given).
    rng : numpy.random.Generator
        The random generator (one per run).
    table : tuple of Dispersion, optional
        The table to draw instead of the vehicle's.
    only : str, optional
        The one parameter to keep (the others are zeroed after the draw).
    fixed : dict of str to numpy.ndarray, optional
        Values that replace the drawn ones (any parameter of :data:`PARAMETERS`, even one
        not in the table).

    Returns
    -------
    dict of str to numpy.ndarray
        Parameter name to its values (shape (components,), the parameter's unit).

    Raises
    ------
    ConfigError
        When ``only`` is not in the table or a ``fixed`` name is unknown.
    """
    tab = vehicle.dispersions if table is None else table
    d = {x.name: x.draw(rng, PARAMETERS[x.name][2]) for x in tab}
    if only is not None:
        if only not in d:
            raise ConfigError(f"unknown dispersion {only!r} (in the table: {', '.join(d)})")
        d = {k: (v if k == only else np.zeros_like(v)) for k, v in d.items()}
        if "wind_azimuth" in d and only.startswith("wind") and only != "wind_azimuth":
            pass
    if fixed:
        for k, v in fixed.items():
            if k not in PARAMETERS:
                raise ConfigError(f"unknown dispersion {k!r}")
            d[k] = np.atleast_1d(np.asarray(v, dtype=float))
    return d


def apply(vehicle: Any, d: dict[str, np.ndarray]) -> tuple[Any, dict[str, Any]]:
    """The dispersed vehicle and the initial-condition offsets of a draw.

    Parameters
    ----------
    vehicle : launchctl.vehicle.config.Vehicle
        The nominal vehicle.
    d : dict of str to numpy.ndarray
        A draw (:func:`draw`); a missing parameter counts as 0 (the wind fields then keep
        the vehicle's values).

    Returns
    -------
    vehicle : launchctl.vehicle.config.Vehicle
        The dispersed vehicle (each parameter acting as :data:`PARAMETERS` says).
    init : dict
        ``euler0_rad`` (psi, theta, phi offsets, rad) and ``omega0_B_rad_s`` (body-rate
        offsets, rad/s), tuples of 3.
    """
    from launchctl.vehicle.config import replace

    def g(name: str, k: int = 0) -> float:
        v = d.get(name)
        return float(v[k]) if v is not None else 0.0

    v = vehicle
    e = v.engine
    v = replace(v, engine=replace(e, thrust_sl_N=e.thrust_sl_N * (1 + g("thrust_level")),
                                  thrust_vac_N=e.thrust_vac_N * (1 + g("thrust_level"))))
    m = v.mass
    v = replace(v, mass=replace(m, propellant_flow_kgps=m.propellant_flow_kgps * (1 + g("propellant_flow")),
                                structure_mass_kg=m.structure_mass_kg * (1 + g("structural_mass")),
                                structure_cg_m=m.structure_cg_m + g("cg_station")))
    a = v.adjust
    v = replace(v, adjust=replace(a, inertia_scale=a.inertia_scale * (1 + g("inertia")),
                                  cd0_scale=a.cd0_scale * (1 + g("cd0")),
                                  cl_alpha_scale=a.cl_alpha_scale * (1 + g("cl_alpha")),
                                  cop_shift_m=a.cop_shift_m + g("cop_station"),
                                  nozzle_misalignment_xi_rad=a.nozzle_misalignment_xi_rad + g("nozzle_misalignment", 0),
                                  nozzle_misalignment_zeta_L_rad=a.nozzle_misalignment_zeta_L_rad + g("nozzle_misalignment", 1),
                                  nozzle_misalignment_zeta_R_rad=a.nozzle_misalignment_zeta_R_rad + g("nozzle_misalignment", 2)))
    n = v.nozzle
    v = replace(v, nozzle=replace(n, servo_bandwidth_rad_s=n.servo_bandwidth_rad_s * max(0.2, 1 + g("servo_bandwidth")),
                                  max_rate_rad_s=n.max_rate_rad_s * max(0.2, 1 + g("servo_rate_limit"))))
    s = v.sensors
    kn = max(0.1, 1 + g("sensor_noise"))
    kb = max(0.1, 1 + g("sensor_bias"))
    v = replace(v, sensors=replace(s, gyro_arw_deg_per_rt_h=s.gyro_arw_deg_per_rt_h * kn,
                                   attitude_noise_deg=s.attitude_noise_deg * kn,
                                   gyro_bias_deg_per_h=s.gyro_bias_deg_per_h * kb,
                                   gyro_bias_rw_deg_per_h_per_rt_h=s.gyro_bias_rw_deg_per_h_per_rt_h * kb,
                                   attitude_misalignment_deg=s.attitude_misalignment_deg * kb))
    w = v.wind
    v = replace(v, wind=replace(w, peak_speed_mps=abs(g("wind_peak")) if "wind_peak" in d else w.peak_speed_mps,
                                azimuth_rad=g("wind_azimuth") if "wind_azimuth" in d else w.azimuth_rad,
                                shear_delta_mps=g("wind_shear") if "wind_shear" in d else w.shear_delta_mps,
                                gust_amplitude_mps=g("wind_gust") if "wind_gust" in d else w.gust_amplitude_mps,
                                turbulence_sigma_mps=abs(g("turbulence")) if "turbulence" in d else w.turbulence_sigma_mps))
    if any(k in d for k in ("bending_frequency", "bending_damping", "imu_station")):
        f = v.flex
        kf = max(0.2, 1 + g("bending_frequency")) ** 2
        v = replace(v, flex=replace(f, stiffness_EI_Nm2=tuple(e * kf for e in f.stiffness_EI_Nm2),
                                    damping_ratio=f.damping_ratio * max(0.1, 1 + g("bending_damping")),
                                    imu_station_m=min(max(f.imu_station_m + g("imu_station"), 0.0),
                                                      v.geometry.length_m)))
    if "slosh_damping" in d:
        sl = v.slosh
        v = replace(v, slosh=replace(sl, damping_ratio=sl.damping_ratio * max(0.1, 1 + g("slosh_damping"))))
    init = {"euler0_rad": tuple(g("initial_attitude", k) for k in range(3)),
            "omega0_B_rad_s": tuple(g("initial_rate", k) for k in range(3))}
    return v, init


def table_rows(vehicle: Any) -> list[dict[str, Any]]:
    """The dispersion table for reports: name, distribution, scale, unit, what it acts on.

    Parameters
    ----------
    vehicle : launchctl.vehicle.config.Vehicle
        The vehicle (its ``dispersions``).

    Returns
    -------
    list of dict
        Per row: ``name``, ``distribution``, ``scale``, ``scale_kind`` (``3-sigma`` or
        ``half-width``), ``unit`` and ``acts_on``.
    """
    return [{"name": d.name, "distribution": d.distribution,
             "scale": d.scale, "scale_kind": "half-width" if d.distribution == "uniform" else "3-sigma",
             "unit": d.unit, "acts_on": PARAMETERS[d.name][1]} for d in vehicle.dispersions]

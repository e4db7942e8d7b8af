"""The vehicle packed for the numerical core: the parameter array and the aerodynamic splines.

The vehicle layer's side of :func:`launchctl.core.model.eom`: :func:`pack_params` flattens a
:class:`~launchctl.vehicle.config.Vehicle` into the float64 array the compiled core reads by
its named indices (``launchctl.core.model.P_*``), and :func:`aero_spline` fits the Mach tables
(scipy's modified Akima) into the piecewise-polynomial coefficients the core evaluates
(:func:`launchctl.core.model.spline_eval`), kept between processes in :func:`cache_dir` (a
warm start does not import scipy.interpolate). The core itself imports no scipy and no vehicle
object. The structural extension of the array (slosh, bending) is
:func:`launchctl.vehicle.structure.extend_params`.
"""

from __future__ import annotations

import hashlib
import io
import os
from pathlib import Path

import numpy as np

from launchctl.core import model as M
from launchctl.io import atomic_write_bytes

__all__ = ["CACHE_DIR_ENV", "aero_spline", "cache_dir", "pack_params"]


def pack_params(vehicle, aero: bool = True, thrust: bool = True, nozzle: bool = True,
                frozen_mass_time_s: float = -1.0, wind: bool = True) -> np.ndarray:
    """Flatten a :class:`~launchctl.vehicle.config.Vehicle` into the parameter array of :func:`launchctl.core.model.eom`.

    Parameters
    ----------
    vehicle : launchctl.vehicle.config.Vehicle
        The vehicle (mass, geometry, engine, nozzle, aero, disturbances, environment,
        wind and adjustments).
    aero, thrust, nozzle : bool
        Switch the aerodynamic, thrust and nozzle-vibration fluctuations on or off.
    frozen_mass_time_s : float
        If >= 0, mass properties and the thrust law are evaluated at this time instead
        of the simulation time (frozen-time linearization), s. Default -1: not frozen.
    wind : bool
        Switch the vehicle file's wind (profile, shear, gust, turbulence) on or off.

    Returns
    -------
    numpy.ndarray
        Parameter array, shape (:data:`launchctl.core.model.N_PARAMS`,), indexed by the ``P_*`` constants; the
        structural fields (``P_SW_SLOSH`` onward) are left zero (rigid vehicle).
    """
    m, g, e, n, a, d, env = (vehicle.mass, vehicle.geometry, vehicle.engine, vehicle.nozzle,
                              vehicle.aero, vehicle.disturbances, vehicle.environment)
    p = np.zeros(M.N_PARAMS)
    p[M.P_STRUCTURE_MASS_KG], p[M.P_OXIDIZER_MASS_KG], p[M.P_FUEL_MASS_KG] = m.structure_mass_kg, m.oxidizer_mass_kg, m.fuel_mass_kg
    p[M.P_PROPELLANT_FLOW_KGPS], p[M.P_MIXTURE_RATIO], p[M.P_STRUCTURE_CG_M] = m.propellant_flow_kgps, m.mixture_ratio, m.structure_cg_m
    p[M.P_FUEL_CG_INITIAL_M], p[M.P_FUEL_CG_FINAL_M] = m.fuel_cg_initial_m, m.fuel_cg_final_m
    p[M.P_OXIDIZER_CG_INITIAL_M], p[M.P_OXIDIZER_CG_FINAL_M] = m.oxidizer_cg_initial_m, m.oxidizer_cg_final_m
    p[M.P_REFERENCE_AREA_M2], p[M.P_LENGTH_M], p[M.P_DIAMETER_M], p[M.P_NOZZLE_SEPARATION_M] = (g.reference_area_m2, g.length_m, g.diameter_m,
                                                g.nozzle_separation_m)
    p[M.P_THRUST_SL_N], p[M.P_THRUST_VAC_N] = e.thrust_sl_N, e.thrust_vac_N
    p[M.P_MAX_DEFLECTION_RAD], p[M.P_MAX_RATE_RAD_S], p[M.P_SERVO_BANDWIDTH_RAD_S] = n.max_deflection_rad, n.max_rate_rad_s, n.servo_bandwidth_rad_s
    p[M.P_DRAG_ALPHA_K1], p[M.P_DRAG_ALPHA_K2] = a.drag_alpha_k1, a.drag_alpha_k2
    p[M.P_MACH_SPREAD], p[M.P_LIFT_FRACTION], p[M.P_DRAG_FRACTION], p[M.P_COP_FRACTION] = (d.mach_spread, d.lift_fraction,
                                                      d.drag_fraction, d.cop_fraction)
    p[M.P_THRUST_FRACTION], p[M.P_NOZZLE_VIBRATION_RAD] = d.thrust_fraction, d.nozzle_vibration_rad
    p[M.P_G_SL_MPS2], p[M.P_EARTH_RADIUS_M] = env.g_sl_mps2, env.earth_radius_m
    p[M.P_BURN_TIME_S] = vehicle.burn_time_s
    p[M.P_SW_AERO], p[M.P_SW_THRUST], p[M.P_SW_NOZZLE] = float(aero), float(thrust), float(nozzle)
    p[M.P_FROZEN_MASS_TIME_S] = frozen_mass_time_s
    p[M.P_BUFFET_CN] = d.buffet_cn
    w = vehicle.wind
    p[M.P_SW_WIND] = float(wind)
    p[M.P_WIND_PEAK_SPEED_MPS], p[M.P_WIND_AZIMUTH_RAD], p[M.P_WIND_PEAK_ALTITUDE_M] = w.peak_speed_mps, w.azimuth_rad, w.peak_altitude_m
    p[M.P_SHEAR_BASE_ALTITUDE_M], p[M.P_SHEAR_DEPTH_M], p[M.P_SHEAR_DELTA_MPS] = w.shear_base_altitude_m, w.shear_depth_m, w.shear_delta_mps
    p[M.P_GUST_START_ALTITUDE_M], p[M.P_GUST_LENGTH_M], p[M.P_GUST_AMPLITUDE_MPS] = w.gust_start_altitude_m, w.gust_length_m, w.gust_amplitude_mps
    p[M.P_TURBULENCE_TOP_ALTITUDE_M] = w.turbulence_top_altitude_m
    p[M.P_TURBULENCE_SIGMA_MPS], p[M.P_TURBULENCE_LENGTH_M] = w.turbulence_sigma_mps, w.turbulence_length_m
    j = vehicle.adjust
    p[M.P_INERTIA_SCALE], p[M.P_CL_ALPHA_SCALE], p[M.P_CD0_SCALE], p[M.P_COP_SHIFT_M] = (j.inertia_scale, j.cl_alpha_scale,
                                                                    j.cd0_scale, j.cop_shift_m)
    p[M.P_NOZZLE_MISALIGNMENT_XI_RAD], p[M.P_NOZZLE_MISALIGNMENT_ZETA_L_RAD], p[M.P_NOZZLE_MISALIGNMENT_ZETA_R_RAD] = (j.nozzle_misalignment_xi_rad, j.nozzle_misalignment_zeta_L_rad,
                                             j.nozzle_misalignment_zeta_R_rad)
    return p


def aero_spline(vehicle) -> tuple[np.ndarray, np.ndarray]:
    """Modified-Akima spline coefficients of the four Mach tables.

    Parameters
    ----------
    vehicle : launchctl.vehicle.config.Vehicle
        The vehicle; its ``aero.table`` holds the Mach breakpoints and the four tables.

    Returns
    -------
    breaks : numpy.ndarray (n,)
        Mach breakpoints.
    coefs : numpy.ndarray (4, 4, n-1)
        ``coefs[k, j, i]``: table k (C_L_alpha, C_D0, CoP station, CoP shape b),
        power ``3 - j`` on interval i (scipy ``PPoly`` layout).
    """
    t = vehicle.aero.table
    tabs = (t.cl_alpha_per_rad, t.cd0, t.cop_station_m, t.cop_shape_b)
    breaks = np.ascontiguousarray(t.mach, dtype=float)
    path = _spline_cache_file(breaks, tabs)
    coefs = _cached_coefs(path, breaks.size)
    if coefs is None:
        from scipy.interpolate import Akima1DInterpolator  # 0.3 s to import: only on a cache miss

        coefs = np.empty((4, 4, len(t.mach) - 1))
        for k, y in enumerate(tabs):
            s = Akima1DInterpolator(t.mach, y, method="makima")
            coefs[k] = s.c
        _store_coefs(path, coefs)
    return breaks, coefs


#: Where the fitted splines are kept between processes (like numba's compiled functions):
#: ``$LAUNCHCTL_CACHE_DIR``, else ``$XDG_CACHE_HOME/launchctl``, else ``~/.cache/launchctl``.
CACHE_DIR_ENV = "LAUNCHCTL_CACHE_DIR"


def cache_dir() -> Path:
    """The folder of launchctl's cached derived data (:data:`CACHE_DIR_ENV`).

    Returns
    -------
    pathlib.Path
        The folder (it may not exist yet).
    """
    env = os.environ.get(CACHE_DIR_ENV)
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "launchctl"


def _spline_cache_file(breaks: np.ndarray, tabs: tuple[np.ndarray, ...]) -> Path:
    """The cache file of one aero table's splines: named by the SHA-256 of the table's values
    and of the scipy version that fits them."""
    from importlib.metadata import version

    h = hashlib.sha256(f"makima-v1 scipy {version('scipy')}".encode())
    for a in (breaks, *tabs):
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    return cache_dir() / f"aero_spline_{h.hexdigest()[:32]}.npy"


def _cached_coefs(path: Path, n: int) -> np.ndarray | None:
    """The cached coefficients, or None (no file, unreadable, or not the expected array)."""
    try:
        c = np.load(path, allow_pickle=False)
    except (OSError, ValueError):
        return None
    if c.dtype != np.float64 or c.shape != (4, 4, n - 1) or not np.all(np.isfinite(c)):
        return None
    return np.ascontiguousarray(c)


def _store_coefs(path: Path, coefs: np.ndarray) -> None:
    """Keep the coefficients for the next process (written whole, or not at all: a
    read-only or full disk only costs the next process the fit)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        np.save(buf, coefs, allow_pickle=False)
        atomic_write_bytes(path, buf.getvalue())
    except OSError:
        pass

"""The vehicle's structural dynamics along the flight: propellant slosh and bending (issue 17).

This module sits in the vehicle layer: it reads a :class:`~launchctl.vehicle.config.Vehicle`,
runs the core's structural models at times along the burn and packs their results into
the table that the equations of motion interpolate (:func:`extend_params`; the table's
layout is :data:`launchctl.core.model.EXT_COLS`).

**Slosh.** Each tank's liquid is the column of the mass table (paper Eq. 26: a column of
length ``2 (z_cg - z_cg_final)`` standing on ``z_cg_final``, of the mass the tank holds
at that time) in a circular cylinder of ``slosh.tank_radius_m``. Its first antisymmetric
mode is a pendulum analog (:func:`launchctl.core.slosh.cylinder_slosh`: mass, length and
hinge station from the fill depth; the frequency ``sqrt(f_axial / L)`` follows the
flight's axial specific force inside the equations of motion). Below a depth of
:data:`MIN_DEPTH_RATIO` tank radii the analog is left out (its slosh mass set to zero):
the formulas are for a liquid deeper than the bottom's curvature, and the last seconds
of a burn are not what the attitude loop is designed on.

**Bending.** A free-free Euler-Bernoulli beam (:func:`launchctl.core.beam.beam_modes`,
``flex.n_elements`` equal elements over ``geometry.length_m``) carries the mass along the
vehicle: the structure as a rod whose mass per length varies linearly so that its mass is
``mass.structure_mass_kg`` and its CG ``mass.structure_cg_m`` (:func:`structure_line_density`),
plus both liquid columns, each uniform over its depth. Its stiffness ``EI`` is the
vehicle file's table (``flex.stiffness_station_m``, ``flex.stiffness_EI_Nm2``), linear
between rows, taken at each element's middle. The first ``flex.n_modes`` elastic modes,
mass-normalized, are kept: their frequency, their displacement and slope at the gimbal
(station 0) and their slope at the IMU (``flex.imu_station_m``). The vehicle is
axisymmetric, so the same modes serve both lateral planes. The slosh masses are left in
the beam's mass (their coupling with the bending is not modelled), and the
aerodynamic forces do not drive the modes (only the nozzle force does).

Both are tabulated every ``flex.table_dt_s`` (rounded to whole rows over the burn) from
lift-off to burnout; the equations of motion interpolate linearly in time and hold the
burnout row after it (the structure alone).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from launchctl.core import model as M
from launchctl.errors import ConfigError
from launchctl.vehicle.packing import pack_params

__all__ = [
    "MIN_DEPTH_RATIO",
    "StructuralTable",
    "bending_along_flight",
    "element_mass_per_length",
    "extend_params",
    "liquid_columns",
    "structural_table",
    "structure_line_density",
]

#: Shallowest liquid (depth over tank radius) that gets a slosh analog.
MIN_DEPTH_RATIO = 0.1


@dataclass(frozen=True)
class StructuralTable:
    """Slosh analogs and bending modes at times along the flight (named arrays, SI).

    Attributes
    ----------
    t_s : numpy.ndarray (n,)
        Times, s, evenly spaced from 0 to burnout.
    slosh_mass_kg, slosh_length_m, slosh_hinge_station_m : numpy.ndarray (n, 2)
        Per tank (:data:`launchctl.core.model.TANKS`: oxidizer, fuel): the pendulum mass,
        its length and its hinge station (m from the base).
    mode_omega_rad_s : numpy.ndarray (n, n_modes)
        Bending frequencies.
    mode_shape_gimbal, mode_slope_gimbal, mode_slope_imu : numpy.ndarray (n, n_modes)
        Mass-normalized displacement (m per unit modal coordinate) and slope (rad per
        unit modal coordinate) at the gimbal (station 0), and slope at the IMU.
    """

    t_s: np.ndarray
    slosh_mass_kg: np.ndarray
    slosh_length_m: np.ndarray
    slosh_hinge_station_m: np.ndarray
    mode_omega_rad_s: np.ndarray
    mode_shape_gimbal: np.ndarray
    mode_slope_gimbal: np.ndarray
    mode_slope_imu: np.ndarray

    @property
    def n_modes(self) -> int:
        """Bending modes per plane."""
        return int(self.mode_omega_rad_s.shape[1])

    def pack(self) -> np.ndarray:
        """The rows of the table in the layout of :data:`launchctl.core.model.EXT_COLS`, flat.

        Returns
        -------
        numpy.ndarray (n * EXT_COLS,)
            Row by row (one row per time): per tank the slosh mass, length and hinge
            station, then the mode frequencies, gimbal shapes and slopes, IMU slopes;
            unused columns zero.
        """
        n = self.t_s.shape[0]
        tab = np.zeros((n, M.EXT_COLS))
        for k in range(2):
            tab[:, 3 * k + M.E_SLOSH_M] = self.slosh_mass_kg[:, k]
            tab[:, 3 * k + M.E_SLOSH_L] = self.slosh_length_m[:, k]
            tab[:, 3 * k + M.E_SLOSH_HINGE] = self.slosh_hinge_station_m[:, k]
        j = self.n_modes
        tab[:, M.E_MODE_OMEGA:M.E_MODE_OMEGA + j] = self.mode_omega_rad_s
        tab[:, M.E_MODE_PHI_G:M.E_MODE_PHI_G + j] = self.mode_shape_gimbal
        tab[:, M.E_MODE_SIG_G:M.E_MODE_SIG_G + j] = self.mode_slope_gimbal
        tab[:, M.E_MODE_SIG_IMU:M.E_MODE_SIG_IMU + j] = self.mode_slope_imu
        return tab.ravel()


def structure_line_density(vehicle: Any) -> tuple[float, float]:
    """``(a, b)`` of the structure's mass per length ``a + b s`` (kg/m, kg/m^2; ``s`` the
    station, m from the base): the rod of ``geometry.length_m`` with the structure's mass
    and CG station.

    Parameters
    ----------
    vehicle : launchctl.vehicle.config.Vehicle
        The vehicle (``geometry.length_m``, ``mass.structure_mass_kg``,
        ``mass.structure_cg_m``).

    Returns
    -------
    a : float
        Mass per length at the base, kg/m.
    b : float
        Its slope along the vehicle, kg/m^2.

    Raises
    ------
    ConfigError
        When the CG is too far from the middle for a positive linear density (outside
        the middle third of the length).
    """
    L = vehicle.geometry.length_m
    ms = vehicle.mass.structure_mass_kg
    zs = vehicle.mass.structure_cg_m
    # m = a L + b L^2 / 2 ;  m zs = a L^2 / 2 + b L^3 / 3
    A = np.array([[L, 0.5 * L * L], [0.5 * L * L, L ** 3 / 3.0]])
    a, b = np.linalg.solve(A, np.array([ms, ms * zs]))
    if a <= 0 or a + b * L <= 0:
        raise ConfigError(f"mass.structure_cg_m must lie in the middle third of geometry.length_m "
                          f"([{L / 3:.4g}, {2 * L / 3:.4g}] m) for the bending model's linear structure "
                          f"mass, got {zs:g}")
    return float(a), float(b)


def liquid_columns(vehicle: Any, t_s: float) -> list[tuple[float, float, float]]:
    """Per tank (oxidizer, fuel): ``(mass_kg, bottom_station_m, depth_m)`` of its liquid
    column at time ``t_s`` (paper Eqs. 21-26 as :func:`launchctl.core.model.mass_properties`
    reads them).

    Parameters
    ----------
    vehicle : launchctl.vehicle.config.Vehicle
        The vehicle.
    t_s : float
        Flight time, s.

    Returns
    -------
    list of (float, float, float)
        Two tuples, oxidizer then fuel: liquid mass (kg), station of the column's bottom
        (the tank's final CG, m from the base) and column depth (m).
    """
    p = pack_params(vehicle)
    _, _, _, _, mf, mo = M.mass_properties(float(t_s), p)
    zf, zo = M.tank_cg_stations(mf, mo, p)
    m = vehicle.mass
    return [(float(mo), m.oxidizer_cg_final_m, 2.0 * (float(zo) - m.oxidizer_cg_final_m)),
            (float(mf), m.fuel_cg_final_m, 2.0 * (float(zf) - m.fuel_cg_final_m))]


def element_mass_per_length(vehicle: Any, nodes: np.ndarray, t_s: float, ab: tuple[float, float]) -> np.ndarray:
    """Mass per length of each element (kg/m): the element's average of the structure and the
    liquid columns.

    Parameters
    ----------
    vehicle : launchctl.vehicle.config.Vehicle
        The vehicle.
    nodes : numpy.ndarray (n_elements + 1,)
        Node stations, m from the base, increasing.
    t_s : float
        Flight time, s (the liquid columns at that time).
    ab : tuple of float
        ``(a, b)`` of the structure's linear mass per length (:func:`structure_line_density`).

    Returns
    -------
    numpy.ndarray (n_elements,)
        Mass per length of each element, kg/m.
    """
    a, b = ab
    lo, hi = nodes[:-1], nodes[1:]
    lam = a + b * 0.5 * (lo + hi)
    for mass, bottom, depth in liquid_columns(vehicle, t_s):
        if mass <= 0 or depth <= 0:
            continue
        overlap = np.clip(np.minimum(hi, bottom + depth) - np.maximum(lo, bottom), 0.0, None)
        lam = lam + (mass / depth) * overlap / (hi - lo)
    return lam


def _element_stiffness(vehicle: Any, nodes: np.ndarray) -> np.ndarray:
    f = vehicle.flex
    mid = 0.5 * (nodes[:-1] + nodes[1:])
    return np.interp(mid, np.asarray(f.stiffness_station_m), np.asarray(f.stiffness_EI_Nm2))


def _times(vehicle: Any) -> np.ndarray:
    T = vehicle.burn_time_s
    n = max(2, int(math.ceil(T / vehicle.flex.table_dt_s - 1e-9)) + 1)
    return np.linspace(0.0, T, n)


def bending_along_flight(vehicle: Any, times_s: Any = None) -> dict[str, np.ndarray]:
    """The bending modes of :func:`launchctl.core.beam.beam_modes` at ``times_s`` (default:
    the table's times).

    Parameters
    ----------
    vehicle : launchctl.vehicle.config.Vehicle
        The vehicle (its ``flex`` section, geometry and mass).
    times_s : array_like, optional
        Flight times, s (default: every ``flex.table_dt_s`` from 0 to burnout).

    Returns
    -------
    dict
        ``t_s`` (n,), ``omega_rad_s``, ``shape_gimbal``, ``slope_gimbal``, ``slope_imu``
        (n, n_modes), and ``station_m`` (nodes) with ``shape`` (n, nodes, n_modes).
    """
    from launchctl.core.beam import beam_modes, uniform_mesh

    f = vehicle.flex
    t = _times(vehicle) if times_s is None else np.atleast_1d(np.asarray(times_s, dtype=float))
    nodes = uniform_mesh(vehicle.geometry.length_m, f.n_elements)
    ei = _element_stiffness(vehicle, nodes)
    ab = structure_line_density(vehicle)
    n, j = t.shape[0], f.n_modes
    out = {k: np.empty((n, j)) for k in ("omega_rad_s", "shape_gimbal", "slope_gimbal", "slope_imu")}
    shapes = np.empty((n, nodes.shape[0], j))
    for i, ti in enumerate(t):
        bm = beam_modes(nodes, element_mass_per_length(vehicle, nodes, float(ti), ab), ei, n_modes=j)
        out["omega_rad_s"][i] = bm.omega_rad_s
        out["shape_gimbal"][i] = bm.shape[0]
        out["slope_gimbal"][i] = bm.slope[0]
        out["slope_imu"][i] = bm.slope_at(f.imu_station_m)
        shapes[i] = bm.shape
    return {"t_s": t, "station_m": nodes, "shape": shapes, **out}


def _slosh_rows(vehicle: Any, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from launchctl.core.slosh import cylinder_slosh

    R = vehicle.slosh.tank_radius_m
    m = np.zeros((t.shape[0], 2))
    length = np.zeros((t.shape[0], 2))
    hinge = np.zeros((t.shape[0], 2))
    for i, ti in enumerate(t):
        for k, (mass, bottom, depth) in enumerate(liquid_columns(vehicle, float(ti))):
            use = mass > 0 and depth >= MIN_DEPTH_RATIO * R
            an = cylinder_slosh(R, max(depth, MIN_DEPTH_RATIO * R), mass if use else 0.0, bottom, 1.0,
                                vehicle.slosh.damping_ratio)
            m[i, k] = an.mass_kg if use else 0.0
            length[i, k] = an.length_m
            hinge[i, k] = an.hinge_station_m
    return m, length, hinge


class _Key:
    """A vehicle as the cache key of its structural table: equal when the fields the table
    depends on are (mass, geometry, slosh, flex), whatever the rest."""

    def __init__(self, vehicle: Any) -> None:
        self.vehicle = vehicle
        self.key = (vehicle.mass, vehicle.geometry, vehicle.slosh, vehicle.flex)

    def __hash__(self) -> int:
        return hash(self.key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _Key) and self.key == other.key


@functools.lru_cache(maxsize=16)
def _cached_table(key: _Key) -> StructuralTable:
    vehicle = key.vehicle
    t = _times(vehicle)
    sm, sl, sh = _slosh_rows(vehicle, t)
    b = bending_along_flight(vehicle, t)
    return StructuralTable(t_s=t, slosh_mass_kg=sm, slosh_length_m=sl, slosh_hinge_station_m=sh,
                           mode_omega_rad_s=b["omega_rad_s"], mode_shape_gimbal=b["shape_gimbal"],
                           mode_slope_gimbal=b["slope_gimbal"], mode_slope_imu=b["slope_imu"])


def structural_table(vehicle: Any) -> StructuralTable:
    """The slosh and bending table of ``vehicle`` (computed once per distinct structure).

    Parameters
    ----------
    vehicle : launchctl.vehicle.config.Vehicle
        The vehicle; the cache key is its mass, geometry, slosh and flex sections.

    Returns
    -------
    StructuralTable
        The table from lift-off to burnout (shared: do not modify its arrays).
    """
    return _cached_table(_Key(vehicle))


def extend_params(p: np.ndarray, vehicle: Any, *, slosh: bool, flex: bool) -> np.ndarray:
    """The parameter array ``p`` of :func:`launchctl.vehicle.packing.pack_params` with slosh and/or
    bending switched on and the structural table appended (a new array).

    Parameters
    ----------
    p : numpy.ndarray (N_PARAMS,)
        The packed parameters (only the first ``N_PARAMS`` are used).
    vehicle : launchctl.vehicle.config.Vehicle
        The vehicle whose structural table is appended.
    slosh, flex : bool
        Which parts the equations of motion fly (the table holds both).

    Returns
    -------
    numpy.ndarray (N_PARAMS + rows * EXT_COLS,)
        The parameters with the structural switches, mode count, table size and step,
        damping ratios set, followed by :meth:`StructuralTable.pack`.
    """
    tab = structural_table(vehicle)
    q = np.array(p[:M.N_PARAMS], dtype=float)
    q[M.P_SW_SLOSH] = float(slosh)
    q[M.P_SW_FLEX] = float(flex)
    q[M.P_N_MODES] = float(tab.n_modes)
    q[M.P_EXT_ROWS] = float(tab.t_s.shape[0])
    q[M.P_EXT_DT_S] = float(tab.t_s[1] - tab.t_s[0])
    q[M.P_SLOSH_DAMPING_RATIO] = vehicle.slosh.damping_ratio
    q[M.P_FLEX_DAMPING_RATIO] = vehicle.flex.damping_ratio
    return np.concatenate([q, tab.pack()])

"""Propellant slosh: the pendulum analog of the first lateral mode of a cylindrical tank.

Pure numerical core (``math``, ``numpy`` and ``numba`` only). See ``docs/slosh.md``.

Geometry and conventions
------------------------
An upright circular cylinder with a flat bottom, radius ``R``, liquid depth ``h``, under
an axial specific force ``a`` (m/s^2, along the tank axis toward the nose; the liquid
lies on the aft bulkhead). Stations are measured from the vehicle base and increase
toward the nose; the tank bottom is at ``bottom_station_m`` and the liquid's free
surface at ``bottom_station_m + h``. ``xi = XI_1 = 1.8411837813406595`` is the first
root of ``J1'(x) = 0``; ``x = xi h / R``.

Formulas (first antisymmetric mode, linear potential flow, inviscid liquid)
---------------------------------------------------------------------------
* frequency ``omega^2 = (a xi / R) tanh(x)``
* pendulum length ``L = a / omega^2 = R / (xi tanh(x))``
* slosh mass ``m_1 = m_liquid (2 R / (xi (xi^2 - 1) h)) tanh(x)``
* slosh-mass height above the bottom ``z_1 = h - (2 R / xi) tanh(x / 2)``
* hinge height ``z_h = z_1 + L = h - (R / xi) (tanh(x / 2) - csch(x))``
* fixed mass ``m_0 = m_liquid - m_1`` at ``z_0 = (m_liquid h / 2 - m_1 z_1) / m_0``
  (the analog has the liquid's mass and its centre of gravity at rest)
* pitch moment of inertia of the fixed mass about its own station
  ``I_0 = I_F - m_0 (z_0 - h/2)^2 - m_1 (z_1 - h/2)^2`` with the liquid's effective
  (potential-flow) pitch inertia about its centre of gravity
  ``I_F = m_liquid [h^2/12 + R^2/4 - 8 R^2 sum_n (1 - tanh(u_n)/u_n) / (xi_n^2 (xi_n^2 - 1))]``,
  ``u_n = xi_n h / (2 R)``, over all roots ``xi_n`` of ``J1'``.

Sources: the frequency, the slosh mass and the pendulum length are the classical
results of H. N. Abramson (ed.), "The Dynamic Behavior of Liquids in Moving
Containers", NASA SP-106, 1966, ch. 6 (Table 6.1, upright cylinder), and F. T. Dodge,
"The New Dynamic Behavior of Liquids in Moving Containers", Southwest Research
Institute, 2000, ch. 3 (mechanical models of the upright cylinder). The locations
``z_1``, ``z_h`` and the inertia ``I_F`` were derived for this module from the same
potential-flow solution (free-surface modes ``J1(xi_n r/R) cosh(xi_n z/R) cos(theta)``):
``m_1`` and ``z_1`` by matching the liquid's linear and angular momentum in lateral
translation, ``I_F`` from the kinetic energy of the pitching liquid with a pressure-free
surface (the high-frequency limit, in which the slosh masses stay at rest). The
pitching problem gives the same ``z_1``, so one analog serves translation and pitch.
SP-106 Table 6.1 (first mode, rounded coefficients; read in a public transcription,
not in the original) writes the same ``I_F`` as
``I_rigid - m_liquid (d^2/8) (1.995 - (d/h) 1.07 tanh(1.84 h/d))``: 1.07 is the
first-mode value of ``16 / (xi^3 (xi^2 - 1))`` (1.0725), 1.995 the rounded 2 of the
full series; see ``docs/slosh.md`` for what could and could not be checked.

Limits: small amplitude (linear theory), first mode only (the higher modes' mass is
lumped into the fixed mass), flat-bottom upright cylinder, axial specific force much
larger than the capillary scale (Bond number >> 1). All ``h / R > 0`` are covered by
the formulas; ``h -> 0`` (empty tank) see :func:`cylinder_slosh`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

XI_1 = 1.8411837813406595
"""First root of J1'(x) = 0 (the tests check it against ``scipy.special.jnp_zeros``)."""

_XI_TABLE = (
    1.8411837813406595, 5.3314427735250325, 8.536316366346286, 11.706004902592063,
    14.863588633909034, 18.015527862681804, 21.164369859188792, 24.311326857210776,
    27.457050571059245, 30.601922972669094,
)
"""The first ten roots of J1'(x) = 0 (from ``scipy.special.jnp_zeros(1, 10)``)."""

_N_ROOTS = 20000
"""Roots used in the series of :func:`cylinder_liquid_pitch_inertia` (tail < 1e-14)."""

H_FLOOR_REL = 1e-6
"""Depth floor for the frequency and the pendulum length, as a fraction of the radius.

Below ``h = H_FLOOR_REL * R`` the frequency and the length are evaluated at that depth
so that they stay finite (``omega -> 0`` and ``L -> inf`` as ``h -> 0``); the masses
are evaluated at the true depth."""


def _j1p_zeros(n: int) -> np.ndarray:
    """The first ``n`` roots of ``J1'(x) = 0``.

    The first ten are tabulated; from the eleventh on, McMahon's asymptotic expansion
    (Abramowitz & Stegun 9.5.13, ``nu = 1``, ``mu = 4``) is used with four terms; its
    error there is below 2e-10 (checked in the tests against scipy).
    """
    s = np.arange(1, n + 1, dtype=np.float64)
    beta = (s - 0.25) * math.pi
    mu = 4.0
    e = 8.0 * beta
    roots = (beta - (mu + 3.0) / e
             - 4.0 * (7.0 * mu**2 + 82.0 * mu - 9.0) / (3.0 * e**3)
             - 32.0 * (83.0 * mu**3 + 2075.0 * mu**2 - 3039.0 * mu + 3537.0) / (15.0 * e**5))
    k = min(n, len(_XI_TABLE))
    roots[:k] = _XI_TABLE[:k]
    return roots


_XI_N = _j1p_zeros(_N_ROOTS)


@dataclass(frozen=True)
class SloshAnalog:
    """Pendulum analog of the first slosh mode of one tank (SI units, stations from the base).

    Attributes
    ----------
    omega_rad_s : float
        First-mode natural frequency at the axial specific force it was built for, rad/s.
    mass_kg : float
        Sloshing (pendulum) mass ``m_1``, kg.
    fixed_mass_kg : float
        Fixed mass ``m_0 = m_liquid - m_1``, kg (rigidly attached to the tank).
    length_m : float
        Pendulum length ``L_1 = a / omega^2``, m (independent of ``a``).
    hinge_station_m : float
        Station of the pendulum hinge, m.
    mass_station_m : float
        Station of ``m_1`` at rest, ``hinge_station_m - length_m``, m.
    fixed_station_m : float
        Station of ``m_0``, m, such that ``m_0 z_0 + m_1 z_1 = m_liquid z_cg``.
    damping_ratio : float
        Viscous damping ratio of the mode (input, from baffles or wall friction).
    fixed_inertia_kgm2 : float
        Moment of inertia of ``m_0`` about a transverse axis through ``fixed_station_m``,
        kg m^2 (``I_0`` of the module docstring; the pendulum mass is a point mass).
    """

    omega_rad_s: float
    mass_kg: float
    fixed_mass_kg: float
    length_m: float
    hinge_station_m: float
    mass_station_m: float
    fixed_station_m: float
    damping_ratio: float
    fixed_inertia_kgm2: float


def _finite(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v!r}")
    return v


def _checked(*specs: tuple[str, float, str, str]) -> list[float]:
    """Each ``(name, value, rule, why)`` as a finite float, ValueError naming the argument.

    Every value is first checked finite, then each against its ``rule`` (``"> 0"``,
    ``">= 0"`` or ``""`` for none), in order; ``why`` is added to the message of a broken
    rule.
    """
    values = [_finite(name, value) for name, value, _, _ in specs]
    for (name, _, rule, why), v in zip(specs, values, strict=True):
        if (rule == "> 0" and v <= 0.0) or (rule == ">= 0" and v < 0.0):
            raise ValueError(f"{name} must be {rule}{why}, got {v!r}")
    return values


def _tank(radius_m: float, depth_m: float, liquid_mass_kg: float) -> tuple[float, float, float]:
    """The tank's radius, depth and liquid mass, validated (ValueError naming the argument)."""
    r, h, m = _checked(("radius_m", radius_m, "> 0", ""), ("depth_m", depth_m, ">= 0", ""),
                       ("liquid_mass_kg", liquid_mass_kg, ">= 0", ""))
    return r, h, m


def _tanh_over(x: float) -> float:
    """``tanh(x) / x``, with its limit 1 at ``x = 0``."""
    return 1.0 if x == 0.0 else math.tanh(x) / x


def _csch(x: float) -> float:
    """``1 / sinh(x)`` for ``x > 0`` without overflow for large ``x``."""
    e = math.exp(-x)
    return 2.0 * e / (1.0 - e * e)


def cylinder_liquid_pitch_inertia(radius_m: float, depth_m: float, liquid_mass_kg: float) -> float:
    """Effective pitch moment of inertia ``I_F`` of the liquid about its centre of gravity.

    Parameters
    ----------
    radius_m : float
        Tank radius ``R``, m (> 0).
    depth_m : float
        Liquid depth ``h``, m (>= 0).
    liquid_mass_kg : float
        Liquid mass ``m_liquid``, kg (>= 0).

    Returns
    -------
    float
        ``I_F``, kg m^2: the coefficient of the pitch acceleration in the moment the
        liquid exerts about its centre of gravity, with the slosh modes measured
        relative to the tank (Dodge 2000 ch. 3's ``I_F``; the rigid analog then has
        ``I_0 + m_0 l_0^2 + sum m_n l_n^2 = I_F``)::

            I_F = m [h^2/12 + R^2/4 - 8 R^2 sum_n (1 - tanh(u_n)/u_n) / (xi_n^2 (xi_n^2 - 1))]

        with ``u_n = xi_n h / (2 R)``. Derived from the potential-flow solution (see
        the module docstring); equal to the rigid value ``m (h^2/12 + R^2/4)`` for
        ``h -> 0``, ``m (h^2/12 - 3 R^2/4) + O(m R^3/h)`` for deep tanks, and lowest
        (about 0.16 of the rigid value) near ``h / R = 2``.
    """
    r, h, m = _tank(radius_m, depth_m, liquid_mass_kg)
    u = _XI_N * (h / (2.0 * r))
    small = u < 1e-2
    us = np.where(small, 1.0, u)
    # 1 - tanh(u)/u: its Taylor series below u = 0.01 (error < 1e-17), exact above.
    one_minus = np.where(small, u**2 / 3.0 - 2.0 * u**4 / 15.0 + 17.0 * u**6 / 315.0,
                         1.0 - np.tanh(us) / us)
    series = float(np.sum(one_minus / (_XI_N**2 * (_XI_N**2 - 1.0))))
    return m * (h * h / 12.0 + r * r / 4.0 - 8.0 * r * r * series)


def _analog_masses(r: float, h: float, m: float) -> tuple[float, float, float, float, float]:
    """The masses of the analog of :func:`cylinder_slosh` (validated tank): ``(m_1, m_0,
    z_1, z_0, I_0)``, the slosh and fixed masses (kg), their heights above the bottom (m)
    and the fixed mass's inertia (kg m^2)."""
    xi = XI_1
    # Slosh mass: m_1 / m = (2 / (xi^2 - 1)) tanh(x) / x with x = xi h / R.
    x = xi * h / r
    m1 = m * (2.0 / (xi * xi - 1.0)) * _tanh_over(x)
    m0 = m - m1
    # Slosh-mass height above the bottom (momentum matching, see the module docstring).
    z1 = h - (2.0 * r / xi) * math.tanh(0.5 * x)
    z_cg = 0.5 * h
    z0 = (m * z_cg - m1 * z1) / m0 if m0 > 0.0 else z_cg
    if m > 0.0:
        i_f = cylinder_liquid_pitch_inertia(r, h, m)
        i0 = i_f - m0 * (z0 - z_cg) ** 2 - m1 * (z1 - z_cg) ** 2
    else:
        i0 = 0.0
    return m1, m0, z1, z0, i0


def cylinder_slosh(radius_m: float, depth_m: float, liquid_mass_kg: float, bottom_station_m: float,
                   axial_accel_mps2: float, damping_ratio: float = 0.01) -> SloshAnalog:
    """Pendulum analog of the first slosh mode of a flat-bottom upright cylindrical tank.

    Parameters
    ----------
    radius_m : float
        Tank radius ``R``, m (> 0).
    depth_m : float
        Liquid depth ``h`` on the flat bottom, m (>= 0).
    liquid_mass_kg : float
        Liquid mass ``m_liquid``, kg (>= 0; must be 0 when ``depth_m`` is 0).
    bottom_station_m : float
        Station of the tank bottom (the wetted aft bulkhead), m from the vehicle base.
    axial_accel_mps2 : float
        Axial specific force ``a`` that holds the liquid on the bottom, m/s^2 (> 0).
    damping_ratio : float, optional
        Damping ratio of the mode (>= 0). Not computed: about 0.005-0.01 for a smooth
        wall as commonly assumed in design (the viscous boundary-layer value scales as
        ``sqrt(nu / (g^0.5 R^1.5))`` and is smaller for full-scale tanks), a few percent
        with ring baffles (Abramson SP-106 ch. 4; Miles' ring-baffle formula).

    Returns
    -------
    SloshAnalog
        ``omega^2 = (a xi / R) tanh(xi h / R)``; ``L = R / (xi tanh(xi h / R))``;
        ``m_1 = m_liquid (2 R / (xi (xi^2 - 1) h)) tanh(xi h / R)``; slosh mass at
        ``bottom + h - (2 R / xi) tanh(xi h / (2 R))``; hinge ``L`` above it;
        ``m_0 = m_liquid - m_1`` where the total centre of gravity is the liquid's
        (``bottom + h / 2``); ``I_0`` as in the module docstring.

    Raises
    ------
    ValueError
        A non-finite argument, ``radius_m <= 0``, ``depth_m < 0``, ``liquid_mass_kg < 0``,
        ``axial_accel_mps2 <= 0``, ``damping_ratio < 0``, or liquid mass in an empty tank.

    Notes
    -----
    Empty tank (``h -> 0``): ``m_1 / m_liquid -> 2 / (xi^2 - 1) = 0.837`` and the masses go
    to zero with the liquid; ``omega -> 0`` like ``sqrt(a h) xi / R`` and ``L -> inf``
    like ``R^2 / (xi^2 h)``. At ``h = 0`` the analog has zero masses, zero inertia, both
    fixed and slosh stations at the bottom, and the frequency, length and hinge of
    the floor depth ``H_FLOOR_REL * R`` (finite; ``omega ~ 1e-3 xi sqrt(a / R)``,
    ``L ~ 3e5 R``), which also applies to any ``0 < h < H_FLOOR_REL * R``.
    """
    r, h, m = _tank(radius_m, depth_m, liquid_mass_kg)
    z_b, a, zeta = _checked(
        ("bottom_station_m", bottom_station_m, "", ""),
        ("axial_accel_mps2", axial_accel_mps2, "> 0", " (the liquid must be settled on the bottom)"),
        ("damping_ratio", damping_ratio, ">= 0", ""))
    if h == 0.0 and m > 0.0:
        raise ValueError(f"liquid_mass_kg must be 0 when depth_m is 0 (empty tank), got {m!r}")

    xi = XI_1
    # Frequency and pendulum length (SP-106 ch. 6 / Dodge 2000 ch. 3), floored depth.
    x_f = xi * max(h, H_FLOOR_REL * r) / r
    omega2 = (a * xi / r) * math.tanh(x_f)
    length = r / (xi * math.tanh(x_f))
    m1, m0, z1, z0, i0 = _analog_masses(r, h, m)
    return SloshAnalog(
        omega_rad_s=math.sqrt(omega2),
        mass_kg=m1,
        fixed_mass_kg=m0,
        length_m=length,
        hinge_station_m=z_b + z1 + length,
        mass_station_m=z_b + z1,
        fixed_station_m=z_b + z0,
        damping_ratio=zeta,
        fixed_inertia_kgm2=i0,
    )


def hinge_height_m(radius_m: float, depth_m: float) -> float:
    """Hinge height above the tank bottom, ``h - (R / xi) (tanh(xi h / 2R) - csch(xi h / R))``, m.

    The closed form of ``z_1 + L`` (for ``depth_m > 0``); :func:`cylinder_slosh` adds the
    two terms instead so that the hinge stays finite at ``h = 0``.

    Parameters
    ----------
    radius_m : float
        Tank radius ``R``, m (> 0).
    depth_m : float
        Liquid depth ``h``, m (> 0).

    Returns
    -------
    float
        Hinge height of the first-mode pendulum above the tank bottom, m.

    Raises
    ------
    ValueError
        A value not finite or not positive.
    """
    r = _finite("radius_m", radius_m)
    h = _finite("depth_m", depth_m)
    if r <= 0.0:
        raise ValueError(f"radius_m must be > 0, got {r!r}")
    if h <= 0.0:
        raise ValueError(f"depth_m must be > 0, got {h!r}")
    x = XI_1 * h / r
    return h - (r / XI_1) * (math.tanh(0.5 * x) - _csch(x))


@njit(cache=True)
def pendulum_accel(theta_rad: float, theta_dot_rad_s: float, f_axial_mps2: float, f_lateral_mps2: float,
                   length_m: float, damping_ratio: float, omega_ref_rad_s: float) -> float:
    """Angular acceleration of the slosh pendulum, rad/s^2 (nonlinear, planar).

    Parameters
    ----------
    theta_rad : float
        Pendulum angle from the tank axis, rad; ``theta > 0`` displaces the mass toward
        ``+lateral`` (mass at ``L (sin(theta) e_lat - cos(theta) e_ax)`` from the hinge).
    theta_dot_rad_s : float
        Its rate, rad/s.
    f_axial_mps2 : float
        Specific force (non-gravitational acceleration) of the hinge point along the
        tank axis, m/s^2, positive toward the nose (positive when the engine pushes).
    f_lateral_mps2 : float
        Specific force of the hinge point along ``+lateral``, m/s^2.
    length_m : float
        Pendulum length ``L``, m (> 0).
    damping_ratio : float
        Damping ratio ``zeta``.
    omega_ref_rad_s : float
        Frequency at which ``zeta`` is defined, rad/s (usually ``SloshAnalog.omega_rad_s``).

    Returns
    -------
    float
        ``theta_ddot = -(f_axial sin(theta) + f_lateral cos(theta)) / L
        - 2 zeta omega_ref theta_dot``.

    Notes
    -----
    In the (non-rotating) frame of the hinge, gravity and the hinge's acceleration
    combine into an apparent gravity ``-f``: ``f_axial`` toward the base, ``f_lateral``
    toward ``-lateral``. Its component along the mass's path
    ``e_theta = cos(theta) e_lat + sin(theta) e_ax`` gives the equation above. Small
    oscillations about ``theta = 0`` have ``omega^2 = f_axial / L``; a steady lateral
    specific force tilts the equilibrium to ``theta = -atan(f_lateral / f_axial)`` (the
    liquid lags the push). The vehicle's angular rate and acceleration are not included
    (a hinge on a rotating vehicle adds the Euler and centrifugal terms). Meaningful
    only for ``f_axial > 0`` (settled liquid).
    """
    return (-(f_axial_mps2 * math.sin(theta_rad) + f_lateral_mps2 * math.cos(theta_rad)) / length_m
            - 2.0 * damping_ratio * omega_ref_rad_s * theta_dot_rad_s)

"""The equations of motion of the first stage (paper Eqs. 1-40, as read in model-notes).

One function, :func:`eom`, computes the state derivative. It calls small stateless
compiled models, each with named inputs and outputs, in a fixed, documented order (the
JSBSim FGFDMExec pattern; :func:`eom`'s test rebuilds it from them):

1. **atmosphere**  - US 1976 density and speed of sound, gravity (Eq. 29):
   :func:`~launchctl.core.atmosphere.us76`, :func:`~launchctl.core.atmosphere.gravity`;
2. **mass balance** - mass, CG station, inertia at time t (Eqs. 21-28):
   :func:`mass_properties`; then the attitude, :func:`unit_quaternion` and
   :func:`~launchctl.core.frames.dcm_eb_elements` (the one body-to-earth matrix);
3. **propulsion**  - thrust magnitude (Eq. 18) per nozzle with fluctuation (Eqs. 19-20),
   nozzle angles with vibration (Eq. 32), thrust force and moment (Eqs. 15-17 as
   ``sum(r_nozzle x F_nozzle)``): :func:`propulsion`;
4. **wind and aerodynamics** - the wind profile, input and turbulence (:func:`wind_E`),
   the air-relative velocity in body axes (:func:`air_velocity_B`), alpha (Eq. 14),
   Mach, lift and drag (Eqs. 7-8, 10-11, 13 with the Mach-shaped fluctuation of Eq. 12),
   CoP arm and moment ``r_cp_B x F_aero_B`` (:func:`aerodynamics`);
5. **accelerations** - translational (Eq. 3 with gravity along -Z,
   :func:`translational_accel_E`), quaternion kinematics (Eq. 35,
   :func:`quaternion_rates`), rotational (Eq. 6, :func:`body_rate_rates`), rate-limited
   nozzle servos (Eq. 31 as a servo, :func:`servo_rates`).

State vector ``x`` (16, SI, :data:`STATE_NAMES`)::

    r_E (3) m, v_E (3) m/s, q_EB (4) scalar first, omega_B (3) rad/s,
    nozzle (3) rad: xi, zeta_L, zeta_R (servo positions before vibration)

Input vector ``u`` (9, :data:`INPUT_NAMES`)::

    xi_cmd, zeta_cmd, zeta_diff (rad), wind_E (3, m/s), torque_B (3, N m)

Noise vector ``noise`` (18) holds standard normal samples, held between draws::

    C_L, C_D, CoP arm, thrust L, thrust R, xi, zeta_L, zeta_R, buffet x, buffet y,

then three columns of turbulence velocity (m/s, earth frame x, y, z) that :func:`eom`
adds to the wind, then five standard normals (``u``, ``v_a``, ``v_b``, ``w_a``, ``w_b``)
that drive the Dryden filter of the flight loop (:func:`turbulence_update`). The flight
loop writes the filter's output into columns 10-12 (added to whatever they held), so
``eom`` itself never filters: it reads velocities.

Parameters are a flat float64 array built by :func:`launchctl.vehicle.packing.pack_params` from a
:class:`launchctl.vehicle.config.Vehicle`; indices are the ``P_*`` constants.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from launchctl.core.atmosphere import RHO_SL, gravity, us76
from launchctl.core.frames import dcm_eb_elements
from launchctl.core.slosh import pendulum_accel

# ---------------------------------------------------------------- signal names
STATE_NAMES = (
    "x_E", "y_E", "z_E", "vx_E", "vy_E", "vz_E",
    "q0", "q1", "q2", "q3", "p_B", "q_B", "r_B",
    "xi", "zeta_L", "zeta_R",
)
#: The state's named groups (Basilisk-style names: vector, frame): position and velocity
#: in the earth frame, the body-to-earth attitude quaternion, the body rates, the three
#: nozzle servo angles (xi, zeta_L, zeta_R).
STATE_SLICES = {"r_E": slice(0, 3), "v_E": slice(3, 6), "q_EB": slice(6, 10), "omega_B": slice(10, 13),
                "nozzle": slice(13, 16), "slosh_rad": slice(16, 20), "slosh_rate_rad_s": slice(20, 24),
                "eta": slice(24, 30), "eta_rate": slice(30, 36)}
STATE_UNITS = ("m", "m", "m", "m/s", "m/s", "m/s", "-", "-", "-", "-",
               "rad/s", "rad/s", "rad/s", "rad", "rad", "rad")
INPUT_NAMES = ("xi_cmd", "zeta_cmd", "zeta_diff", "wind_x_E", "wind_y_E", "wind_z_E",
               "torque_x_B", "torque_y_B", "torque_z_B")
INPUT_UNITS = ("rad", "rad", "rad", "m/s", "m/s", "m/s", "N m", "N m", "N m")
N_STATE = 16
N_INPUT = 9
N_NOISE = 18
NZ_TURB_VEL = 10
"""First of the three turbulence-velocity columns of the noise vector (m/s, x, y, z earth)."""
NZ_TURB_WHITE = 13
"""First of the five standard normals driving the Dryden filter (u, v_a, v_b, w_a, w_b)."""
N_TURB = 9
"""Length of the Dryden filter state kept by the flight loop: the last noise tick
filtered (-1: none yet), the unit-variance longitudinal state, the two lateral states of
each of the v and w axes (normalized time, stationary covariance :data:`DRYDEN_P_LAT`),
and the three earth-frame velocities (m/s) last produced."""

# Derived quantities written by eom into ``aux`` (name, unit).
AUX_SIGNALS = (
    ("alpha_rad", "rad"), ("mach", "-"), ("dynamic_pressure_Pa", "Pa"),
    ("airspeed_mps", "m/s"), ("density_kgpm3", "kg/m^3"), ("speed_of_sound_mps", "m/s"),
    ("gravity_mps2", "m/s^2"), ("lift_N", "N"), ("drag_N", "N"), ("CL", "-"), ("CD", "-"),
    ("thrust_L_N", "N"), ("thrust_R_N", "N"), ("thrust_N", "N"),
    ("mass_kg", "kg"), ("cg_m", "m"), ("J_s_kgm2", "kg m^2"), ("J_zz_kgm2", "kg m^2"),
    ("cop_station_m", "m"), ("cop_arm_m", "m"),
    ("M_aero_x_B", "N m"), ("M_aero_y_B", "N m"), ("M_aero_z_B", "N m"),
    ("M_thrust_x_B", "N m"), ("M_thrust_y_B", "N m"), ("M_thrust_z_B", "N m"),
    ("xi_act_rad", "rad"), ("zeta_L_act_rad", "rad"), ("zeta_R_act_rad", "rad"),
    ("lift_x_E", "N"), ("lift_y_E", "N"), ("lift_z_E", "N"),
    ("drag_x_E", "N"), ("drag_y_E", "N"), ("drag_z_E", "N"),
    ("specific_force_x_B", "m/s^2"), ("specific_force_y_B", "m/s^2"), ("specific_force_z_B", "m/s^2"),
    ("fuel_mass_kg", "kg"), ("oxidizer_mass_kg", "kg"),
    ("wind_x_E", "m/s"), ("wind_y_E", "m/s"), ("wind_z_E", "m/s"),
)
AUX_NAMES = tuple(n for n, _ in AUX_SIGNALS)
N_AUX = len(AUX_SIGNALS)
#: Index of each signal in ``aux`` (:data:`AUX_SIGNALS`): ``A_`` and the signal's name.
A_ALPHA_RAD = 0
A_MACH = 1
A_DYNAMIC_PRESSURE_PA = 2
A_AIRSPEED_MPS = 3
A_DENSITY_KGPM3 = 4
A_SPEED_OF_SOUND_MPS = 5
A_GRAVITY_MPS2 = 6
A_LIFT_N = 7
A_DRAG_N = 8
A_CL = 9
A_CD = 10
A_THRUST_L_N = 11
A_THRUST_R_N = 12
A_THRUST_N = 13
A_MASS_KG = 14
A_CG_M = 15
A_J_S_KGM2 = 16
A_J_ZZ_KGM2 = 17
A_COP_STATION_M = 18
A_COP_ARM_M = 19
A_M_AERO_X_B = 20
A_M_AERO_Y_B = 21
A_M_AERO_Z_B = 22
A_M_THRUST_X_B = 23
A_M_THRUST_Y_B = 24
A_M_THRUST_Z_B = 25
A_XI_ACT_RAD = 26
A_ZETA_L_ACT_RAD = 27
A_ZETA_R_ACT_RAD = 28
A_LIFT_X_E = 29
A_LIFT_Y_E = 30
A_LIFT_Z_E = 31
A_DRAG_X_E = 32
A_DRAG_Y_E = 33
A_DRAG_Z_E = 34
A_SPECIFIC_FORCE_X_B = 35
A_SPECIFIC_FORCE_Y_B = 36
A_SPECIFIC_FORCE_Z_B = 37
A_FUEL_MASS_KG = 38
A_OXIDIZER_MASS_KG = 39
A_WIND_X_E = 40
A_WIND_Y_E = 41
A_WIND_Z_E = 42

# ---------------------------------------------------------------- parameter layout
#: Index of each entry of the parameter array (:func:`launchctl.vehicle.packing.pack_params`):
#: ``P_`` and the quantity with its unit; the comment is where it comes from (the vehicle file's
#: ``section.key`` or what it switches).
P_STRUCTURE_MASS_KG = 0  # mass.structure_mass_kg
P_OXIDIZER_MASS_KG = 1  # mass.oxidizer_mass_kg (at lift-off)
P_FUEL_MASS_KG = 2  # mass.fuel_mass_kg (at lift-off)
P_PROPELLANT_FLOW_KGPS = 3  # mass.propellant_flow_kgps
P_MIXTURE_RATIO = 4  # mass.mixture_ratio
P_STRUCTURE_CG_M = 5  # mass.structure_cg_m
P_FUEL_CG_INITIAL_M = 6  # mass.fuel_cg_initial_m
P_FUEL_CG_FINAL_M = 7  # mass.fuel_cg_final_m
P_OXIDIZER_CG_INITIAL_M = 8  # mass.oxidizer_cg_initial_m
P_OXIDIZER_CG_FINAL_M = 9  # mass.oxidizer_cg_final_m
P_REFERENCE_AREA_M2 = 10  # geometry.reference_area_m2
P_LENGTH_M = 11  # geometry.length_m
P_DIAMETER_M = 12  # geometry.diameter_m
P_NOZZLE_SEPARATION_M = 13  # geometry.nozzle_separation_m
P_THRUST_SL_N = 14  # engine.thrust_sl_N
P_THRUST_VAC_N = 15  # engine.thrust_vac_N
P_MAX_DEFLECTION_RAD = 16  # nozzle.max_deflection_rad
P_MAX_RATE_RAD_S = 17  # nozzle.max_rate_rad_s
P_SERVO_BANDWIDTH_RAD_S = 18  # nozzle.servo_bandwidth_rad_s
P_DRAG_ALPHA_K1 = 19  # aero.drag_alpha_k1
P_DRAG_ALPHA_K2 = 20  # aero.drag_alpha_k2
P_MACH_SPREAD = 21  # disturbances.mach_spread
P_LIFT_FRACTION = 22  # disturbances.lift_fraction
P_DRAG_FRACTION = 23  # disturbances.drag_fraction
P_COP_FRACTION = 24  # disturbances.cop_fraction
P_THRUST_FRACTION = 25  # disturbances.thrust_fraction
P_NOZZLE_VIBRATION_RAD = 26  # disturbances.nozzle_vibration_rad
P_G_SL_MPS2 = 27  # environment.g_sl_mps2
P_EARTH_RADIUS_M = 28  # environment.earth_radius_m
P_BURN_TIME_S = 29  # Vehicle.burn_time_s
P_SW_AERO = 30  # aerodynamic fluctuations on (1) or off (0)
P_SW_THRUST = 31  # thrust fluctuations on (1) or off (0)
P_SW_NOZZLE = 32  # nozzle vibration on (1) or off (0)
P_FROZEN_MASS_TIME_S = 33  # frozen-time linearization: mass and thrust at this time, s (-1: not frozen)
P_BUFFET_CN = 34  # disturbances.buffet_cn
P_SW_WIND = 35  # the vehicle file's wind on (1) or off (0)
P_WIND_PEAK_SPEED_MPS = 36  # wind.peak_speed_mps
P_WIND_AZIMUTH_RAD = 37  # wind.azimuth_rad
P_WIND_PEAK_ALTITUDE_M = 38  # wind.peak_altitude_m
P_SHEAR_BASE_ALTITUDE_M = 39  # wind.shear_base_altitude_m
P_SHEAR_DEPTH_M = 40  # wind.shear_depth_m
P_SHEAR_DELTA_MPS = 41  # wind.shear_delta_mps
P_GUST_START_ALTITUDE_M = 42  # wind.gust_start_altitude_m
P_GUST_LENGTH_M = 43  # wind.gust_length_m
P_GUST_AMPLITUDE_MPS = 44  # wind.gust_amplitude_mps
P_TURBULENCE_TOP_ALTITUDE_M = 45  # wind.turbulence_top_altitude_m
P_INERTIA_SCALE = 46  # adjust.inertia_scale
P_CL_ALPHA_SCALE = 47  # adjust.cl_alpha_scale
P_CD0_SCALE = 48  # adjust.cd0_scale
P_COP_SHIFT_M = 49  # adjust.cop_shift_m
P_NOZZLE_MISALIGNMENT_XI_RAD = 50  # adjust.nozzle_misalignment_xi_rad
P_NOZZLE_MISALIGNMENT_ZETA_L_RAD = 51  # adjust.nozzle_misalignment_zeta_L_rad
P_NOZZLE_MISALIGNMENT_ZETA_R_RAD = 52  # adjust.nozzle_misalignment_zeta_R_rad
P_TURBULENCE_SIGMA_MPS = 53  # wind.turbulence_sigma_mps
P_TURBULENCE_LENGTH_M = 54  # wind.turbulence_length_m
P_SW_SLOSH = 55  # slosh on (1) or off (0)
P_SW_FLEX = 56  # bending on (1) or off (0)
P_N_MODES = 57  # bending modes per plane
P_EXT_ROWS = 58  # rows of the structural table
P_EXT_DT_S = 59  # its time step, s
P_SLOSH_DAMPING_RATIO = 60  # slosh.damping_ratio
P_FLEX_DAMPING_RATIO = 61  # flex.damping_ratio
N_PARAMS = 62
"""Length of the parameter array of a rigid vehicle. With slosh or bending on
(``P_SW_SLOSH``, ``P_SW_FLEX`` > 0) the structural table follows it
(:func:`launchctl.vehicle.structure.extend_params`): ``P_EXT_ROWS`` rows of :data:`EXT_COLS`
values at the times ``k * P_EXT_DT_S`` (s, from lift-off), interpolated linearly in time
(the end rows held outside)."""

# ---------------------------------------------------------------- structural extension (issue 17)
#: Columns of one row of the structural table: per tank (oxidizer, fuel) the slosh mass
#: (kg), pendulum length (m) and hinge station (m); then per bending mode (up to
#: :data:`MAX_MODES`) the frequency (rad/s), the mass-normalized displacement at the
#: gimbal (station 0, m per unit modal coordinate), the slope at the gimbal and the slope
#: at the IMU (rad per unit modal coordinate).
MAX_MODES = 3
(E_SLOSH_M, E_SLOSH_L, E_SLOSH_HINGE) = (0, 1, 2)   # + 3 * tank
E_MODE_OMEGA = 6                                     # + mode
E_MODE_PHI_G = E_MODE_OMEGA + MAX_MODES
E_MODE_SIG_G = E_MODE_PHI_G + MAX_MODES
E_MODE_SIG_IMU = E_MODE_SIG_G + MAX_MODES
EXT_COLS = E_MODE_SIG_IMU + MAX_MODES
#: The state of a vehicle with slosh or bending (36): the rigid :data:`N_STATE` states,
#: then the four slosh pendulum angles (rad: oxidizer and fuel tanks, each swinging along
#: body x and along body y), their rates (rad/s), the modal coordinates of the bending
#: modes along body x then body y (:data:`MAX_MODES` each, m kg^0.5: mass-normalized
#: modes) and their rates. States of a switched-off part stay zero.
X_SLOSH = 16
X_SLOSH_RATE = 20
X_FLEX = 24
X_FLEX_RATE = 30
N_STATE_EXT = 36
TANKS = ("ox", "fu")
EXT_STATE_NAMES = (
    *(f"slosh_{k}_{a}" for k in TANKS for a in "xy"), *(f"slosh_{k}_{a}_rate" for k in TANKS for a in "xy"),
    *(f"eta_{a}{i + 1}" for a in "xy" for i in range(MAX_MODES)),
    *(f"eta_{a}{i + 1}_rate" for a in "xy" for i in range(MAX_MODES)),
)
EXT_STATE_UNITS = ("rad",) * 4 + ("rad/s",) * 4 + ("m kg^0.5",) * 6 + ("m kg^0.5/s",) * 6


@njit(cache=True)
def spline_eval(breaks: np.ndarray, coefs: np.ndarray, k: int, x: float) -> float:
    """Evaluate table ``k`` of :func:`launchctl.vehicle.packing.aero_spline` at ``x``; end values held outside.

    Parameters
    ----------
    breaks : numpy.ndarray
        Mach breakpoints, shape (n,), increasing.
    coefs : numpy.ndarray
        Spline coefficients, shape (4, 4, n-1), as returned by :func:`launchctl.vehicle.packing.aero_spline`.
    k : int
        Table: 0 C_L_alpha (1/rad), 1 C_D0 (-), 2 CoP station (m), 3 CoP shape b (-).
    x : float
        Mach number, clamped to ``[breaks[0], breaks[-1]]``.

    Returns
    -------
    float
        Value of table ``k``, in that table's unit.
    """
    n = breaks.shape[0]
    if x <= breaks[0]:
        x = breaks[0]
    elif x >= breaks[n - 1]:
        x = breaks[n - 1]
    lo = 0
    hi = n - 2
    while lo < hi:  # binary search for the interval
        mid = (lo + hi + 1) // 2
        if breaks[mid] <= x:
            lo = mid
        else:
            hi = mid - 1
    dx = x - breaks[lo]
    return ((coefs[k, 0, lo] * dx + coefs[k, 1, lo]) * dx + coefs[k, 2, lo]) * dx + coefs[k, 3, lo]


@njit(cache=True, inline="always")
def tank_cg_stations(mf: float, mo: float, p: np.ndarray) -> tuple[float, float]:
    """CG stations of the fuel and oxidizer (m from the base) at masses ``mf``, ``mo`` (kg):
    linear in each tank's fill fraction (paper Eq. 23).

    Parameters
    ----------
    mf, mo : float
        Fuel and oxidizer masses, kg.
    p : numpy.ndarray
        Parameters from :func:`launchctl.vehicle.packing.pack_params` (initial masses and CG stations of the tanks).

    Returns
    -------
    z_f, z_o : float
        CG stations of the fuel and of the oxidizer, m from the base.
    """
    mf0, mo0 = p[P_FUEL_MASS_KG], p[P_OXIDIZER_MASS_KG]
    return ((1.0 - mf / mf0) * p[P_FUEL_CG_FINAL_M] + (mf / mf0) * p[P_FUEL_CG_INITIAL_M],
            (1.0 - mo / mo0) * p[P_OXIDIZER_CG_FINAL_M] + (mo / mo0) * p[P_OXIDIZER_CG_INITIAL_M])


@njit(cache=True)
def mass_properties(t: float, p: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """Mass, CG station and inertia at time ``t`` (paper Eqs. 21-28, model-notes reading).

    Parameters
    ----------
    t : float
        Time since liftoff, s; replaced by the frozen time ``p[P_FROZEN_MASS_TIME_S]`` when that is
        >= 0, and clamped to >= 0. The tanks are empty from the burn time on.
    p : numpy.ndarray
        Parameters from :func:`launchctl.vehicle.packing.pack_params`.

    Returns
    -------
    (m, z_cg, J_s, J_zz, m_f, m_o) : tuple of float
        kg, m from the base, kg m^2, kg m^2, kg, kg.

    Notes
    -----
    Propellant flows at ``mdot`` split by the mixture ratio (Eq. 22) so both tanks empty
    together; each tank's CG moves linearly with its fill fraction (Eq. 23); the liquid
    columns are rods of length ``2 (z_cg - z_cg_final)`` (Eq. 26); the structure is a
    rod of length L_ref about its own CG, and the parallel-axis distance of the
    structure is ``z_CG - z_CG_s`` (Eq. 27a and 28 corrected). J_zz is Eq. 25.
    """
    if p[P_FROZEN_MASS_TIME_S] >= 0.0:
        t = p[P_FROZEN_MASS_TIME_S]
    if t < 0.0:
        t = 0.0
    ms, mo0, mf0, mdot, ratio = p[P_STRUCTURE_MASS_KG], p[P_OXIDIZER_MASS_KG], p[P_FUEL_MASS_KG], p[P_PROPELLANT_FLOW_KGPS], p[P_MIXTURE_RATIO]
    burned = mdot * t
    mf = mf0 - burned / (1.0 + ratio)
    mo = mo0 - burned * ratio / (1.0 + ratio)
    if t >= p[P_BURN_TIME_S]:
        mf = 0.0
        mo = 0.0
    if mf < 0.0:
        mf = 0.0
    if mo < 0.0:
        mo = 0.0
    m = ms + mf + mo
    zf, zo = tank_cg_stations(mf, mo, p)
    zcg = (p[P_STRUCTURE_CG_M] * ms + zf * mf + zo * mo) / m
    jzz = m * p[P_DIAMETER_M] * p[P_DIAMETER_M] / 8.0
    lf = 2.0 * (zf - p[P_FUEL_CG_FINAL_M])
    lo = 2.0 * (zo - p[P_OXIDIZER_CG_FINAL_M])
    ds = zcg - p[P_STRUCTURE_CG_M]
    df = zcg - zf
    do = zcg - zo
    js = (ms * p[P_LENGTH_M] ** 2 + mf * lf * lf + mo * lo * lo) / 12.0 + ms * ds * ds + mf * df * df + mo * do * do
    return m, zcg, js * p[P_INERTIA_SCALE], jzz * p[P_INERTIA_SCALE], mf, mo


@njit(cache=True)
def thrust_total(t: float, rho: float, p: np.ndarray) -> float:
    """Total nominal thrust, N: paper Eq. 18, zero after burnout.

    Linear in the density between the vacuum and sea-level thrusts.

    Parameters
    ----------
    t : float
        Time since liftoff, s (the frozen time ``p[P_FROZEN_MASS_TIME_S]`` when that is >= 0).
    rho : float
        Air density, kg/m^3.
    p : numpy.ndarray
        Parameters from :func:`launchctl.vehicle.packing.pack_params`.

    Returns
    -------
    float
        Thrust of both nozzles together, N, without fluctuation.
    """
    tt = t
    if p[P_FROZEN_MASS_TIME_S] >= 0.0:
        tt = p[P_FROZEN_MASS_TIME_S]
    if tt >= p[P_BURN_TIME_S]:
        return 0.0
    return p[P_THRUST_VAC_N] + (p[P_THRUST_SL_N] - p[P_THRUST_VAC_N]) * rho / RHO_SL


@njit(cache=True)
def wind_model_E(alt: float, p: np.ndarray) -> tuple[float, float, float]:
    """Earth-frame wind of the vehicle file at altitude ``alt`` (m/s), horizontal.

    Steady profile (the shape of :func:`launchctl.core.wind.wind_profile_shape`: 0.15 of
    the peak at the ground rising as sin^2 to the peak at ``peak_altitude_m``, then a
    Gaussian decay of 7.5 km width), plus a linear shear layer and a discrete 1-cos
    gust (MIL-F-8785C) through a layer, all blowing toward the azimuth (0: +Y, pi/2: +X).

    Parameters
    ----------
    alt : float
        Altitude ``z_E``, m (negative values are taken as 0).
    p : numpy.ndarray
        Parameters from :func:`launchctl.vehicle.packing.pack_params` (the ``P_W_*``, ``P_SH_*``, ``P_G_*`` fields).

    Returns
    -------
    w_x, w_y, w_z : float
        Wind velocity in the earth frame, m/s (``w_z`` always 0); all zero when the
        wind switch ``p[P_SW_WIND]`` is off.
    """
    if p[P_SW_WIND] == 0.0:
        return 0.0, 0.0, 0.0
    h = alt if alt > 0.0 else 0.0
    hp = p[P_WIND_PEAK_ALTITUDE_M]
    if h <= hp:
        sh = 0.15 + 0.85 * math.sin(0.5 * math.pi * h / hp) ** 2
    else:
        sh = math.exp(-(((h - hp) / 7500.0) ** 2))
    speed = p[P_WIND_PEAK_SPEED_MPS] * sh
    # shear: 0 below the base, linear through the depth, the full increment above
    f = (h - p[P_SHEAR_BASE_ALTITUDE_M]) / p[P_SHEAR_DEPTH_M]
    if f > 0.0:
        speed += p[P_SHEAR_DELTA_MPS] * (f if f < 1.0 else 1.0)
    # 1-cos gust over [start, start + 2 length]
    g = h - p[P_GUST_START_ALTITUDE_M]
    if 0.0 <= g <= 2.0 * p[P_GUST_LENGTH_M]:
        speed += 0.5 * p[P_GUST_AMPLITUDE_MPS] * (1.0 - math.cos(math.pi * g / p[P_GUST_LENGTH_M]))
    return speed * math.sin(p[P_WIND_AZIMUTH_RAD]), speed * math.cos(p[P_WIND_AZIMUTH_RAD]), 0.0


DRYDEN_P_LAT = ((0.5, 0.25), (0.25, 0.25))
"""Stationary covariance of the lateral Dryden states ``(z1, z2)`` in normalized time
(``dz1/dt' = -z1 + nu``, ``dz2/dt' = z1 - z2``, ``t' = t V / L``, unit-intensity ``nu``)."""
SQRT3 = math.sqrt(3.0)


@njit(cache=True)
def dryden_lateral_qd(h: float) -> tuple[float, float, float]:
    """Process-noise covariance ``(Q11, Q12, Q22)`` of one exact step of the lateral filter.

    ``h = V T / L`` is the step in normalized time. With ``F = e^{-h} [[1, 0], [h, 1]]``
    (the transition of ``A = [[-1, 0], [1, -1]]``) and the stationary covariance ``P``
    (:data:`DRYDEN_P_LAT`), ``Q = P - F P F^T`` (so the covariance stays ``P`` exactly
    however ``h`` varies from step to step)::

        Q11 = (1 - e^{-2h}) / 2
        Q12 = 1/4 - e^{-2h} (h/2 + 1/4)
        Q22 = 1/4 - e^{-2h} (h^2/2 + h/2 + 1/4)     (= h^3/3 - h^4/2 + ... for small h)

    Parameters
    ----------
    h : float
        Step in normalized time, ``V T / L`` (dimensionless, >= 0).

    Returns
    -------
    Q11, Q12, Q22 : float
        Elements of the symmetric 2x2 process-noise covariance (unit-intensity drive).
    """
    em = math.expm1(-2.0 * h)  # e^{-2h} - 1, exact for small h
    q11 = -0.5 * em
    q12 = -0.5 * h - em * (0.5 * h + 0.25)
    q22 = -(0.5 * h * h + 0.5 * h) - em * (0.5 * h * h + 0.5 * h + 0.25)
    return q11, q12, q22


@njit(cache=True)
def dryden_tick(turb: np.ndarray, h: float, sigma: float, nrow: np.ndarray, init: bool) -> None:
    """One sample of the Dryden turbulence (MIL-F-8785C forms, see ``core/wind.py``).

    Exact discretization of the shaping filters over a step ``h = V T / L`` of
    normalized time (airspeed ``V``, sample period ``T``, scale length ``L``), driven by
    the five standard normals ``nrow[NZ_TURB_WHITE:NZ_TURB_WHITE + 5]``. The longitudinal
    state has unit variance (``z <- a z + sqrt(1 - a^2) n``, ``a = e^{-h}``, output
    ``sigma z``); each lateral axis has the two states of :data:`DRYDEN_P_LAT`, updated by
    ``z <- F z + chol(Q) n`` (:func:`dryden_lateral_qd`), output
    ``sigma (sqrt(3) z1 + (1 - sqrt(3)) z2)``, whose spectrum is ``H_v`` of ``core/wind.py``.
    Because the step keeps the stationary covariance for any ``h``, the intensity is
    ``sigma`` at every airspeed, and the correlation time ``L / V`` follows the airspeed
    (at ``V = 0`` the field is frozen). ``init`` draws the state from the stationary
    distribution instead of stepping. Axes as in the earth frame: ``u`` (along the mostly
    vertical path) to z, ``v`` to x, ``w`` to y. Writes ``turb[1:9]`` (see :data:`N_TURB`).

    Parameters
    ----------
    turb : numpy.ndarray
        Dryden filter state, shape (:data:`N_TURB`,), updated in place (``turb[0]`` is
        not touched).
    h : float
        Step in normalized time, ``V T / L`` (dimensionless).
    sigma : float
        Turbulence intensity, m/s.
    nrow : numpy.ndarray
        One row of the noise array, shape (:data:`N_NOISE`,); only its five Dryden
        columns are read.
    init : bool
        Draw the state from the stationary distribution instead of stepping it.
    """
    k = NZ_TURB_WHITE
    nu, nva, nvb, nwa, nwb = nrow[k], nrow[k + 1], nrow[k + 2], nrow[k + 3], nrow[k + 4]
    if init:
        turb[1] = nu
        s2 = math.sqrt(0.5)
        s8 = math.sqrt(0.125)
        turb[2] = s2 * nva
        turb[3] = 0.5 * s2 * nva + s8 * nvb
        turb[4] = s2 * nwa
        turb[5] = 0.5 * s2 * nwa + s8 * nwb
    else:
        a = math.exp(-h)
        turb[1] = a * turb[1] + math.sqrt(max(0.0, -math.expm1(-2.0 * h))) * nu
        q11, q12, q22 = dryden_lateral_qd(h)
        l11 = math.sqrt(max(q11, 0.0))
        l21 = q12 / l11 if l11 > 0.0 else 0.0
        l22 = math.sqrt(max(q22 - l21 * l21, 0.0))
        for i0, na, nb in ((2, nva, nvb), (4, nwa, nwb)):
            z1, z2 = turb[i0], turb[i0 + 1]
            turb[i0] = a * z1 + l11 * na
            turb[i0 + 1] = a * (h * z1 + z2) + l21 * na + l22 * nb
    turb[6] = sigma * (SQRT3 * turb[2] + (1.0 - SQRT3) * turb[3])
    turb[7] = sigma * (SQRT3 * turb[4] + (1.0 - SQRT3) * turb[5])
    turb[8] = sigma * turb[1]


@njit(cache=True)
def turbulence_update(turb: np.ndarray, j: int, noise: np.ndarray, x: np.ndarray, u: np.ndarray,
                      p: np.ndarray, period_s: float) -> None:
    """Bring the Dryden state ``turb`` (:data:`N_TURB`) to noise row ``j`` at state ``x``.

    Called by the flight loop at every step with the held noise row ``j``; it filters each
    row once, in order, with the airspeed relative to the mean wind (the vehicle file's
    profile and ``u[3:6]``) at ``x``. The first row seen starts the state in the stationary
    distribution. Nothing is done when the intensity ``p[P_TURBULENCE_SIGMA_MPS]`` is zero.

    Parameters
    ----------
    turb : numpy.ndarray
        Dryden filter state, shape (:data:`N_TURB`,), updated in place; ``turb[0]`` is
        the last noise row filtered (-1: none yet). Nothing is done if it is shorter.
    j : int
        Index of the held noise row to bring the filter to; rows at or before
        ``turb[0]`` are not filtered again.
    noise : numpy.ndarray
        Noise array, shape (n_rows, :data:`N_NOISE`).
    x : numpy.ndarray
        State, shape (16,) or (36,) (position and earth velocity are read).
    u : numpy.ndarray
        Input vector, shape (9,) (the wind input ``u[3:6]``, m/s, earth frame, is read).
    p : numpy.ndarray
        Parameters from :func:`launchctl.vehicle.packing.pack_params` (intensity ``P_TURBULENCE_SIGMA_MPS``, m/s, and scale
        length ``P_TURBULENCE_LENGTH_M``, m).
    period_s : float
        Hold period of one noise row, s (the step ``T`` of the filter).
    """
    sigma = p[P_TURBULENCE_SIGMA_MPS]
    if sigma <= 0.0 or turb.shape[0] < N_TURB:
        return
    last = int(turb[0])
    if last >= j:
        return
    wx, wy, wz = wind_model_E(x[2], p)
    vx, vy, vz = x[3] - wx - u[3], x[4] - wy - u[4], x[5] - wz - u[5]
    h = math.sqrt(vx * vx + vy * vy + vz * vz) * period_s / p[P_TURBULENCE_LENGTH_M]
    if last < 0:
        dryden_tick(turb, h, sigma, noise[j], True)
    else:
        for r in range(last + 1, j + 1):
            dryden_tick(turb, h, sigma, noise[r], False)
    turb[0] = j


@njit(cache=True, inline="always")
def unit_quaternion(x: np.ndarray) -> tuple[float, float, float, float]:
    """``q_EB`` of the state, normalized (the integrator lets its norm drift).

    Parameters
    ----------
    x : numpy.ndarray
        State vector; ``x[6:10]`` is the quaternion ``q_EB``, scalar first.

    Returns
    -------
    q0, q1, q2, q3 : float
        Components of the unit quaternion ``q_EB``.
    """
    qn = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
    return x[6] / qn, x[7] / qn, x[8] / qn, x[9] / qn


@njit(cache=True, inline="always")
def propulsion(t: float, rho: float, zcg: float, x: np.ndarray, noise: np.ndarray,
               p: np.ndarray) -> tuple[float, float, float, float, float, float, float, float, float, float, float]:
    """Model 3, the two nozzles (Eqs. 15-20, 32).

    Returns ``(T_L, T_R, xi, zeta_L, zeta_R, F_x, F_y, F_z, M_x, M_y, M_z)``: the thrusts
    (N) with their fluctuation, the nozzle angles (rad) with vibration and misalignment,
    and the thrust force ``F_B`` (N) and moment ``sum(r_nozzle_B x F_nozzle_B)`` (N m),
    ``r_L = (0, +d/2, -zcg)``, ``r_R = (0, -d/2, -zcg)``.

    Parameters
    ----------
    t : float
        Time since liftoff, s.
    rho : float
        Air density, kg/m^3 (sets the thrust, Eq. 18).
    zcg : float
        CG station, m from the base (the nozzles sit at station 0).
    x : numpy.ndarray
        State; the servo angles ``x[13:16]`` (xi, zeta_L, zeta_R), rad, are read.
    noise : numpy.ndarray
        Held noise row, shape (:data:`N_NOISE`,); columns 3-4 (thrust) and 5-7
        (vibration) are read.
    p : numpy.ndarray
        Parameters from :func:`launchctl.vehicle.packing.pack_params`.

    Returns
    -------
    tuple of float
        ``(T_L, T_R, xi, zeta_L, zeta_R, F_x, F_y, F_z, M_x, M_y, M_z)`` as above
        (N, rad, N body axes, N m body axes about the CG).
    """
    tnom = thrust_total(t, rho, p)
    sw_t = p[P_SW_THRUST] * p[P_THRUST_FRACTION]
    t_l = 0.5 * tnom * (1.0 + sw_t * noise[3])
    t_r = 0.5 * tnom * (1.0 + sw_t * noise[4])
    vib = p[P_SW_NOZZLE] * p[P_NOZZLE_VIBRATION_RAD]
    xi = x[13] + vib * noise[5] + p[P_NOZZLE_MISALIGNMENT_XI_RAD]
    zl = x[14] + vib * noise[6] + p[P_NOZZLE_MISALIGNMENT_ZETA_L_RAD]
    zr = x[15] + vib * noise[7] + p[P_NOZZLE_MISALIGNMENT_ZETA_R_RAD]
    sxi, cxi = math.sin(xi), math.cos(xi)
    fl0, fl1, fl2 = t_l * math.sin(zl), t_l * sxi, t_l * math.cos(zl) * cxi
    fr0, fr1, fr2 = t_r * math.sin(zr), t_r * sxi, t_r * math.cos(zr) * cxi
    hy = 0.5 * p[P_NOZZLE_SEPARATION_M]
    mtx = (hy * fl2 + zcg * fl1) + (-hy * fr2 + zcg * fr1)
    mty = (-zcg * fl0) + (-zcg * fr0)
    mtz = (-hy * fl0) + (hy * fr0)
    return t_l, t_r, xi, zl, zr, fl0 + fr0, fl1 + fr1, fl2 + fr2, mtx, mty, mtz


@njit(cache=True, inline="always")
def wind_E(alt: float, u: np.ndarray, noise: np.ndarray, p: np.ndarray) -> tuple[float, float, float]:
    """The wind (m/s, earth frame): the vehicle file's profile (:func:`wind_model_E`), the
    wind input ``u[3:6]`` and the turbulence velocities (noise columns 10-12), the latter
    faded out linearly above ``turb_top``.

    The turbulence is full up to ``turb_top`` and falls linearly to zero at twice that
    altitude; it is off when ``turb_top <= 0`` or the wind switch is off.

    Parameters
    ----------
    alt : float
        Altitude ``z_E``, m.
    u : numpy.ndarray
        Input vector, shape (9,); ``u[3:6]`` is the wind input, m/s, earth frame.
    noise : numpy.ndarray
        Held noise row, shape (:data:`N_NOISE`,); columns 10-12 are the turbulence
        velocities, m/s, earth frame.
    p : numpy.ndarray
        Parameters from :func:`launchctl.vehicle.packing.pack_params`.

    Returns
    -------
    w_x, w_y, w_z : float
        Total wind velocity in the earth frame, m/s.
    """
    wx_e, wy_e, wz_e = wind_model_E(alt, p)
    ft = p[P_SW_WIND] * min(1.0, max(0.0, 2.0 - alt / p[P_TURBULENCE_TOP_ALTITUDE_M])) if p[P_TURBULENCE_TOP_ALTITUDE_M] > 0.0 else 0.0
    return wx_e + (u[3] + ft * noise[10]), wy_e + (u[4] + ft * noise[11]), wz_e + (u[5] + ft * noise[12])


@njit(cache=True, inline="always")
def air_velocity_B(x: np.ndarray, wx_e: float, wy_e: float, wz_e: float,
                   c: tuple[float, float, float, float, float, float, float, float, float]
                   ) -> tuple[float, float, float]:
    """The air-relative velocity in body axes, ``v_air_B = dcm_EB^T (v_E - wind_E)`` (m/s).

    Parameters
    ----------
    x : numpy.ndarray
        State; the earth velocity ``x[3:6]``, m/s, is read.
    wx_e, wy_e, wz_e : float
        Wind velocity in the earth frame, m/s.
    c : tuple of float
        The nine elements of ``dcm_EB``, row-major (:func:`~launchctl.core.frames.dcm_eb_elements`).

    Returns
    -------
    v_x, v_y, v_z : float
        Air-relative velocity in the body frame, m/s.
    """
    vax = x[3] - wx_e
    vay = x[4] - wy_e
    vaz = x[5] - wz_e
    return (c[0] * vax + c[3] * vay + c[6] * vaz, c[1] * vax + c[4] * vay + c[7] * vaz,
            c[2] * vax + c[5] * vay + c[8] * vaz)


@njit(cache=True, inline="always")
def aerodynamics(vbx: float, vby: float, vbz: float, vair: float, mach: float, qbar: float, zcg: float,
                 noise: np.ndarray, p: np.ndarray, breaks: np.ndarray, coefs: np.ndarray) -> tuple[
                     float, float, float, float, float, float, float, float, float, float, float, float, float,
                     float, float, float]:
    """Model 4, the aerodynamic forces and moment (Eqs. 7-14) and the transonic buffet.

    Returns ``(alpha, C_L, C_D, lift, drag, x_cp, arm, L_x, L_y, L_z, F_x, F_y, F_z, M_x,
    M_y, M_z)``: the angle of attack (rad), coefficients, lift and drag (N), the CoP
    station and arm (m), the lift ``L_B`` and the aerodynamic force ``F_B`` (N, body
    axes) and the moment ``r_cp_B x F_B`` (N m) with ``r_cp_B = (0, 0, arm)``.

    Parameters
    ----------
    vbx, vby, vbz : float
        Air-relative velocity in the body frame, m/s.
    vair : float
        Airspeed (the norm of that velocity), m/s; below 1e-9 only the buffet acts.
    mach : float
        Mach number.
    qbar : float
        Dynamic pressure, Pa.
    zcg : float
        CG station, m from the base.
    noise : numpy.ndarray
        Held noise row, shape (:data:`N_NOISE`,); columns 0-2 (C_L, C_D, CoP arm) and
        8-9 (buffet) are read.
    p : numpy.ndarray
        Parameters from :func:`launchctl.vehicle.packing.pack_params`.
    breaks, coefs : numpy.ndarray
        Mach splines from :func:`launchctl.vehicle.packing.aero_spline`.

    Returns
    -------
    tuple of float
        The 16 values listed above; ``lift`` includes the buffet force.
    """
    fax = 0.0
    fay = 0.0
    faz = 0.0
    alpha = 0.0
    lift = 0.0
    drag = 0.0
    cl = 0.0
    cd = 0.0
    xcp = spline_eval(breaks, coefs, 2, mach) + p[P_COP_SHIFT_M]
    arm = xcp - zcg
    lbx = 0.0
    lby = 0.0
    lbz = 0.0
    fluct = p[P_SW_AERO] * math.exp(-((mach - 1.0) / p[P_MACH_SPREAD]) ** 2)  # Eq. 12
    if vair > 1e-9:
        ux, uy, uz = vbx / vair, vby / vair, vbz / vair
        cz = uz
        if cz > 1.0:
            cz = 1.0
        elif cz < -1.0:
            cz = -1.0
        alpha = math.acos(cz)
        sa = math.sin(alpha)
        # Eq. 11a uses alpha for alpha <= 90 deg; beyond, the mirror angle pi - alpha, so
        # that the lift of a body flying tail-first vanishes at 180 deg instead of jumping
        # (the paper's Eq. 11 is "inaccurate when alpha is large", its section 4).
        a_lift = alpha if alpha <= 0.5 * math.pi else math.pi - alpha
        # a_lift / sin(alpha) -> 1 as alpha -> 0 or pi: the lift is smooth through both
        if alpha < 1e-4:
            a_over_s = 1.0 + alpha * alpha / 6.0
        elif math.pi - alpha < 1e-4:
            a_over_s = 1.0 + a_lift * a_lift / 6.0
        else:
            a_over_s = a_lift / sa
        cla = spline_eval(breaks, coefs, 0, mach) * p[P_CL_ALPHA_SCALE]
        cd0 = spline_eval(breaks, coefs, 1, mach) * p[P_CD0_SCALE]
        bshape = spline_eval(breaks, coefs, 3, mach)
        cl = cla * a_lift * (1.0 + p[P_LIFT_FRACTION] * fluct * noise[0])                 # Eqs. 11a, 13a
        cd = (cd0 + p[P_DRAG_ALPHA_K1] * alpha ** p[P_DRAG_ALPHA_K2]) * (1.0 + p[P_DRAG_FRACTION] * fluct * noise[1])  # 11b, 13b
        xcp = xcp * (1.0 + alpha) ** bshape                                          # 11c (our reading)
        arm = (xcp - zcg) * (1.0 + p[P_COP_FRACTION] * fluct * noise[2])                # 13c
        lift = qbar * p[P_REFERENCE_AREA_M2] * cl                                                  # 10a
        drag = qbar * p[P_REFERENCE_AREA_M2] * cd                                                  # 10b
        # lift along the body axis' component normal to V (Eq. 8): c - (c.u) u, norm sin(alpha)
        lmag = qbar * p[P_REFERENCE_AREA_M2] * cla * a_over_s * (1.0 + p[P_LIFT_FRACTION] * fluct * noise[0])
        lbx = -uz * ux * lmag
        lby = -uz * uy * lmag
        lbz = (1.0 - uz * uz) * lmag
        fax = lbx - drag * ux                                                         # Eq. 7
        fay = lby - drag * uy
        faz = lbz - drag * uz
    # transonic buffet: a zero-mean transverse force at the CoP, even at alpha = 0
    # (our addition; Eq. 12 shape, sigma = buffet_cn q S at Ma = 1), counted as lift
    bfx = qbar * p[P_REFERENCE_AREA_M2] * p[P_BUFFET_CN] * fluct * noise[8]
    bfy = qbar * p[P_REFERENCE_AREA_M2] * p[P_BUFFET_CN] * fluct * noise[9]
    lbx += bfx
    lby += bfy
    fax += bfx
    fay += bfy
    lift = math.sqrt(lbx * lbx + lby * lby + lbz * lbz)
    return alpha, cl, cd, lift, drag, xcp, arm, lbx, lby, lbz, fax, fay, faz, -arm * fay, arm * fax, 0.0


@njit(cache=True, inline="always")
def translational_accel_E(c: tuple[float, float, float, float, float, float, float, float, float],
                          fbx: float, fby: float, fbz: float, m: float, g: float) -> tuple[float, float, float]:
    """Eq. 3 in the earth frame: ``dcm_EB F_B / m`` with gravity along -Z (m/s^2).

    Parameters
    ----------
    c : tuple of float
        The nine elements of ``dcm_EB``, row-major.
    fbx, fby, fbz : float
        Total external force (thrust and aerodynamics) in the body frame, N.
    m : float
        Mass, kg.
    g : float
        Gravitational acceleration, m/s^2.

    Returns
    -------
    a_x, a_y, a_z : float
        Acceleration ``dv_E/dt`` in the earth frame, m/s^2.
    """
    return ((c[0] * fbx + c[1] * fby + c[2] * fbz) / m, (c[3] * fbx + c[4] * fby + c[5] * fbz) / m,
            (c[6] * fbx + c[7] * fby + c[8] * fbz) / m - g)


@njit(cache=True, inline="always")
def quaternion_rates(q0: float, q1: float, q2: float, q3: float, wx: float, wy: float,
                     wz: float) -> tuple[float, float, float, float]:
    """Eq. 35: ``dq_EB/dt = 1/2 q_EB (x) [0, omega_B]`` (same as frames.quat_derivative).

    Parameters
    ----------
    q0, q1, q2, q3 : float
        Quaternion ``q_EB``, scalar first.
    wx, wy, wz : float
        Body rates ``omega_B``, rad/s.

    Returns
    -------
    tuple of float
        ``dq_EB/dt`` (4 components), 1/s.
    """
    return (0.5 * (-q1 * wx - q2 * wy - q3 * wz), 0.5 * (q0 * wx + q2 * wz - q3 * wy),
            0.5 * (q0 * wy - q1 * wz + q3 * wx), 0.5 * (q0 * wz + q1 * wy - q2 * wx))


@njit(cache=True, inline="always")
def body_rate_rates(wx: float, wy: float, wz: float, mx: float, my: float, mz: float, js: float,
                    jzz: float) -> tuple[float, float, float]:
    """Eq. 6 with ``J = diag(J_s, J_s, J_zz)`` (kg m^2): ``d omega_B/dt`` (rad/s^2) from the
    body moments (N m).

    Parameters
    ----------
    wx, wy, wz : float
        Body rates ``omega_B``, rad/s.
    mx, my, mz : float
        Total moment about the CG in the body frame, N m.
    js : float
        Transverse moment of inertia ``J_s`` (about body x and y), kg m^2.
    jzz : float
        Roll moment of inertia ``J_zz`` (about the long axis z), kg m^2.

    Returns
    -------
    tuple of float
        ``d omega_B/dt`` (3 components), rad/s^2.
    """
    return (mx - wy * wz * (jzz - js)) / js, (my - wx * wz * (js - jzz)) / js, mz / jzz


@njit(cache=True, inline="always")
def servo_rates(x: np.ndarray, u: np.ndarray, p: np.ndarray) -> tuple[float, float, float]:
    """Eqs. 30-31 as a rate-limited, saturated first-order servo per nozzle angle (rad/s):
    xi from ``xi_cmd``, zeta_L and zeta_R from ``zeta_cmd +- zeta_diff / 2``.

    Each command is saturated to ``+-P_MAX_DEFLECTION_RAD`` (rad); the rate ``P_SERVO_BANDWIDTH_RAD_S (cmd - angle)``
    (``P_SERVO_BANDWIDTH_RAD_S``, rad/s, the servo bandwidth) is limited to ``+-P_MAX_RATE_RAD_S`` (rad/s).

    Parameters
    ----------
    x : numpy.ndarray
        State; the servo angles ``x[13:16]`` (xi, zeta_L, zeta_R), rad, are read.
    u : numpy.ndarray
        Input vector, shape (9,); the commands ``u[0:3]`` (xi_cmd, zeta_cmd, zeta_diff),
        rad, are read.
    p : numpy.ndarray
        Parameters from :func:`launchctl.vehicle.packing.pack_params`.

    Returns
    -------
    tuple of float
        Rates of xi, zeta_L, zeta_R, rad/s.
    """
    dmax = p[P_MAX_DEFLECTION_RAD]
    rate = p[P_MAX_RATE_RAD_S]
    wa = p[P_SERVO_BANDWIDTH_RAD_S]
    dsr0 = min(max(u[0], -dmax), dmax)
    dsr1 = min(max(u[1] + 0.5 * u[2], -dmax), dmax)
    dsr2 = min(max(u[1] - 0.5 * u[2], -dmax), dmax)
    return (min(max(wa * (dsr0 - x[13]), -rate), rate), min(max(wa * (dsr1 - x[14]), -rate), rate),
            min(max(wa * (dsr2 - x[15]), -rate), rate))


@njit(cache=True, inline="always")
def ext_row(t: float, p: np.ndarray) -> tuple[int, float]:
    """Where time ``t`` (s; the frozen time ``P_FROZEN_MASS_TIME_S`` when it is set) falls in the
    structural table: ``(index of its first value in p, weight of the next row)``, linear
    between rows, the end rows held.

    Parameters
    ----------
    t : float
        Time since liftoff, s.
    p : numpy.ndarray
        Parameters extended with the structural table (``P_EXT_ROWS`` >= 2 rows of
        :data:`EXT_COLS` values every ``P_EXT_DT_S`` s).

    Returns
    -------
    b : int
        Index in ``p`` of the first value of the row at or before ``t``.
    w : float
        Interpolation weight of the next row, in [0, 1].
    """
    if p[P_FROZEN_MASS_TIME_S] >= 0.0:
        t = p[P_FROZEN_MASS_TIME_S]
    n = int(p[P_EXT_ROWS])
    u = t / p[P_EXT_DT_S]
    if u <= 0.0:
        i = 0
        w = 0.0
    elif u >= n - 1:
        i = n - 2
        w = 1.0
    else:
        i = int(u)
        w = u - i
    return N_PARAMS + i * EXT_COLS, w


@njit(cache=True, inline="always")
def ext_at(p: np.ndarray, b: int, w: float, col: int) -> float:
    """Column ``col`` of the structural table at the place ``(b, w)`` of :func:`ext_row`.

    Parameters
    ----------
    p : numpy.ndarray
        Parameters extended with the structural table.
    b : int
        Index of the row's first value in ``p`` (from :func:`ext_row`).
    w : float
        Weight of the next row (from :func:`ext_row`).
    col : int
        Column, an ``E_*`` offset (below :data:`EXT_COLS`).

    Returns
    -------
    float
        The linearly interpolated value, in that column's unit (kg, m, rad/s, ...).
    """
    return (1.0 - w) * p[b + col] + w * p[b + EXT_COLS + col]


@njit(cache=True, inline="always")
def has_structure(x: np.ndarray, p: np.ndarray) -> bool:
    """True when the state carries the slosh and bending states and either is switched on.

    Parameters
    ----------
    x : numpy.ndarray
        State vector, shape (16,) or (:data:`N_STATE_EXT`,).
    p : numpy.ndarray
        Parameters, possibly extended with the structural table.

    Returns
    -------
    bool
        ``x`` has :data:`N_STATE_EXT` entries, ``p`` the structural table, and
        ``P_SW_SLOSH`` or ``P_SW_FLEX`` is positive.
    """
    return x.shape[0] >= N_STATE_EXT and p.shape[0] > N_PARAMS and (p[P_SW_SLOSH] > 0.0 or p[P_SW_FLEX] > 0.0)


@njit(cache=True)
def _bending_rates(x: np.ndarray, p: np.ndarray, b: int, w: float, ftx: float, fty: float, ftz: float,
                   xdot: np.ndarray) -> tuple[float, float]:
    """The bending part of :func:`structure_rates`: writes the modal derivatives
    ``xdot[X_FLEX:N_STATE_EXT]`` (zero with bending off) and returns the follower force
    ``(dF_x, dF_y)`` (N, body axes) of the thrust ``ft*`` on the bent nozzle mount."""
    if p[P_SW_FLEX] <= 0.0:
        for j in range(X_FLEX, N_STATE_EXT):
            xdot[j] = 0.0
        return 0.0, 0.0
    nm = int(p[P_N_MODES])
    sx = 0.0
    sy = 0.0
    for i in range(nm):
        sg = ext_at(p, b, w, E_MODE_SIG_G + i)
        sx += sg * x[X_FLEX + i]
        sy += sg * x[X_FLEX + MAX_MODES + i]
    dfx = ftz * sx
    dfy = ftz * sy
    gx = ftx + dfx
    gy = fty + dfy
    zt = p[P_FLEX_DAMPING_RATIO]
    for i in range(MAX_MODES):
        om = ext_at(p, b, w, E_MODE_OMEGA + i) if i < nm else 0.0  # the same mode in both planes
        phg = ext_at(p, b, w, E_MODE_PHI_G + i) if i < nm else 0.0
        for a in range(2):
            j = a * MAX_MODES + i
            xdot[X_FLEX + j] = x[X_FLEX_RATE + j]
            if i < nm:
                xdot[X_FLEX_RATE + j] = (-2.0 * zt * om * x[X_FLEX_RATE + j] - om * om * x[X_FLEX + j]
                                         + phg * (gx if a == 0 else gy))
            else:
                xdot[X_FLEX_RATE + j] = 0.0
    return dfx, dfy


@njit(cache=True)
def _slosh_loads(x: np.ndarray, p: np.ndarray, b: int, w: float, m: float, zcg: float, js: float,
                 f_ax: float, fa: float, fbx: float, fby: float, mx: float,
                 my: float) -> tuple[float, float, float, float, float, float, float, float, float, float, float]:
    """The slosh loads of :func:`structure_rates` on the rigid part: its mass, CG station
    and inertia at rest (the vehicle without the four pendulums), the pendulums' forces
    ``fs*`` on it (N, body axes) and the moments ``m*`` (N m, the external ones ``mx, my``
    moved to the rigid part's CG, plus the pendulums'), given the external force ``fb*``
    (the follower force included). Returns ``(m_rig, z_rig, js_rig, fsx, fsy, mx, my,
    l_0, l_1, hinge_0, hinge_1)``."""
    zt = p[P_SLOSH_DAMPING_RATIO]
    mk0 = ext_at(p, b, w, E_SLOSH_M)
    mk1 = ext_at(p, b, w, 3 + E_SLOSH_M)
    lk0 = ext_at(p, b, w, E_SLOSH_L)
    lk1 = ext_at(p, b, w, 3 + E_SLOSH_L)
    hk0 = ext_at(p, b, w, E_SLOSH_HINGE)
    hk1 = ext_at(p, b, w, 3 + E_SLOSH_HINGE)
    m_rig = m - mk0 - mk1
    z_rig = (m * zcg - mk0 * (hk0 - lk0) - mk1 * (hk1 - lk1)) / m_rig
    js_rig = (js - m_rig * (z_rig - zcg) ** 2 - mk0 * (hk0 - lk0 - zcg) ** 2
              - mk1 * (hk1 - lk1 - zcg) ** 2)
    d = zcg - z_rig  # the external moments about the rigid part's CG
    mx -= d * fby
    my += d * fbx
    fsx = 0.0
    fsy = 0.0
    for k in range(2):
        mk = mk0 if k == 0 else mk1
        lk = lk0 if k == 0 else lk1
        r_h = (hk0 if k == 0 else hk1) - z_rig
        r_m = r_h - lk
        om = math.sqrt(fa / lk)
        for a in range(2):
            j = 2 * k + a
            f_rod = mk * f_ax * math.sin(x[X_SLOSH + j])
            f_dash = 2.0 * zt * om * lk * mk * x[X_SLOSH_RATE + j]
            if a == 0:
                fsx += f_rod + f_dash
                my += r_h * f_rod + r_m * f_dash
            else:
                fsy += f_rod + f_dash
                mx -= r_h * f_rod + r_m * f_dash
    return m_rig, z_rig, js_rig, fsx, fsy, mx, my, lk0, lk1, hk0, hk1


@njit(cache=True)
def _slosh_rates(x: np.ndarray, p: np.ndarray, b: int, w: float, m: float, zcg: float, js: float, jzz: float,
                 fbx: float, fby: float, fbz: float, mx: float, my: float, mz: float,
                 xdot: np.ndarray) -> tuple[float, float, float]:
    """The slosh part of :func:`structure_rates` (slosh on): the rigid part's angular
    acceleration (returned) under the loads of :func:`_slosh_loads`, and the pendulum
    derivatives ``xdot[X_SLOSH:X_FLEX]``: each swings in the specific force of its hinge
    (the rigid part's, with the rotation terms). ``fb*``: the external force, the
    follower force included (N, body axes); ``m*``: the external moment (N m)."""
    wx, wy, wz = x[10], x[11], x[12]
    f_ax = fbz / m
    fa = max(f_ax, 1e-3)
    zt = p[P_SLOSH_DAMPING_RATIO]
    m_rig, z_rig, js_rig, fsx, fsy, mx, my, lk0, lk1, hk0, hk1 = _slosh_loads(
        x, p, b, w, m, zcg, js, f_ax, fa, fbx, fby, mx, my)
    w0, w1, w2 = body_rate_rates(wx, wy, wz, mx, my, mz, js_rig, jzz)
    frx = (fbx + fsx) / m_rig
    fry = (fby + fsy) / m_rig
    for k in range(2):
        lk = lk0 if k == 0 else lk1
        r_h = (hk0 if k == 0 else hk1) - z_rig
        om = math.sqrt(fa / lk)
        fpx = frx + w1 * r_h + wx * wz * r_h
        fpy = fry - w0 * r_h + wy * wz * r_h
        fpa = f_ax - r_h * (wx * wx + wy * wy)
        for a in range(2):
            j = 2 * k + a
            xdot[X_SLOSH + j] = x[X_SLOSH_RATE + j]
            # the angle is measured in the body frame: its angular acceleration (the tilt
            # toward +x is a rotation about +y, toward +y one about -x) enters as the Euler term
            xdot[X_SLOSH_RATE + j] = (pendulum_accel(x[X_SLOSH + j], x[X_SLOSH_RATE + j], fpa,
                                                     fpx if a == 0 else fpy, lk, zt, om)
                                      + (w1 if a == 0 else -w0))
    return w0, w1, w2


@njit(cache=True)
def structure_rates(t: float, x: np.ndarray, m: float, zcg: float, js: float, jzz: float, ftx: float,
                    fty: float, ftz: float, fbx: float, fby: float, fbz: float, mx: float, my: float,
                    mz: float, p: np.ndarray, xdot: np.ndarray) -> tuple[float, float, float, float, float]:
    """Model 5b, slosh and bending (issue 17, ``docs/model.md``): writes the derivatives of
    the 20 structural states into ``xdot[16:36]`` and returns ``(dF_x, dF_y, domega_B)``:
    the thrust follower force of the bent nozzle mount (N, body axes, added to the
    external force) and the rigid part's angular acceleration (rad/s^2, replacing Eq. 6).

    Inputs: mass, CG station and inertia of the whole vehicle (kg, m, kg m^2); the thrust
    force ``ft*`` and the whole external force ``fb*`` (N, body axes); the external
    moment about the CG (N m, body axes).

    **Bending** (mass-normalized free-free modes along body x and along body y): the
    lateral force at the gimbal (station 0), the nozzle force plus the follower force
    ``T sigma_g . eta`` (the thrust stays on the local axis of the bent mount), drives
    each mode through its displacement there:
    ``eta'' + 2 zeta w eta' + w^2 eta = phi_g F_lat``. The follower force also acts on the
    rigid body. **Slosh**: the vehicle without the slosh masses (the rigid part, its
    mass, CG and inertia at rest from the table) carries four pendulums (two tanks, two
    planes). A pendulum of mass m_k and length L_k pulls its hinge with
    ``m_k f_ax sin(theta)`` toward its mass and its damper with ``2 zeta w L_k m_k theta'``
    at the mass's station; it swings in the specific force of its hinge (the rigid
    part's, with the rotation terms; the pendulum angle is measured from the body axis, so
    the body's angular acceleration enters its equation too). The translational motion (of the vehicle's CG,
    slosh masses included) is Eq. 3 unchanged: the slosh forces are internal.

    Parameters
    ----------
    t : float
        Time since liftoff, s (selects the structural table row).
    x : numpy.ndarray
        Extended state, shape (:data:`N_STATE_EXT`,).
    m : float
        Mass of the whole vehicle, kg.
    zcg : float
        CG station, m from the base.
    js, jzz : float
        Transverse and roll moments of inertia, kg m^2.
    ftx, fty, ftz : float
        Thrust force, N, body axes.
    fbx, fby, fbz : float
        Total external force (thrust and aerodynamics), N, body axes.
    mx, my, mz : float
        Total external moment about the CG, N m, body axes.
    p : numpy.ndarray
        Parameters extended with the structural table.
    xdot : numpy.ndarray
        State derivative, shape (:data:`N_STATE_EXT`,); ``xdot[16:36]`` is written.

    Returns
    -------
    tuple of float
        ``(dF_x, dF_y, domega_x, domega_y, domega_z)``: the follower force, N, body axes
        (zero with bending off), and the body angular acceleration, rad/s^2.
    """
    b, w = ext_row(t, p)
    dfx, dfy = _bending_rates(x, p, b, w, ftx, fty, ftz, xdot)
    if p[P_SW_FLEX] > 0.0:
        mx += zcg * dfy  # the follower force at the gimbal, r = (0, 0, -zcg)
        my -= zcg * dfx
    if p[P_SW_SLOSH] > 0.0:
        w0, w1, w2 = _slosh_rates(x, p, b, w, m, zcg, js, jzz, fbx + dfx, fby + dfy, fbz, mx, my, mz, xdot)
    else:
        w0, w1, w2 = body_rate_rates(x[10], x[11], x[12], mx, my, mz, js, jzz)
        for j in range(X_SLOSH, X_FLEX):
            xdot[j] = 0.0
    return dfx, dfy, w0, w1, w2


@njit(cache=True)
def imu_flex_rotation(t: float, x: np.ndarray, p: np.ndarray) -> tuple[float, float, float, float]:
    """The bending seen at the IMU station: the local rotation of the structure about body
    x and y (rad) and its rate (rad/s). A deflection along +x tilts the local axis toward
    +x, a rotation about +y; along +y, a rotation about -x. Zero when bending is off.

    Parameters
    ----------
    t : float
        Time since liftoff, s (selects the structural table row).
    x, p
        As in :func:`has_structure`.

    Returns
    -------
    a_x, a_y : float
        Local rotation of the structure at the IMU about body x and y, rad.
    r_x, r_y : float
        Its rates about body x and y, rad/s.
    """
    if not has_structure(x, p) or p[P_SW_FLEX] <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    b, w = ext_row(t, p)
    ax = 0.0
    ay = 0.0
    rx = 0.0
    ry = 0.0
    for i in range(int(p[P_N_MODES])):
        s = ext_at(p, b, w, E_MODE_SIG_IMU + i)
        ay += s * x[X_FLEX + i]
        ry += s * x[X_FLEX_RATE + i]
        ax -= s * x[X_FLEX + MAX_MODES + i]
        rx -= s * x[X_FLEX_RATE + MAX_MODES + i]
    return ax, ay, rx, ry


@njit(cache=True)
def eom(t: float, x: np.ndarray, u: np.ndarray, p: np.ndarray, breaks: np.ndarray,
        coefs: np.ndarray, noise: np.ndarray, xdot: np.ndarray, aux: np.ndarray) -> None:
    """State derivative of the first stage; fills ``xdot`` (16) and ``aux`` (N_AUX).

    Parameters
    ----------
    t : float
        Time since liftoff, s.
    x : numpy.ndarray (16)
        State, see module docstring.
    u : numpy.ndarray (9)
        Nozzle commands (rad), wind in the earth frame (m/s), body torque (N m).
    p : numpy.ndarray
        Parameters from :func:`launchctl.vehicle.packing.pack_params`.
    breaks, coefs : numpy.ndarray
        Aerodynamic splines from :func:`launchctl.vehicle.packing.aero_spline`.
    noise : numpy.ndarray (18)
        Held samples: ten standard normals scaled here by the disturbance magnitudes
        and the switches in ``p``, then three turbulence velocities (m/s); the last five
        columns (the Dryden filter's inputs, :func:`turbulence_update`) are not read here.
    xdot, aux : numpy.ndarray
        Outputs.
    """
    # --- 1. atmosphere and gravity --------------------------------------------------
    alt = x[2]
    _, _, rho, a_sound = us76(alt)
    g = gravity(alt, p[P_G_SL_MPS2], p[P_EARTH_RADIUS_M])
    # --- 2. mass balance --------------------------------------------------------------
    m, zcg, js, jzz, mf, mo = mass_properties(t, p)
    # --- attitude: the unit quaternion and dcm_EB (scalar code: no allocation) -----------
    q0, q1, q2, q3 = unit_quaternion(x)
    c = dcm_eb_elements(q0, q1, q2, q3)
    # --- 3. propulsion (Eqs. 15-20, 32) -----------------------------------------------
    t_l, t_r, xi, zl, zr, ftx, fty, ftz, mtx, mty, mtz = propulsion(t, rho, zcg, x, noise, p)
    # --- 4. wind and aerodynamics (Eqs. 7-14) on the air-relative velocity ---------------
    wx_e, wy_e, wz_e = wind_E(alt, u, noise, p)
    vbx, vby, vbz = air_velocity_B(x, wx_e, wy_e, wz_e, c)
    vair = math.sqrt(vbx * vbx + vby * vby + vbz * vbz)
    mach = vair / a_sound
    qbar = 0.5 * rho * vair * vair
    (alpha, cl, cd, lift, drag, xcp, arm, lbx, lby, lbz, fax, fay, faz, max_, may,
     maz) = aerodynamics(vbx, vby, vbz, vair, mach, qbar, zcg, noise, p, breaks, coefs)
    # --- 5. accelerations -------------------------------------------------------------
    fbx = ftx + fax
    fby = fty + fay
    fbz = ftz + faz
    if has_structure(x, p):  # 5b. slosh and bending (issue 17), only when switched on
        if xdot.shape[0] < N_STATE_EXT:
            raise ValueError("eom: xdot must hold the 36 derivatives of a state with slosh or bending")
        dfx, dfy, xdot[10], xdot[11], xdot[12] = structure_rates(
            t, x, m, zcg, js, jzz, ftx, fty, ftz, fbx, fby, fbz, mtx + max_ + u[6], mty + may + u[7],
            mtz + maz + u[8], p, xdot)
        fbx += dfx
        fby += dfy
    else:
        xdot[10], xdot[11], xdot[12] = body_rate_rates(x[10], x[11], x[12], mtx + max_ + u[6], mty + may + u[7],
                                                       mtz + maz + u[8], js, jzz)
    xdot[0] = x[3]
    xdot[1] = x[4]
    xdot[2] = x[5]
    xdot[3], xdot[4], xdot[5] = translational_accel_E(c, fbx, fby, fbz, m, g)
    xdot[6], xdot[7], xdot[8], xdot[9] = quaternion_rates(q0, q1, q2, q3, x[10], x[11], x[12])
    xdot[13], xdot[14], xdot[15] = servo_rates(x, u, p)

    # --- derived quantities ---------------------------------------------------------------
    aux[A_ALPHA_RAD] = alpha
    aux[A_MACH] = mach
    aux[A_DYNAMIC_PRESSURE_PA] = qbar
    aux[A_AIRSPEED_MPS] = vair
    aux[A_DENSITY_KGPM3] = rho
    aux[A_SPEED_OF_SOUND_MPS] = a_sound
    aux[A_GRAVITY_MPS2] = g
    aux[A_LIFT_N] = lift
    aux[A_DRAG_N] = drag
    aux[A_CL] = cl
    aux[A_CD] = cd
    aux[A_THRUST_L_N] = t_l
    aux[A_THRUST_R_N] = t_r
    aux[A_THRUST_N] = math.sqrt(ftx * ftx + fty * fty + ftz * ftz)
    aux[A_MASS_KG] = m
    aux[A_CG_M] = zcg
    aux[A_J_S_KGM2] = js
    aux[A_J_ZZ_KGM2] = jzz
    aux[A_COP_STATION_M] = xcp
    aux[A_COP_ARM_M] = arm
    aux[A_M_AERO_X_B] = max_
    aux[A_M_AERO_Y_B] = may
    aux[A_M_AERO_Z_B] = maz
    aux[A_M_THRUST_X_B] = mtx
    aux[A_M_THRUST_Y_B] = mty
    aux[A_M_THRUST_Z_B] = mtz
    aux[A_XI_ACT_RAD] = xi
    aux[A_ZETA_L_ACT_RAD] = zl
    aux[A_ZETA_R_ACT_RAD] = zr
    aux[A_LIFT_X_E] = c[0] * lbx + c[1] * lby + c[2] * lbz
    aux[A_LIFT_Y_E] = c[3] * lbx + c[4] * lby + c[5] * lbz
    aux[A_LIFT_Z_E] = c[6] * lbx + c[7] * lby + c[8] * lbz
    dbx, dby, dbz = fax - lbx, fay - lby, faz - lbz
    aux[A_DRAG_X_E] = c[0] * dbx + c[1] * dby + c[2] * dbz
    aux[A_DRAG_Y_E] = c[3] * dbx + c[4] * dby + c[5] * dbz
    aux[A_DRAG_Z_E] = c[6] * dbx + c[7] * dby + c[8] * dbz
    aux[A_SPECIFIC_FORCE_X_B] = fbx / m
    aux[A_SPECIFIC_FORCE_Y_B] = fby / m
    aux[A_SPECIFIC_FORCE_Z_B] = fbz / m
    aux[A_FUEL_MASS_KG] = mf
    aux[A_OXIDIZER_MASS_KG] = mo
    aux[A_WIND_X_E] = wx_e
    aux[A_WIND_Y_E] = wy_e
    aux[A_WIND_Z_E] = wz_e

"""Issue 4: the frozen-time linear models along the gravity turn, proven right.

Every asserted number comes from a reference that does not share the code under test
(``launchctl.linear.linearize``): a hand-derived pitch-plane model built from the vehicle's
tables (with the derivation next to it), python-control's own linearization of the
16-state nonlinear plant, a central difference of the equations of motion on the
16-state (quaternion) form, and the nonlinear simulator itself.

Run with ``-s`` to see the tables (hand-model errors, step-size study, ...).

Notation: ``M_alpha`` = aerodynamic moment derivative / J_s (1/s^2, positive = the
unstable vehicle of the paper), ``M_delta`` = nozzle moment derivative / J_s (1/s^2),
``Z_alpha/V`` = derivative of the flight-path-angle rate with respect to the body
attitude (1/s). The pitch plane is the Y-Z earth plane, the body rotation in it is
about body x (``dth_x``, the Phi / xi loop), out of it about body y (``dth_y``, the
Theta / zeta loop); body z is the long axis (roll, ``dth_z``, the Psi / zeta_diff loop).
"""

from __future__ import annotations

import io
import json
import math
import zipfile

import control as ct
import numpy as np
import pytest

from launchctl.core import model as M
from launchctl.core.atmosphere import us76
from launchctl.core.frames import dcm_eb_from_quat, euler_from_quat, quat_multiply
from launchctl.errors import ConfigError, TrimError
from launchctl.flight.sim import initial_state, simulate
from launchctl.linear.linearize import (
    DEFAULT_REL_STEP,
    LIN_INPUTS,
    LIN_OUTPUTS,
    LIN_STATES,
    STEP_SCALE,
    LinearPath,
    LinearSlice,
    linearize_at,
    linearize_path,
    trim,
)
from launchctl.linear.pcontrol import channel_plant, plant_nlsys, siso, slice_statespace
from launchctl.vehicle.config import load_vehicle
from launchctl.vehicle.packing import aero_spline, pack_params

S = {n: i for i, n in enumerate(LIN_STATES)}   # linear state index by name
U = {n: i for i, n in enumerate(LIN_INPUTS)}   # input index by name

ATMOSPHERE_Q_MIN_PA = 50.0      # "in the atmosphere": dynamic pressure above this ...
ATMOSPHERE_TOP_M = 85_000.0     # ... and below the top of the US76 model (density 0 above)
SMALL_ALPHA_RAD = math.radians(0.35)  # where the small-alpha formulas hold to 1 %
POLE_Q_MIN_PA = 12_000.0        # where the 2-pole hand model gives the aero pole to 2 %


# --------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="module")
def path():
    """The default path: 51 slices (every 5 s from 5 s, plus Ma = 1, max q, burnout)."""
    return linearize_path()


@pytest.fixture(scope="module")
def maxq(path):
    return max(path.slices, key=lambda s: s.data["dynamic_pressure_Pa"])


@pytest.fixture(scope="module")
def hand(vehicle, path):
    """Hand model of every slice, keyed by the slice's time."""
    return {s.data["t_s"]: _hand_model(vehicle, s) for s in path.slices}


def _in_atmosphere(h: dict) -> bool:
    return h["qbar"] > ATMOSPHERE_Q_MIN_PA and h["alt"] < ATMOSPHERE_TOP_M


def _hand_model(vehicle, sl: LinearSlice) -> dict[str, float]:
    """Rigid-body pitch-plane model of one slice, from the vehicle tables only.

    Operating point: the slice's state ``x0`` (position, velocity, attitude) and its
    flight time t (mass and thrust frozen there). Nothing is read from the linear model.

    * Air data: no wind, so V = |v_E|; US76 density and speed of sound at the altitude;
      Ma = V / a, qbar = rho V^2 / 2.
    * alpha = angle between v_E and the body long axis z_B = C_EB[:, 2] (Eq. 14).
    * Mass properties (Eqs. 21-28) from ``mass_properties`` at t; thrust (Eq. 18) from
      ``thrust_total`` at the slice's density, frozen time.
    * Aero tables (Fig. 2 substitutes) with ``spline_eval`` on ``aero_spline(vehicle)``:
      C_L_alpha(Ma), C_D0(Ma), x_cp(Ma) (CoP station at alpha = 0), b(Ma).

    Pitch moment (body x): the aerodynamic force normal to the body axis is
    N = qbar S C_N with C_N = C_L cos a + C_D sin a (lift is normal to V, drag along
    -V; both projected on the normal to the body axis), C_L = C_L_alpha a (Eq. 11a),
    C_D = C_D0 + k1 a^k2 (Eq. 11b as corrected), acting at the CoP station
    x_cp(Ma) (1 + a)^b (Eq. 11c), i.e. with the arm l = x_cp (1 + a)^b - z_cg ahead of
    the CG (model notes: arm positive toward the nose = destabilizing). M = N l.
    A body rotation dth_x in the pitch plane changes a one for one (the cross-flow is
    along body y) and leaves V, Ma and qbar alone; thrust is body-fixed, so

        M_alpha = qbar S (C_N' l + C_N l') / J_s,
        C_N' = C_L_alpha (cos a - a sin a) + k1 k2 a^(k2-1) sin a + C_D cos a,
        l'   = x_cp b (1 + a)^(b-1),

    which at a = 0 is the textbook qbar S (C_L_alpha + C_D0) l_cp / J_s.
    Out of plane (dth_y) the total a changes only to second order: the normal force
    (magnitude N, along the cross-flow) turns by dth_y cos a / sin a, giving
    M_alpha_y = qbar S C_N l / tan(a) / J_s (same limit at a = 0).

    M_delta: nozzle xi tilts both thrusts T/2 in the body y-z plane at z_cg behind the
    CG: M_x = sum(r x F) = z_cg T sin xi (the +-d_T/2 terms cancel for equal thrusts),
    so dM_x/dxi = T z_cg cos xi ~ T z_cg -> M_delta = T z_cg / J_s.

    Z_alpha/V: the flight-path angle in the pitch plane, measured about +X like dth_x,
    gamma = atan2(vz, vy), has gamma' = (force normal to V) / (m V). Rotating the body by
    d alpha turns the thrust (normal component T sin a -> d/da = T cos a) and changes
    the lift (qbar S C_L_alpha a, normal to V); the drag is along V and contributes
    nothing. Z_alpha/V = (T cos a + qbar S C_L_alpha) / (m V); small alpha: (T + qbar S
    C_L_alpha) / (m V).

    Aero pole: theta'' = M_alpha (theta - gamma), gamma' = Z_alpha/V (theta - gamma)
    -> s (s^2 + Z s - M_alpha) = 0 (servo and the slow path mode neglected); the
    unstable root is (-Z + sqrt(Z^2 + 4 M_alpha)) / 2.
    """
    t = sl.data["t_s"]
    x0 = sl.x0
    p = pack_params(vehicle, aero=False, thrust=False, nozzle=False, frozen_mass_time_s=t)
    br, co = aero_spline(vehicle)
    m, zcg, js, jzz, _, _ = M.mass_properties(t, p)
    _, _, rho, a_sound = us76(float(x0[2]))
    thrust = M.thrust_total(t, rho, p)
    v = x0[3:6]
    V = float(np.linalg.norm(v))
    mach = V / a_sound
    qbar = 0.5 * rho * V * V
    zb = dcm_eb_from_quat(x0[6:10])[:, 2]
    # atan2 of |v x z_B| and v . z_B: acos(v . z_B / V) loses ~1e-8 rad near alpha = 0
    al = math.atan2(float(np.linalg.norm(np.cross(v, zb))), float(v @ zb)) if V > 0 else 0.0
    cla, cd0, xcp, b = (M.spline_eval(br, co, k, mach) for k in range(4))
    sref = vehicle.geometry.reference_area_m2
    k1, k2 = vehicle.aero.drag_alpha_k1, vehicle.aero.drag_alpha_k2
    cd = cd0 + k1 * al ** k2
    cn = cla * al * math.cos(al) + cd * math.sin(al)
    dcn = (cla * (math.cos(al) - al * math.sin(al)) + k1 * k2 * al ** (k2 - 1) * math.sin(al)
           + cd * math.cos(al))
    arm = xcp * (1 + al) ** b - zcg
    darm = xcp * b * (1 + al) ** (b - 1)
    mal_small = qbar * sref * (cla + cd0) * (xcp - zcg) / js
    mal_x = qbar * sref * (dcn * arm + cn * darm) / js
    mal_y = qbar * sref * arm * (cn / math.tan(al) if al > 0 else cla + cd0) / js
    z_small = (thrust + qbar * sref * cla) / (m * V) if V > 0 else math.nan
    z_fin = (thrust * math.cos(al) + qbar * sref * cla) / (m * V) if V > 0 else math.nan

    def pole(z: float, mal: float) -> float:
        return (-z + math.sqrt(z * z + 4 * mal)) / 2

    return {"t": t, "alt": float(x0[2]), "V": V, "mach": mach, "qbar": qbar, "alpha": al,
            "T": thrust, "m": m, "zcg": zcg, "js": js, "jzz": jzz, "cla": cla, "cd0": cd0,
            "xcp": xcp, "b": b, "arm0": xcp - zcg, "sref": sref,
            "hy": 0.5 * vehicle.geometry.nozzle_separation_m, "cn": cn, "arm": arm,
            "M_alpha_small": mal_small, "M_alpha_x": mal_x, "M_alpha_y": mal_y,
            "M_delta": thrust * zcg / js, "Z_small": z_small, "Z": z_fin,
            "pole_small": pole(z_small, mal_small), "pole": pole(z_fin, mal_x)}


def _z_alpha_numeric(sl: LinearSlice) -> float:
    """d(gamma')/d(dth_x) from the linear model: gamma = atan2(vz, vy) (about +X),
    gamma' = (vy vz' - vz vy') / V^2, so the derivative is the A column of dth_x in the
    velocity rows projected on n = (0, -vz, vy) / V, divided by V (vx = 0 at zero roll)."""
    v = sl.x0[3:6]
    V = float(np.linalg.norm(v))
    n = np.array([0.0, -v[2], v[1]]) / V
    return float(n @ sl.A[3:6, S["dth_x"]]) / V


def _unstable_real_poles(sys: ct.StateSpace) -> np.ndarray:
    po = np.asarray(sys.poles())
    return np.sort(po[(np.abs(po.imag) < 1e-9) & (po.real > 1e-6)].real)[::-1]


def _rel(a, b) -> float:
    nb = float(np.linalg.norm(b))
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b))) / nb if nb > 0 else float(np.linalg.norm(a))


# --------------------------------------------------------------------------- 0. the path
def test_default_path_shape(path):
    # every 5 s from 5 s to burnout (48), plus Ma = 1 and max q: 50 (no duplicate at burnout)
    assert len(path.slices) == 50
    t = path.times
    assert np.all(np.diff(t) > 0)
    for s in path.slices:
        assert s.A.shape == (15, 15) and s.B.shape == (15, 9)
        assert s.C.shape == (10, 15) and s.D.shape == (10, 9)
        assert s.x0.shape == (16,) and s.u0.shape == (9,)
        for mat in (s.A, s.B, s.C, s.D):
            assert np.all(np.isfinite(mat))


# --------------------------------------------------------------------------- 1. hand model
def test_hand_model_every_atmospheric_slice(path, hand):
    """M_alpha (pitch and yaw), M_delta, Z_alpha/V at every slice with qbar > 50 Pa and
    below 85 km: the issue's small-alpha formulas to 1 % where alpha < 0.35 deg, the
    finite-alpha hand model (same derivation, not linearized at a = 0) everywhere."""
    rows = []
    worst = dict.fromkeys(("Ma_small", "Ma_x", "Ma_y", "Md", "Z_small", "Z"), 0.0)
    n = 0
    for s in path.slices:
        h = hand[s.data["t_s"]]
        if not _in_atmosphere(h):
            continue
        n += 1
        ma_x = s.A[S["dp_B"], S["dth_x"]]
        ma_y = s.A[S["dq_B"], S["dth_y"]]
        md = s.A[S["dp_B"], S["dxi"]]
        zn = _z_alpha_numeric(s)
        e = {"Ma_x": ma_x / h["M_alpha_x"] - 1, "Ma_y": ma_y / h["M_alpha_y"] - 1,
             "Md": md / h["M_delta"] - 1, "Z": zn / h["Z"] - 1,
             "Ma_small": ma_x / h["M_alpha_small"] - 1, "Z_small": zn / h["Z_small"] - 1}
        # finite-alpha hand model: exact up to the finite-difference error (<= 1e-6)
        assert abs(e["Ma_x"]) < 1e-5, (h["t"], e)
        assert abs(e["Ma_y"]) < 1e-5, (h["t"], e)
        assert abs(e["Z"]) < 1e-4, (h["t"], e)
        # the nozzle derivative has no alpha dependence: T z_cg / J_s everywhere
        assert abs(e["Md"]) < 1e-4, (h["t"], e)
        # the small-alpha formulas (1 %)
        if h["alpha"] < SMALL_ALPHA_RAD:
            assert abs(e["Ma_small"]) < 0.01, (h["t"], e)
            assert abs(ma_y / h["M_alpha_small"] - 1) < 0.01, (h["t"], e)
            assert abs(e["Z_small"]) < 0.01, (h["t"], e)
        for k in worst:
            if k.endswith("small") and h["alpha"] >= SMALL_ALPHA_RAD:
                continue
            worst[k] = max(worst[k], abs(e[k]))
        rows.append((h["t"], h["qbar"], math.degrees(h["alpha"]), e["Ma_small"], e["Ma_x"],
                     e["Ma_y"], e["Md"], e["Z_small"], e["Z"]))
    assert n >= 38  # t = 10 ... 200 s
    print(f"\nhand model vs linearization, {n} slices in the atmosphere (relative errors)")
    print(f"{'t_s':>7} {'qbar':>8} {'a_deg':>7} {'Ma(a=0)':>9} {'Ma_x':>9} {'Ma_y':>9} "
          f"{'Md':>9} {'Z(a=0)':>9} {'Z':>9}")
    for r in rows:
        print(f"{r[0]:7.2f} {r[1]:8.0f} {r[2]:7.3f} " + " ".join(f"{v:+9.1e}" for v in r[3:]))
    print("max |error|:", {k: f"{v:.2e}" for k, v in worst.items()},
          f"(small-alpha columns over alpha < {math.degrees(SMALL_ALPHA_RAD):.2f} deg)")


def test_small_alpha_formula_needs_small_alpha(path, hand):
    """Where the trim alpha is not small (pitch-over, the exo-atmospheric bias), the
    alpha = 0 formula is off by more than 1 %: the finite-alpha model above is needed
    (checks that the 0.35 deg restriction is a real one, not decoration)."""
    big = [hand[s.data["t_s"]] for s in path.slices
           if _in_atmosphere(hand[s.data["t_s"]]) and hand[s.data["t_s"]]["alpha"] > math.radians(1.0)]
    assert big, "the nominal flight has slices with alpha > 1 deg in the atmosphere"
    s_by_t = {s.data["t_s"]: s for s in path.slices}
    for h in big:
        ma = s_by_t[h["t"]].A[S["dp_B"], S["dth_x"]]
        assert abs(ma / h["M_alpha_small"] - 1) > 0.01


def test_aero_pole_vs_hand_model(path, hand):
    """Unstable real pole of minreal(channel_plant(x)) vs the hand quadratic's root.

    The hand model neglects the slow path-angle mode (unstable here: gravity turns the
    path, 0.02-0.1 rad/s). Its coupling moves the aero pole by about 0.55 r^2 with
    r = (slow pole) / (aero pole) (measured 0.49-0.65 r^2 over the flight). Below
    qbar ~ 12 kPa r exceeds 0.17 and the error 2 % (early pitch-over, thin air; at
    t <= 40 s the two modes even merge into a complex pair), so the 2 % check is made
    for qbar > 12 kPa, and everywhere else the error is checked to stay below r^2.
    The sqrt(M_alpha) estimate (no Z_alpha/V) is 4-5 % off there: the Z term matters.
    """
    rows = []
    checked = 0
    worst = 0.0
    for s in path.slices:
        h = hand[s.data["t_s"]]
        if not _in_atmosphere(h):
            continue
        g = ct.minreal(channel_plant(s, "x")[0, 0], verbose=False)
        up = _unstable_real_poles(g)
        if len(up) < 2:  # complex pair: the aero and path modes have merged (t <= 40 s)
            rows.append((h["t"], h["qbar"], math.nan, h["pole"], math.nan, math.nan))
            assert h["qbar"] < POLE_Q_MIN_PA
            continue
        aero, slow = up[0], up[1]
        err = aero / h["pole"] - 1
        r = slow / aero
        assert abs(err) < r * r, (h["t"], err, r)
        if h["qbar"] > POLE_Q_MIN_PA:
            checked += 1
            worst = max(worst, abs(err))
            assert abs(err) < 0.02, (h["t"], err)
            # the Z_alpha/V term is not negligible: sqrt(M_alpha) alone is off by > 2 %
            assert abs(aero / math.sqrt(h["M_alpha_x"]) - 1) > 0.02
        rows.append((h["t"], h["qbar"], aero, h["pole"], err, r))
    assert checked >= 12
    print(f"\naero pole: full model (minreal channel x) vs hand 2-pole model; "
          f"max error {worst:.2e} over {checked} slices with qbar > {POLE_Q_MIN_PA:.0f} Pa")
    print(f"{'t_s':>7} {'qbar':>8} {'full':>8} {'hand':>8} {'error':>9} {'slow/aero':>9}")
    for r in rows:
        print(f"{r[0]:7.2f} {r[1]:8.0f} {r[2]:8.4f} {r[3]:8.4f} {r[4]:+9.1e} {r[5]:9.3f}")


def test_no_aerodynamics_above_85km(path, hand):
    """Above 85 km the US76 density is zero: every aerodynamic derivative is exactly 0."""
    above = [s for s in path.slices if s.x0[2] > ATMOSPHERE_TOP_M]
    assert len(above) >= 6
    for s in above:
        h = hand[s.data["t_s"]]
        assert s.data["dynamic_pressure_Pa"] == 0.0
        assert s.A[S["dp_B"], S["dth_x"]] == 0.0
        assert s.A[S["dq_B"], S["dth_y"]] == 0.0
        assert s.data["M_alpha_per_s2"] == 0.0
        # moments from velocity perturbations and the wind inputs: aero only -> 0
        assert np.all(s.A[9:12, 3:6] == 0.0)
        assert np.all(s.B[9:12, 3:6] == 0.0)
        # thrust only: Z_alpha/V = T cos(alpha) / (m V), M_delta = T z_cg / J_s
        assert _z_alpha_numeric(s) == pytest.approx(h["T"] * math.cos(h["alpha"]) / (h["m"] * h["V"]), rel=1e-6)
        assert s.A[S["dp_B"], S["dxi"]] == pytest.approx(h["M_delta"], rel=1e-6)


# --------------------------------------------------------------------------- 2. vs python-control
def _dq_dth(q0: np.ndarray) -> np.ndarray:
    """(4, 3): d q / d dth_j for q = q0 (x) [1, dth/2], i.e. 0.5 q0 (x) e_j."""
    out = np.zeros((4, 3))
    for j in range(3):
        e = np.zeros(4)
        e[j + 1] = 0.5
        out[:, j] = quat_multiply(q0, e)
    return out


# ours (15) <-> 16-state index for every state except the attitude
_OURS = [0, 1, 2, 3, 4, 5, 9, 10, 11, 12, 13, 14]
_FULL = [0, 1, 2, 3, 4, 5, 10, 11, 12, 13, 14, 15]


def _blocks(sl: LinearSlice, A16: np.ndarray, B16: np.ndarray, C16: np.ndarray | None = None) -> dict:
    """Comparable blocks of our 15-state model and a 16-state (quaternion) Jacobian.

    Positions, velocities, rates and servos are the same variables in both. Attitude
    columns: ours = theirs @ dq/dth (chain rule at the operating point; eom normalises
    q, so only the tangent directions matter). Attitude rows vs the rates: ours
    d(dth)'/d(omega) = 2 vec(conj(q0) (x) dq'/d(omega)).
    """
    T = _dq_dth(sl.x0[6:10])
    q0c = sl.x0[6:10] * np.array([1.0, -1.0, -1.0, -1.0])
    vel, rates, servo = [3, 4, 5], [6, 7, 8], [9, 10, 11]  # positions in _OURS / _FULL
    o, f = np.array(_OURS), np.array(_FULL)
    A, B = sl.A, sl.B
    blocks = {
        "velocity rows": (A[np.ix_(o[vel], o)], A16[np.ix_(f[vel], f)]),
        "velocity columns": (A[np.ix_(o, o[vel])], A16[np.ix_(f, f[vel])]),
        "rate rows": (A[np.ix_(o[rates], o)], A16[np.ix_(f[rates], f)]),
        "servo rows": (A[np.ix_(o[servo], o)], A16[np.ix_(f[servo], f)]),
        "attitude columns": (A[np.ix_(o, [6, 7, 8])], A16[np.ix_(f, range(6, 10))] @ T),
        "attitude rows / rates": (A[6:9, 9:12],
                                  np.array([2 * quat_multiply(q0c, A16[6:10, 10 + j])[1:]
                                            for j in range(3)]).T),
        "B nozzle commands": (B[np.ix_(o, [0, 1, 2])], B16[np.ix_(f, [0, 1, 2])]),
        "B wind": (B[np.ix_(o, [3, 4, 5])], B16[np.ix_(f, [3, 4, 5])]),
        "B torque": (B[np.ix_(o, [6, 7, 8])], B16[np.ix_(f, [6, 7, 8])]),
    }
    if C16 is not None:  # plant_nlsys outputs 16..18 are psi, theta, phi
        blocks["C euler / attitude"] = (sl.C[0:3, 6:9], C16[16:19, 6:10] @ T)
        blocks["C rates"] = (sl.C[3:6, 9:12], C16[10:13, 10:13])
    return blocks


def _central_16(vehicle, sl: LinearSlice) -> tuple[np.ndarray, np.ndarray]:
    """Our own central difference of eom on the 16-state form (frozen time)."""
    t = sl.data["t_s"]
    p = pack_params(vehicle, aero=False, thrust=False, nozzle=False, frozen_mass_time_s=t)
    br, co = aero_spline(vehicle)
    noise = np.zeros(M.N_NOISE)
    aux = np.empty(M.N_AUX)

    def f(x, u):
        xd = np.empty(M.N_STATE)
        M.eom(t, x, u, p, br, co, noise, xd, aux)
        return xd

    hx = np.array([1e-2] * 3 + [1e-4] * 3 + [1e-7] * 4 + [1e-7] * 3 + [1e-7] * 3)
    hu = np.array([1e-7] * 3 + [1e-4] * 3 + [1e1] * 3)
    A16 = np.empty((16, 16))
    B16 = np.empty((16, 9))
    for j in range(16):
        e = np.zeros(16)
        e[j] = hx[j]
        A16[:, j] = (f(sl.x0 + e, sl.u0) - f(sl.x0 - e, sl.u0)) / (2 * hx[j])
    for j in range(9):
        e = np.zeros(9)
        e[j] = hu[j]
        B16[:, j] = (f(sl.x0, sl.u0 + e) - f(sl.x0, sl.u0 - e)) / (2 * hu[j])
    return A16, B16


def _slices_for_ct(path):
    by_t = {s.data["t_s"]: s for s in path.slices}
    mq = max(path.slices, key=lambda s: s.data["dynamic_pressure_Pa"])
    # low q (alpha = 0), pitch-over (alpha 0.3 deg), max q, supersonic, exo-atmospheric
    return [by_t[10.0], by_t[45.0], mq, by_t[150.0], by_t[220.0]]


def test_vs_python_control_linearize(vehicle, path):
    """ct.linearize on plant_nlsys(frozen_mass_time_s=t) at the trimmed point.

    python-control 0.10.2 linearizes with a *forward* difference, eps = 1e-6 on every
    state and input (nlsys.py, NonlinearIOSystem.linearize): its truncation error is
    O(eps) and its round-off eps_machine |f| / eps ~ 1e-9 absolute, so blocks are
    compared to 1e-4 of their norm (small blocks in thin air would need more, see
    the central-difference test below, which makes the tight comparison).
    """
    print("\nours vs ct.linearize (relative error of each block)")
    for s in _slices_for_ct(path):
        t = s.data["t_s"]
        lin = ct.linearize(plant_nlsys(vehicle, frozen_mass_time_s=t), s.x0, s.u0, t=t)
        blocks = _blocks(s, lin.A, lin.B, lin.C)
        errs = {k: _rel(a, b) for k, (a, b) in blocks.items()}
        print(f"t = {t:7.2f} s: " + ", ".join(f"{k} {v:.1e}" for k, v in errs.items()))
        for k, v in errs.items():
            assert v < 1e-4, (t, k, v)
        # the servo input block by hand: xi, zeta_L, zeta_R <- w_a (cmd), zeta_diff +-1/2
        wa = vehicle.nozzle.servo_bandwidth_rad_s
        np.testing.assert_allclose(lin.B[13:16, 0:3],
                                   [[wa, 0, 0], [0, wa, wa / 2], [0, wa, -wa / 2]], rtol=1e-6)


def test_vs_central_difference_16_state(vehicle, path, hand):
    """A tight second check: our own central difference of eom on the 16-state form.

    Tolerance 1e-6, plus, near alpha = 0, the CoP-kink secant error of the velocity and
    wind columns (see the step-size study): a transverse velocity step h is an alpha
    step h / V, and a central difference across the kink of x_cp (1 + |alpha|)^b is
    off by up to x_cp |b| (h / V) / l_cp relative (2.7e-5 at 10 s with our 1e-3 m/s).
    """
    print("\nours vs a 16-state central difference of eom (relative error of each block)")
    for s in [*_slices_for_ct(path), next(x for x in path.slices if x.data["t_s"] == 185.0)]:
        h = hand[s.data["t_s"]]
        kink = abs(h["xcp"] * h["b"]) * (DEFAULT_REL_STEP * STEP_SCALE[S["dvx_E"]] / h["V"]) / abs(h["arm0"])
        A16, B16 = _central_16(vehicle, s)
        errs = {k: _rel(a, b) for k, (a, b) in _blocks(s, A16, B16).items()}
        print(f"t = {s.data['t_s']:7.2f} s: " + ", ".join(f"{k} {v:.1e}" for k, v in errs.items())
              + f" (kink bound {kink:.1e})")
        for k, v in errs.items():
            tol = 1e-6 + (kink if k in ("velocity columns", "B wind") and h["qbar"] > 0 else 0.0)
            assert v < tol, (s.data["t_s"], k, v, tol)


def test_attitude_kinematics_and_wind_columns(path):
    """Structure that follows from the definitions, at every slice.

    * d(dth)/dt = d omega - omega0 x dth (the nominal attitude turns at omega0, the
      perturbation is a body-fixed rotation): A[dth, dth] = -[omega0 x], A[dth, omega] = I.
    * Wind enters only through the air-relative velocity v - w: every row but the
      position kinematics has B[:, wind] = -A[:, v] (the same steps: bitwise).
    """
    for s in path.slices:
        w = s.x0[10:13]
        skew = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        np.testing.assert_allclose(s.A[6:9, 6:9], -skew, atol=1e-9)
        np.testing.assert_allclose(s.A[6:9, 9:12], np.eye(3), atol=1e-12)
        assert np.array_equal(s.B[3:15, 3:6], -s.A[3:15, 3:6])
        assert np.all(s.B[0:3, 3:6] == 0.0)


# --------------------------------------------------------------------------- 3. linear vs nonlinear
def test_linear_vs_nonlinear_maxq(vehicle, maxq):
    """0.1 deg about body x plus a 0.002 rad xi_cmd step, 2 s, at max q.

    The nonlinear runs start at the slice's trimmed state (frozen mass and thrust law).
    A launcher has no equilibrium: even the trimmed run accelerates along its path
    (V 322 -> 335 m/s in 2 s, altitude, density and Mach change, the nominal pitch rate
    and alpha drift), so the linear model describes the *difference* from that moving
    nominal. Running the unperturbed case and subtracting it removes the common
    motion; the attitude difference is the body-axis rotation
    dth = 2 vec(conj(q_nominal) (x) q_perturbed), the linear model's own definition.
    """
    t0 = maxq.data["t_s"]
    a0 = math.radians(0.1)
    step = 0.002
    x1 = maxq.x0.copy()
    x1[6:10] = quat_multiply(maxq.x0[6:10], np.array([math.cos(a0 / 2), math.sin(a0 / 2), 0.0, 0.0]))
    cmd0 = maxq.u0[0:3].copy()
    cmd1 = cmd0.copy()
    cmd1[0] += step
    kw = {"t0": t0, "until": t0 + 2.0, "frozen_mass_time_s": t0, "controller": None,
          "disturbances": "none", "output_rate_hz": 100}
    r0 = simulate(vehicle, x0=maxq.x0, cmd0_rad=cmd0, **kw)
    r1 = simulate(vehicle, x0=x1, cmd0_rad=cmd1, **kw)
    assert r0.success and r1.success
    assert np.allclose(r0.t, r1.t) and r0.t[0] == pytest.approx(t0) and r0.t[-1] == pytest.approx(t0 + 2.0)
    qc = r0.x[:, 6:10] * np.array([1.0, -1.0, -1.0, -1.0])
    dth = np.array([2 * quat_multiply(qc[k], r1.x[k, 6:10])[1:] for k in range(len(r0.t))])
    dw = r1.x[:, 10:13] - r0.x[:, 10:13]

    tt = r0.t - t0
    u = np.zeros((9, len(tt)))
    u[U["xi_cmd"]] = step
    z0 = np.zeros(15)
    z0[S["dth_x"]] = a0
    lr = ct.forced_response(slice_statespace(maxq), tt, u, z0, return_x=True)
    th_lin, p_lin = lr.states[S["dth_x"]], lr.states[S["dp_B"]]
    e_th = float(np.max(np.abs(dth[:, 0] - th_lin)) / np.max(np.abs(th_lin)))
    e_p = float(np.max(np.abs(dw[:, 0] - p_lin)) / np.max(np.abs(p_lin)))
    print(f"\nlinear vs nonlinear at max q (t = {t0} s), 2 s: peak dth_x {np.max(np.abs(th_lin)):.4e} rad, "
          f"peak dp {np.max(np.abs(p_lin)):.4e} rad/s; max error / peak: attitude {e_th:.2e}, rate {e_p:.2e}")
    assert e_th < 0.05 and e_p < 0.05
    # the response really grows (the vehicle is unstable): more than 10x the initial angle
    assert np.max(np.abs(th_lin)) > 10 * a0
    # decoupling (section 4): nothing leaks out of the pitch plane, in either model
    assert np.max(np.abs(dth[:, 1:])) < 1e-9 and np.max(np.abs(dw[:, 1:])) < 1e-9
    assert np.max(np.abs(lr.states[[S["dth_y"], S["dth_z"], S["dq_B"], S["dr_B"]]])) < 1e-12


# --------------------------------------------------------------------------- 4. decoupling
_PLANE = ["dy_E", "dz_E", "dvy_E", "dvz_E", "dth_x", "dp_B", "dxi"]
_OUT = ["dx_E", "dvx_E", "dth_y", "dth_z", "dq_B", "dr_B", "dzeta_L", "dzeta_R"]
_PLANE_IN = ["xi_cmd", "wind_y_E", "wind_z_E", "torque_x_B"]
_OUT_IN = ["zeta_cmd", "zeta_diff", "wind_x_E", "torque_y_B", "torque_z_B"]


def test_zero_roll_operating_points(path):
    """The gravity turn stays in the Y-Z plane with psi = 0: theta = 0, x_E = vx_E = 0,
    the only body rate is the pitch rate about body x."""
    for s in path.slices:
        psi, theta, _ = euler_from_quat(s.x0[6:10])
        assert abs(psi) < 1e-12 and abs(theta) < 1e-12
        assert s.x0[0] == 0.0 and s.x0[3] == 0.0
        assert s.x0[11] == 0.0 and s.x0[12] == 0.0


def test_pitch_plane_decouples(path):
    """Pitch-plane (x loop: dth_x, p, xi, in-plane velocity) vs everything else.

    At a mirror-symmetric operating point (x_E = vx_E = 0, psi = theta = 0, no yaw or
    roll rate) a perturbation +h out of the plane and -h give mirror-image states, so
    the in-plane derivatives are equal and the central difference cancels: these
    cross terms are *structurally* zero (they come out exactly 0.0). Checked against
    1e-6 of the diagonal terms of the same row, at every slice.
    """
    P = [S[n] for n in _PLANE]
    O = [S[n] for n in _OUT]
    PI = [U[n] for n in _PLANE_IN]
    OI = [U[n] for n in _OUT_IN]
    worst = 0.0
    for s in path.slices:
        for rows, own, own_in, other, other_in in ((P, P, PI, O, OI), (O, O, OI, P, PI)):
            for i in rows:
                scale = max(np.max(np.abs(s.A[i, own])), np.max(np.abs(s.B[i, own_in])))
                cross = max(np.max(np.abs(s.A[i, other])), np.max(np.abs(s.B[i, other_in])))
                assert cross <= 1e-6 * scale, (s.data["t_s"], LIN_STATES[i], cross, scale)
                worst = max(worst, cross / scale if scale else 0.0)
        # the ones named in the issue
        assert abs(s.A[S["dq_B"], S["dth_x"]]) <= 1e-6 * abs(s.A[S["dq_B"], S["dth_y"]])
        assert abs(s.A[S["dp_B"], S["dth_y"]]) <= 1e-6 * abs(s.A[S["dp_B"], S["dth_x"]])
        assert abs(s.A[S["dp_B"], S["dzeta_L"]]) <= 1e-6 * abs(s.A[S["dp_B"], S["dxi"]])
        assert abs(s.A[S["dp_B"], S["dzeta_R"]]) <= 1e-6 * abs(s.A[S["dp_B"], S["dxi"]])
        assert abs(s.A[S["dq_B"], S["dxi"]]) <= 1e-6 * abs(s.A[S["dq_B"], S["dzeta_L"]])
        assert s.B[S["dp_B"], U["zeta_cmd"]] == 0.0 and s.B[S["dxi"], U["zeta_cmd"]] == 0.0
        assert s.B[S["dzeta_L"], U["xi_cmd"]] == 0.0
    print(f"\npitch-plane cross terms: max |cross| / |diagonal| = {worst:.1e} over all slices")


def test_yaw_roll_couplings_are_the_small_known_ones(path, hand):
    """Yaw (y) and roll (z) are not fully decoupled: three small terms, each by hand.

    * kinematic: A[dth_y, dth_z] = omega0_x, A[dth_z, dth_y] = -omega0_x (-omega0 x dth);
    * gyroscopic (Eq. 6): q' = (M_y - p r (J_s - J_zz)) / J_s ->
      A[dq_B, dr_B] = -omega0_x (1 - J_zz / J_s);
    * aerodynamic, from the trim alpha: rolling by dth_z turns the pitch-plane normal
      force N = qbar S C_N(alpha) into the yaw plane: |A[dq_B, dth_z]| = N l / J_s
      (zero at alpha = 0);
    all below 1 % of the yaw nozzle term A[dq_B, dzeta_L]. Roll (z) has no aerodynamic coupling
    (r_cp on the body axis: M_aero_z = 0): the roll row holds only the nozzle terms
    -+ (d_T/2) (T/2) cos(zeta) / J_zz and the torque input 1 / J_zz.
    """
    for s in path.slices:
        h = hand[s.data["t_s"]]
        wx = s.x0[10]
        A = s.A
        assert A[S["dth_y"], S["dth_z"]] == pytest.approx(wx, rel=1e-9, abs=1e-15)
        assert A[S["dth_z"], S["dth_y"]] == pytest.approx(-wx, rel=1e-9, abs=1e-15)
        assert A[S["dq_B"], S["dr_B"]] == pytest.approx(-wx * (1 - h["jzz"] / h["js"]), rel=1e-6, abs=1e-15)
        aero = h["qbar"] * h["sref"] * h["cn"] * h["arm"] / h["js"]
        assert abs(A[S["dq_B"], S["dth_z"]]) == pytest.approx(aero, rel=1e-2, abs=1e-12)
        yaw_diag = abs(A[S["dq_B"], S["dzeta_L"]])
        for j in (S["dth_z"], S["dr_B"]):
            assert abs(A[S["dq_B"], j]) < 1e-2 * yaw_diag
        # roll row: nozzle terms only
        roll = A[S["dr_B"]].copy()
        hy = h["hy"]
        zl, zr = s.x0[14], s.x0[15]
        assert roll[S["dzeta_L"]] == pytest.approx(-hy * h["T"] / 2 * math.cos(zl) / h["jzz"], rel=1e-6)
        assert roll[S["dzeta_R"]] == pytest.approx(hy * h["T"] / 2 * math.cos(zr) / h["jzz"], rel=1e-6)
        roll[[S["dzeta_L"], S["dzeta_R"]]] = 0.0
        assert np.all(roll == 0.0), (s.data["t_s"], roll)
        assert A[S["dr_B"], S["dth_x"]] == 0.0 and A[S["dr_B"], S["dth_y"]] == 0.0
        assert np.all(s.B[S["dr_B"], 3:6] == 0.0)  # no wind (aero) term in roll
        assert s.B[S["dr_B"], U["torque_z_B"]] == pytest.approx(1 / h["jzz"], rel=1e-9)


# --------------------------------------------------------------------------- 5. trim
def test_trim_residual_every_slice(vehicle, path):
    """data['trim_residual'] < 1e-9, and recomputed from eom: the angular accelerations
    at (x0, u0), scaled by the full nozzle authority, with the servos at rest on the
    commands (xi = xi_cmd, zeta_L/R = zeta_cmd +- zeta_diff / 2)."""
    br, co = aero_spline(vehicle)
    dmax = vehicle.nozzle.max_deflection_rad
    for s in path.slices:
        t = s.data["t_s"]
        assert s.data["trim_residual"] < 1e-9
        u = s.u0
        assert s.x0[13] == u[0]
        assert s.x0[14] == pytest.approx(u[1] + 0.5 * u[2], abs=1e-15)
        assert s.x0[15] == pytest.approx(u[1] - 0.5 * u[2], abs=1e-15)
        p = pack_params(vehicle, aero=False, thrust=False, nozzle=False, frozen_mass_time_s=t)
        xd = np.empty(M.N_STATE)
        aux = np.empty(M.N_AUX)
        M.eom(t, s.x0, u, p, br, co, np.zeros(M.N_NOISE), xd, aux)
        m, zcg, js, jzz, _, _ = M.mass_properties(t, p)
        thrust = aux[M.A_THRUST_N]
        hy = 0.5 * vehicle.geometry.nozzle_separation_m
        # full authority: T z_cg / J_s (pitch, yaw), 2 (T/2) hy / J_zz (roll, zeta_diff)
        auth = np.array([thrust * zcg / js, thrust * zcg / js, thrust * hy / (2 * jzz)]) * dmax
        assert np.max(np.abs(xd[10:13] / auth)) < 1e-9, t
        assert np.all(np.abs(xd[13:16]) < 1e-12)


def test_trim_by_hand_with_a_torque(vehicle):
    """A feasible body torque on a vertical climb (alpha = 0, no aero moment):
    z_cg T sin(xi) + tau_x = 0 and -z_cg T sin(zeta) + tau_y = 0 (Eqs. 15-17 as sum r x F)."""
    x = initial_state(r0_E_m=(0.0, 0.0, 1000.0), v0_E_mps=(0.0, 0.0, 100.0))
    t = 60.0
    p = pack_params(vehicle, aero=False, thrust=False, nozzle=False, frozen_mass_time_s=t)
    m, zcg, js, jzz, _, _ = M.mass_properties(t, p)
    _, _, rho, _ = us76(1000.0)
    thrust = M.thrust_total(t, rho, p)
    tr = trim(vehicle, t, x, torque_B_Nm=(1e6, 0.0, 0.0))
    assert tr.u[0] == pytest.approx(-math.asin(1e6 / (zcg * thrust)), rel=1e-6)
    assert tr.u[1] == pytest.approx(0.0, abs=1e-12) and tr.u[2] == pytest.approx(0.0, abs=1e-12)
    assert tr.residual < 1e-9
    tr = trim(vehicle, t, x, torque_B_Nm=(0.0, 5e5, 0.0))
    assert tr.u[1] == pytest.approx(math.asin(5e5 / (zcg * thrust)), rel=1e-6)
    assert tr.u[0] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("torque", [(1e8, 0.0, 0.0), (0.0, -1e8, 0.0), (0.0, 0.0, 1e8)])
def test_trim_beyond_authority_raises(vehicle, maxq, torque):
    """The nozzles' authority is about T z_cg sin(0.14) ~ 4.5 MN m (pitch/yaw) and
    (d_T/2) T sin(0.14) ~ 0.29 MN m (roll): 1e8 N m cannot be balanced."""
    with pytest.raises(TrimError) as ei:
        trim(vehicle, maxq.data["t_s"], maxq.x0, torque_B_Nm=torque)
    r = np.asarray(ei.value.residuals)
    assert r.shape == (3,) and np.max(np.abs(r)) > 1.0
    assert "cannot balance" in str(ei.value)


def test_trim_after_burnout_raises(vehicle):
    x = initial_state(r0_E_m=(0.0, 50_000.0, 120_000.0), v0_E_mps=(0.0, 2000.0, 1000.0))
    with pytest.raises(TrimError) as ei:
        trim(vehicle, vehicle.burn_time_s + 1.0, x)
    assert ei.value.residuals is not None
    assert "no thrust" in str(ei.value)


# --------------------------------------------------------------------------- 6. step size
def test_step_size_study_maxq(vehicle, maxq, hand):
    """rel_step 1e-1 ... 1e-6 at max q: the key entries form a plateau.

    M_delta and Z_alpha/V are smooth: flat to < 1e-6 over 1e-2 ... 1e-5 (and beyond).
    M_alpha has one known, modelled non-smoothness: the CoP law x_cp (1 + alpha)^b
    uses the *total* alpha >= 0 (Eq. 11c), so the pitch moment contains
    K alpha_s |alpha_s| (alpha_s signed, K = qbar S C_N_alpha x_cp b). A central
    difference of a|a| with step h > |alpha0| gives (h^2 + alpha0^2) / h instead of
    2 |alpha0|: a relative error x_cp b (h - alpha0)^2 / (h l_cp), first order in h.
    The trim alpha at max q is ~1e-6 rad, so steps of 1e-5 rad (rel_step 1e-2) and
    more see it (1e-5, 1e-4 relative); below, M_alpha is flat to < 1e-7. The test
    checks the deviation against this formula (it is the whole of it) and that the
    default rel_step sits inside the plateau of all three entries.
    """
    t = maxq.data["t_s"]
    h = hand[t]
    steps = (1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6)
    vals = {}
    for rs in steps:
        sl = linearize_at(vehicle, t, maxq.x0, rel_step=rs)
        vals[rs] = (sl.A[S["dp_B"], S["dth_x"]], sl.A[S["dp_B"], S["dxi"]], _z_alpha_numeric(sl))
    ref = vals[1e-4]
    dev = {rs: tuple(v / r - 1 for v, r in zip(vals[rs], ref, strict=True)) for rs in steps}
    a0 = h["alpha"]

    def kink(rs: float) -> float:
        step = rs * STEP_SCALE[S["dth_x"]]
        return h["xcp"] * h["b"] * (step - a0) ** 2 / (step * h["arm0"]) if step > a0 else 0.0

    print(f"\nstep-size study at max q (t = {t} s, trim alpha {a0:.2e} rad); deviation from rel_step 1e-4")
    print(f"{'rel_step':>8} {'M_alpha':>14} {'dev':>9} {'kink pred':>9} {'M_delta':>12} {'dev':>9} "
          f"{'Z_alpha/V':>12} {'dev':>9}")
    for rs in steps:
        v, d = vals[rs], dev[rs]
        print(f"{rs:8.0e} {v[0]:14.10f} {d[0]:+9.1e} {kink(rs) - kink(1e-4):+9.1e} {v[1]:12.8f} "
              f"{d[1]:+9.1e} {v[2]:12.9f} {d[2]:+9.1e}")
    # smooth entries: plateau over 1e-2 ... 1e-5
    for rs in (1e-2, 1e-3, 1e-5):
        assert abs(dev[rs][1]) < 1e-6 and abs(dev[rs][2]) < 1e-6, (rs, dev[rs])
    # M_alpha: plateau over 1e-3 ... 1e-6; above, exactly the CoP-kink error
    for rs in (1e-3, 1e-5, 1e-6):
        assert abs(dev[rs][0]) < 1e-6, (rs, dev[rs])
    for rs in (1e-1, 1e-2):
        pred = kink(rs) - kink(1e-4)
        if pred == 0.0:  # the step does not reach the kink: still on the plateau (smooth)
            assert abs(dev[rs][0]) < 1e-6 or rs == 1e-1, (rs, dev[rs])
        else:
            assert dev[rs][0] == pytest.approx(pred, rel=0.05), (rs, dev[rs][0], pred)
    # the default rel_step is inside the plateau of all three and is the path's step
    assert DEFAULT_REL_STEP == 1e-3 and maxq.data["rel_step"] == DEFAULT_REL_STEP
    assert max(abs(d) for d in dev[DEFAULT_REL_STEP]) < 1e-6
    # and it reproduces the hand model (section 1) there
    assert vals[DEFAULT_REL_STEP][0] == pytest.approx(h["M_alpha_x"], rel=1e-6)


# --------------------------------------------------------------------------- 7. liftoff
def test_liftoff_is_finite(vehicle):
    """t = 0, V = 0: alpha is undefined; the model must stay finite (no 0/0).

    Note: the alpha *output* row is not meaningful there (alpha jumps from 0 to pi when
    vz changes sign: the central difference gives -pi / (2 h)); it is finite, not NaN.
    """
    sl = linearize_at(vehicle, 0.0, initial_state())
    for mat in (sl.A, sl.B, sl.C, sl.D):
        assert np.all(np.isfinite(mat))
    assert sl.data["alpha_rad"] == 0.0
    assert sl.data["airspeed_mps"] == 0.0 and sl.data["dynamic_pressure_Pa"] == 0.0
    assert sl.data["M_alpha_per_s2"] == 0.0  # qbar = 0: no aerodynamic moment
    assert sl.data["trim_residual"] == 0.0
    assert np.all(sl.u0[0:3] == 0.0)
    p = pack_params(vehicle, aero=False, thrust=False, nozzle=False, frozen_mass_time_s=0.0)
    m, zcg, js, _, _, _ = M.mass_properties(0.0, p)
    assert sl.A[S["dp_B"], S["dxi"]] == pytest.approx(vehicle.engine.thrust_sl_N * zcg / js, rel=1e-6)


# --------------------------------------------------------------------------- 8. the path object
def test_save_load_roundtrip(path, tmp_path):
    f = tmp_path / "path.npz"
    path.save(f, extra={"note": "test"})
    with np.load(f, allow_pickle=False) as z:  # no object arrays: loads without pickle
        names = set(z.files)
        for k in names:
            assert z[k].dtype != object
    assert "meta_json" in names and f"s{len(path.slices) - 1}_A" in names
    back = LinearPath.load(f)
    assert len(back.slices) == len(path.slices)
    for a, b in zip(path.slices, back.slices, strict=True):
        for k in ("A", "B", "C", "D", "x0", "u0"):
            assert np.array_equal(getattr(a, k), getattr(b, k)), k
        assert b.data == a.data
    assert back.meta["note"] == "test" and back.meta["config_hash"] == path.meta["config_hash"]
    assert np.array_equal(back.times, path.times)


def test_interpolation_and_nearest(path):
    t = path.times
    i = int(np.searchsorted(t, 85.5))  # between the 85 s and the max-q (86.31 s) slice
    t0, t1 = t[i - 1], t[i]
    m0, m1 = path.slices[i - 1].data["mach"], path.slices[i].data["mach"]
    tq = 0.3 * t0 + 0.7 * t1
    assert path.data("mach", tq) == pytest.approx(m0 + (m1 - m0) * (tq - t0) / (t1 - t0), rel=1e-12)
    assert path.data("mach", t0) == pytest.approx(m0, rel=1e-14)
    vec = path.data("dynamic_pressure_Pa", np.array([t0, tq, t1]))
    assert vec.shape == (3,)
    assert path.nearest(t0 + 0.4 * (t1 - t0)) is path.slices[i - 1]
    assert path.nearest(t0 + 0.6 * (t1 - t0)) is path.slices[i]
    assert path.nearest(-100.0) is path.slices[0] and path.nearest(1e4) is path.slices[-1]


def test_named_statespace(path, maxq):
    ss = slice_statespace(maxq)
    assert ss.state_labels == list(LIN_STATES)
    assert ss.input_labels == list(LIN_INPUTS)
    assert ss.output_labels == list(LIN_OUTPUTS)
    assert ss.op == maxq.data
    assert np.array_equal(ss.A, maxq.A) and np.array_equal(ss.D, maxq.D)
    g = siso(maxq, "phi", "xi_cmd")
    assert (g.ninputs, g.noutputs, g.nstates) == (1, 1, 15)
    assert g.input_labels == ["xi_cmd"] and g.output_labels == ["phi"]
    assert np.array_equal(g.B[:, 0], maxq.B[:, U["xi_cmd"]])
    # phi is the Euler angle of the Y-Z pitch plane: dphi/ddth_x = 1 at psi = theta = 0
    assert g.C[0, S["dth_x"]] == pytest.approx(1.0, rel=1e-6)
    # the unstable aero pole is a pole of this SISO model too
    assert np.max(np.real(g.poles())) == pytest.approx(np.max(np.real(np.linalg.eigvals(maxq.A))), rel=1e-9)


def _corrupt_files(tmp_path, path) -> dict:
    good = tmp_path / "good.npz"
    LinearPath(path.slices[:2], meta={}).save(good)
    raw = good.read_bytes()
    flipped = bytearray(raw)
    # a byte of the first member's array data (after its .npy header): CRC error on reading
    flipped[raw.index(b"\x93NUMPY") + 200] ^= 0xFF

    def npz(**arrays) -> bytes:
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        return buf.getvalue()

    return {
        "text": b"this is not an npz file\n",
        "empty": b"",
        "truncated": raw[: len(raw) // 2],
        "crc": bytes(flipped),
        "no_meta": npz(a=np.zeros(3)),
        "wrong_kind": npz(meta_json=np.frombuffer(b'{"kind": "something.else"}', dtype=np.uint8)),
        "missing_slice": npz(meta_json=np.frombuffer(
            b'{"kind": "launchctl.linear_path", "n": 1, "data": [{}]}', dtype=np.uint8)),
        "bad_json": npz(meta_json=np.frombuffer(b"{not json", dtype=np.uint8)),
        "json_not_object": npz(meta_json=np.frombuffer(b"[1, 2]", dtype=np.uint8)),
        "object_array": npz(meta_json=np.array([{"kind": "launchctl.linear_path"}], dtype=object)),
    }


@pytest.mark.parametrize("case", ["text", "no_meta", "wrong_kind", "missing_slice"])
def test_load_rejects_bad_files(tmp_path, path, case):
    f = tmp_path / f"{case}.npz"
    f.write_bytes(_corrupt_files(tmp_path, path)[case])
    with pytest.raises(ConfigError):
        LinearPath.load(f)


def test_load_missing_file_and_directory(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        LinearPath.load(tmp_path / "nope.npz")
    with pytest.raises(ConfigError):
        LinearPath.load(tmp_path)


_LOAD_BUG = ("LinearPath.load catches only FileNotFoundError/OSError/ValueError from np.load and "
             "nothing while reading: an empty file (EOFError), a truncated or CRC-damaged zip "
             "(zipfile.BadZipFile), invalid JSON in meta_json (JSONDecodeError), a JSON array "
             "(AttributeError) or an object array (ValueError on access) escape as raw exceptions, "
             "not ConfigError")


@pytest.mark.parametrize("case", ["empty", "truncated", "crc", "bad_json", "json_not_object", "object_array"])
def test_load_rejects_corrupt_files(tmp_path, path, case):
    f = tmp_path / f"{case}.npz"
    f.write_bytes(_corrupt_files(tmp_path, path)[case])
    with pytest.raises(ConfigError):
        LinearPath.load(f)


def test_corrupt_cases_really_are_corrupt(tmp_path, path):
    """Guard for the test above: the damaged files do fail to read with plain numpy/zipfile."""
    c = _corrupt_files(tmp_path, path)
    with pytest.raises(zipfile.BadZipFile):
        zipfile.ZipFile(io.BytesIO(c["truncated"]))
    with pytest.raises(zipfile.BadZipFile):
        with np.load(io.BytesIO(c["crc"]), allow_pickle=False) as z:
            for k in z.files:
                z[k]
    with pytest.raises(json.JSONDecodeError):
        json.loads(b"{not json")


@pytest.mark.parametrize("times", [[300.0], [10.0, -1.0]])
def test_times_outside_the_flight(times):
    with pytest.raises(ConfigError, match="outside the nominal flight"):
        linearize_path(times=times)


# --------------------------------------------------------------------------- 9. CLI
def test_cli_json(capsys, hand, path, vehicle):
    from launchctl.apps.cli import main

    assert main(["linearize", "--times", "10,83", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["out"] is None and doc["config_hash"] == vehicle.config_hash()
    rows = doc["slices"]
    assert [r["t_s"] for r in rows] == pytest.approx([10.0, 83.0], abs=0.006)
    for key in ("mach", "dynamic_pressure_Pa", "unstable_aero_pole_rad_s", "M_alpha_per_s2",
                "M_delta_per_s2", "trim_residual", "poles"):
        assert key in rows[0] and key in rows[1]
    r83 = rows[1]
    assert r83["trim_residual"] < 1e-9
    # at 83 s (qbar 19 kPa, Ma 1.0) the largest real pole listed is the aero pole: compare
    # with the hand quadratic at the nearest default slice (Ma = 1, 82.82 s; 0.2 s apart,
    # the pole changes by ~0.03 % over that)
    real = [p[0] for p in r83["poles"] if abs(p[1]) < 1e-9]
    h = hand[min(hand, key=lambda t: abs(t - 83.0))]
    assert max(real) == pytest.approx(h["pole"], rel=0.02)
    assert r83["M_delta_per_s2"] == pytest.approx(h["M_delta"], rel=0.01)
    # at 10 s the aero and path modes form a complex pair (see test_aero_pole_vs_hand_model)
    assert any(abs(p[1]) > 1e-3 and p[0] > 0 for p in rows[0]["poles"])


def test_cli_out_and_force(tmp_path, capsys):
    from launchctl.apps.cli import main

    out = tmp_path / "lin.npz"
    assert main(["linearize", "--times", "10,83", "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    back = LinearPath.load(out)
    assert len(back.slices) == 2
    assert main(["linearize", "--times", "10,83", "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["linearize", "--times", "83", "--out", str(out), "--force", "--json"]) == 0
    capsys.readouterr()
    assert len(LinearPath.load(out).slices) == 1


_POLE_NAME_BUG = ("data['unstable_aero_pole_rad_s'] (printed by `lvctl linearize` as the unstable "
                  "pole, p_aero) is sqrt(M_alpha): it leaves out the Z_alpha/V term, so it is "
                  "4-5 % above the model's unstable pole at max q (0.799 vs 0.765 rad/s) and "
                  "reports a real pole where the model has a complex pair (t <= 40 s)")


def test_reported_unstable_pole_is_the_models_pole(maxq):
    g = ct.minreal(channel_plant(maxq, "x")[0, 0], verbose=False)
    assert maxq.data["unstable_aero_pole_rad_s"] == pytest.approx(_unstable_real_poles(g)[0], rel=0.02)


def test_compiled_guidance_jacobians_equal_the_python_differencing():
    """launchctl.core.jacobians (one compiled call per operating point) against the Python
    differencing it replaced (written out here: the same model and guidance calls, step by
    step): bit for bit, at slices across the flight, with the cross-range integral on."""
    from dataclasses import replace as dc_replace

    from launchctl.core import fcs
    from launchctl.core import model as M
    from launchctl.flight.guidance import default_program, fly_nominal
    from launchctl.linear.linearize import (
        DEFAULT_REL_STEP,
        INPUT_SCALE,
        LIN_STATES,
        STEP_SCALE,
        _full_state,
        _vehicle_ops,
        guidance_states,
        linearize_flight_computer,
    )

    veh = load_vehicle()
    prog = dc_replace(default_program(), crossrange_integral_rad_per_m_s=3e-5)
    times = [20.0, 86.31, 150.0]
    r = fly_nominal(prog, veh)
    gk = prog.kernel()
    for t_s, gs_state in zip(times, guidance_states(prog, r, times), strict=True):
        i = int(np.argmin(np.abs(r.t - t_s)))
        x0 = r.x[i].copy()
        u0 = np.zeros(9)
        p, br, co = _vehicle_ops(veh, t_s)
        noise = np.zeros(M.N_NOISE)
        xd = np.empty(M.N_STATE)
        aux = np.empty(M.N_AUX)
        ref = np.zeros(6)

        def guid(dz, dw, dxi=0.0, x0=x0, u0=u0, p=p, br=br, co=co, gs_state=gs_state, t_s=t_s, noise=noise,
                 xd=xd, aux=aux, ref=ref):
            xx = _full_state(x0, dz)
            uu = u0.copy()
            uu[3:6] += dw
            M.eom(t_s, xx, uu, p, br, co, noise, xd, aux)
            g = gs_state.copy()
            g[fcs.GT_XI_T] = np.nan
            if dxi != 0.0:
                g[fcs.GT_XI] += dxi
            fcs.guidance_ref(gk.guid_code, g, t_s, xx, aux, uu, ref)
            return ref.copy()

        def wrap(d):
            d[0:3] = (d[0:3] + np.pi) % (2 * np.pi) - np.pi
            return d

        n = len(LIN_STATES)
        gx = np.empty((6, n))
        for j in range(n):
            e = np.zeros(n)
            e[j] = DEFAULT_REL_STEP * STEP_SCALE[j]
            gx[:, j] = wrap(guid(e, np.zeros(3)) - guid(-e, np.zeros(3))) / (2 * e[j])
        gw = np.empty((6, 3))
        for j in range(3):
            e = np.zeros(3)
            e[j] = DEFAULT_REL_STEP * INPUT_SCALE[3 + j]
            gw[:, j] = wrap(guid(np.zeros(n), e) - guid(np.zeros(n), -e)) / (2 * e[j])
        gsd = wrap(guid(np.zeros(n), np.zeros(3), 1.0) - guid(np.zeros(n), np.zeros(3), -1.0)) / 2.0
        got = linearize_flight_computer(veh, t_s, x0, u0, gk.guid_code, gs_state)
        assert np.array_equal(got["ref0"], guid(np.zeros(n), np.zeros(3)))
        assert np.array_equal(got["guid_x"], gx), t_s
        assert np.array_equal(got["guid_w"], gw), t_s
        assert np.array_equal(got["guid_s"][:, 0], gsd), t_s
        assert np.any(gsd != 0) and np.any(gx != 0)

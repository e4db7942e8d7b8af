"""Free-free Euler-Bernoulli beam: finite-element bending modes of a launcher.

Pure numerical core (numpy/scipy only).

Model
-----
The vehicle is a slender beam free at both ends, bending in one lateral plane. The
axis is meshed into ``n_el`` elements between ``n_el + 1`` node stations ``station_m``
(m, strictly increasing, measured from the base: conventionally ``station_m[0] = 0``
is the base; any origin is accepted). Each element has a constant mass per unit
length ``mass_per_length_kgpm`` (kg/m) and a constant bending stiffness ``ei_Nm2``
(N m^2). Each node carries two degrees of freedom, the lateral displacement ``w`` (m)
and the rotation ``theta = dw/dx`` (rad), ordered node by node::

    dofs = [w_0, theta_0, w_1, theta_1, ..., w_{n_el}, theta_{n_el}]

Inside an element ``[x_a, x_a + h]`` the displacement is the cubic Hermite field
(``xi = (x - x_a) / h`` in ``[0, 1]``)::

    w(x) = H1(xi) w_a + h H2(xi) theta_a + H3(xi) w_b + h H4(xi) theta_b
    H1 = 1 - 3 xi^2 + 2 xi^3     H2 = xi - 2 xi^2 + xi^3
    H3 = 3 xi^2 - 2 xi^3         H4 = -xi^2 + xi^3

which gives the standard element stiffness and the *consistent* element mass matrices
(e.g. J. S. Przemieniecki, "Theory of Matrix Structural Analysis", McGraw-Hill 1968,
section 11.6; R. D. Cook et al., "Concepts and Applications of Finite Element
Analysis", 4th ed., Wiley 2002, sections 2.4 and 11.3)::

    K_e = EI / h^3 [[ 12,   6h,  -12,   6h  ],      M_e = m h / 420 [[ 156,   22h,   54,  -13h ],
                    [ 6h,  4h^2, -6h,  2h^2 ],                       [ 22h,  4h^2,  13h, -3h^2 ],
                    [-12,  -6h,   12,  -6h  ],                       [  54,   13h,  156,  -22h ],
                    [ 6h,  2h^2, -6h,  4h^2 ]]                       [-13h, -3h^2, -22h,  4h^2 ]]

(both are re-derived by quadrature of the Hermite functions in the tests). Shear
deformation and rotary inertia of the beam's cross-sections are neglected
(Euler-Bernoulli); the axial load (thrust, drag) does not stiffen or soften the model.

Point masses
------------
``point_masses`` lumps engines, tanks' sloshing-free contents, payload, ... as
``(station_m, mass_kg)`` or ``(station_m, mass_kg, rot_inertia_kgm2)``: the mass is
added to the ``w``-``w`` entry and the rotary inertia (about the lateral axis through
the node, kg m^2) to the ``theta``-``theta`` entry of the global mass matrix. **A point
mass must sit on a node** (within ``1e-9`` of the beam's length): it is never moved
silently to the nearest node, since that would change the model with the mesh. Put
its station into ``station_m`` (:func:`uniform_mesh` gives a uniform mesh to start
from).

Modes
-----
The free-free problem ``K v = omega^2 M v`` is solved with ``scipy.linalg.eigh``
(symmetric-definite generalized problem, only the lowest eigenpairs). The two
lowest eigenvalues belong to the rigid-body modes (lateral translation and rotation)
and are ``0`` up to round-off; they are checked to be exactly two (both below
``RIGID_BODY_REL_TOL`` times the first elastic eigenvalue, or below the solver's
round-off level when that is larger, see :data:`RIGID_BODY_REL_TOL`; the third one
above) and dropped; a model failing the check raises ``ValueError``. The returned
elastic modes are mass-normalized (``V^T M V = I``, so a displacement entry is in
m / sqrt(kg) per unit modal coordinate, a slope entry in rad / sqrt(kg); the modal
coordinate is in m sqrt(kg)) and are orthogonal in mass to the rigid-body motions
(``R^T M V = 0`` for ``R`` the translation ``w = 1, theta = 0`` and the rotation
``w = x, theta = 1``: a bending mode carries no linear or angular momentum).
:func:`beam_matrices` gives ``K`` and ``M``, :attr:`BeamModes.dof_vectors` the ``V``.

Sign convention: each mode is signed so that its displacement at the base node
(``station_m[0]``) is ``> 0``. If that displacement is ``~0`` (``<= 1e-8`` times the
mode's largest displacement, e.g. a base on a node line), the largest-magnitude
displacement (the first one, scanning from the base, if several tie) is made
positive instead.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg

RIGID_BODY_REL_TOL = 1e-6
"""An eigenvalue ``lambda = omega^2`` with ``|lambda| <= RIGID_BODY_REL_TOL * lambda_1``
(``lambda_1`` the first elastic eigenvalue) is ~0: a rigid-body mode. The tolerance is
widened to the eigensolver's round-off level ``eps * lambda_bound`` when that is larger
(but never beyond :data:`RIGID_BODY_REL_TOL_MAX`), where ``lambda_bound =
ELEMENT_LAMBDA_MAX * max_e(EI_e / (m_e h_e^4))`` bounds the mesh's largest eigenvalue
from above (the element eigenvalue bound: an assembly's largest eigenvalue is at most
the largest of its elements', and point masses only lower it). The computed zeros are
``0.01-0.3 eps lambda_bound`` (measured, uniform beam): ``|lambda_rigid| / lambda_1``
is ~2e-10 for 20 elements, ~7e-9 for 60, ~3e-7 for 200, ~3e-5 for 1000 (it grows like
``n_el^4``, as ``lambda_max`` does)."""

RIGID_BODY_REL_TOL_MAX = 1e-3
"""Cap of the widened rigid-body tolerance, relative to the first elastic eigenvalue:
rigid-body eigenvalues larger than that mean the first elastic mode is not resolved
from round-off, and the model is refused as too ill-conditioned."""

ELEMENT_LAMBDA_MAX = 8400.0
"""Largest eigenvalue of one element's pencil ``(K_e, M_e)`` for ``h = EI = m = 1`` (its
eigenvalues are 0, 0, 720 and 8400; checked in the tests), so an element's largest is
``8400 EI / (m h^4)``, 1/s^2."""

NODE_REL_TOL = 1e-9
"""A point mass, or a station asked of :meth:`BeamModes.shape_at` beyond an end, within
``NODE_REL_TOL`` times the beam's length of a node (an end) is taken to be on it."""

BASE_ZERO_REL_TOL = 1e-8
"""A mode's base displacement ``<= BASE_ZERO_REL_TOL`` times its largest displacement
counts as zero for the sign convention."""

_K_UNIT = np.array(  # K_e h^3 / EI with the h powers split off (see _assemble)
    [[12.0, 6.0, -12.0, 6.0],
     [6.0, 4.0, -6.0, 2.0],
     [-12.0, -6.0, 12.0, -6.0],
     [6.0, 2.0, -6.0, 4.0]]
)
_M_UNIT = np.array(  # M_e 420 / (m h) with the h powers split off
    [[156.0, 22.0, 54.0, -13.0],
     [22.0, 4.0, 13.0, -3.0],
     [54.0, 13.0, 156.0, -22.0],
     [-13.0, -3.0, -22.0, 4.0]]
)
# power of h multiplying entry (i, j): one per rotation dof (local dofs 1 and 3) in i, j
_H_POWER = np.array([0, 1, 0, 1])[:, None] + np.array([0, 1, 0, 1])[None, :]


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True, eq=False)
class BeamModes:
    """Elastic bending modes of a free-free beam (the rigid-body modes excluded).

    Attributes
    ----------
    station_m : np.ndarray
        ``(n_nodes,)`` node stations, m, strictly increasing (from the base).
    omega_rad_s : np.ndarray
        ``(n_modes,)`` elastic natural (angular) frequencies, rad/s, increasing.
    shape : np.ndarray
        ``(n_nodes, n_modes)`` lateral displacement of each mode at the nodes, mass
        normalized (``phi^T M phi = 1``): m / sqrt(kg) per unit modal coordinate.
    slope : np.ndarray
        ``(n_nodes, n_modes)`` rotation ``d(shape)/d(station)`` at the nodes,
        rad / sqrt(kg) per unit modal coordinate.

    Notes
    -----
    The arrays are read-only copies. Equality is identity (``eq=False``: arrays do not
    compare to a single truth value).
    """

    station_m: np.ndarray
    omega_rad_s: np.ndarray
    shape: np.ndarray
    slope: np.ndarray

    def __post_init__(self) -> None:
        station = np.array(self.station_m, dtype=float)
        omega = np.array(self.omega_rad_s, dtype=float)
        shape = np.array(self.shape, dtype=float)
        slope = np.array(self.slope, dtype=float)
        if station.ndim != 1 or station.size < 2:
            raise ValueError(f"station_m must be 1-D with at least 2 nodes, got shape {station.shape}")
        if np.any(np.diff(station) <= 0.0):
            raise ValueError("station_m must be strictly increasing")
        if omega.ndim != 1:
            raise ValueError(f"omega_rad_s must be 1-D, got shape {omega.shape}")
        want = (station.size, omega.size)
        for name, arr in (("shape", shape), ("slope", slope)):
            if arr.shape != want:
                raise ValueError(f"{name} must have shape (n_nodes, n_modes) = {want}, got {arr.shape}")
        for arr in (station, omega, shape, slope):
            arr.setflags(write=False)
        object.__setattr__(self, "station_m", station)
        object.__setattr__(self, "omega_rad_s", omega)
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "slope", slope)

    @property
    def n_modes(self) -> int:
        """Number of elastic modes held."""
        return int(self.omega_rad_s.size)

    @property
    def frequency_hz(self) -> np.ndarray:
        """``(n_modes,)`` natural frequencies, Hz (``omega_rad_s / (2 pi)``)."""
        return self.omega_rad_s / (2.0 * math.pi)

    @property
    def dof_vectors(self) -> np.ndarray:
        """``(2 n_nodes, n_modes)`` mode vectors over all DOFs, ordered
        ``[w_0, theta_0, w_1, theta_1, ...]`` like the matrices of :func:`beam_matrices`
        (so ``dof_vectors.T @ M @ dof_vectors = I`` and ``dof_vectors.T @ K @
        dof_vectors = diag(omega_rad_s**2)``). Units as :attr:`shape` / :attr:`slope`."""
        v = np.empty((2 * self.station_m.size, self.n_modes))
        v[0::2] = self.shape
        v[1::2] = self.slope
        return v

    def shape_at(self, station_m: float | np.ndarray) -> np.ndarray:
        """Lateral displacement of every mode at any station(s).

        Parameters
        ----------
        station_m : float or array_like
            Station(s), m, within ``[station_m[0], station_m[-1]]``.

        Returns
        -------
        np.ndarray
            ``(n_modes,)`` for a scalar station, ``(*station.shape, n_modes)`` otherwise;
            m / sqrt(kg) per unit modal coordinate. The element's own cubic Hermite
            field (the exact finite-element displacement, equal to :attr:`shape` at
            the nodes, C1 across them).

        Raises
        ------
        ValueError
            A station outside the beam or not finite.
        """
        return self._field(station_m, derivative=False)

    def slope_at(self, station_m: float | np.ndarray) -> np.ndarray:
        """Rotation ``d(shape)/d(station)`` of every mode at any station(s).

        The derivative of the Hermite field of :meth:`shape_at` (equal to :attr:`slope`
        at the nodes), rad / sqrt(kg) per unit modal coordinate; the argument, the
        shape of the result and the errors are those of :meth:`shape_at`.

        Parameters
        ----------
        station_m : float or array_like
            Station(s), m, within ``[station_m[0], station_m[-1]]``.

        Returns
        -------
        np.ndarray
            ``(n_modes,)`` for a scalar station, ``(*station.shape, n_modes)`` otherwise;
            rad / sqrt(kg) per unit modal coordinate.

        Raises
        ------
        ValueError
            A station outside the beam or not finite.
        """
        return self._field(station_m, derivative=True)

    def _field(self, station_m: float | np.ndarray, *, derivative: bool) -> np.ndarray:
        x = _as_float_array("station_m", station_m)
        if not np.all(np.isfinite(x)):
            raise ValueError("station_m must be finite")
        nodes = self.station_m
        x0, x1 = float(nodes[0]), float(nodes[-1])
        tol = NODE_REL_TOL * (x1 - x0)
        if np.any(x < x0 - tol) or np.any(x > x1 + tol):
            bad = float(x.flat[int(np.argmax((x < x0 - tol) | (x > x1 + tol)))])
            raise ValueError(f"station_m must be within the beam [{x0:g}, {x1:g}] m, got {bad:g}")
        xf = np.clip(x.ravel(), x0, x1)
        e = np.clip(np.searchsorted(nodes, xf, side="right") - 1, 0, nodes.size - 2)
        h = nodes[e + 1] - nodes[e]
        xi = (xf - nodes[e]) / h
        if derivative:
            n1 = (6.0 * xi * xi - 6.0 * xi) / h
            n2 = 1.0 - 4.0 * xi + 3.0 * xi * xi
            n3 = -n1
            n4 = 3.0 * xi * xi - 2.0 * xi
        else:
            n1 = 1.0 - 3.0 * xi * xi + 2.0 * xi**3
            n2 = h * (xi - 2.0 * xi * xi + xi**3)
            n3 = 1.0 - n1
            n4 = h * (xi**3 - xi * xi)
        out = (n1[:, None] * self.shape[e] + n2[:, None] * self.slope[e]
               + n3[:, None] * self.shape[e + 1] + n4[:, None] * self.slope[e + 1])
        return out.reshape(x.shape + (self.n_modes,))


# ------------------------------------------------------------------------------- mesh
def uniform_mesh(length_m: float, n_elements: int) -> np.ndarray:
    """Node stations of a uniform mesh of a beam from its base.

    Parameters
    ----------
    length_m : float
        Beam length, m, > 0 and finite.
    n_elements : int
        Number of elements, >= 1.

    Returns
    -------
    np.ndarray
        ``(n_elements + 1,)`` node stations ``0, L/n, ..., L``, m (the last exactly
        ``length_m``).

    Raises
    ------
    ValueError
        ``length_m`` not a finite positive number or ``n_elements`` not an integer >= 1.
    """
    length = _as_scalar("length_m", length_m)
    if not (math.isfinite(length) and length > 0.0):
        raise ValueError(f"length_m must be finite and > 0, got {length_m!r}")
    n = _as_int("n_elements", n_elements)
    if n < 1:
        raise ValueError(f"n_elements must be >= 1, got {n}")
    return np.linspace(0.0, length, n + 1)


# --------------------------------------------------------------------------- matrices
def beam_matrices(
    station_m: Sequence[float] | np.ndarray,
    mass_per_length_kgpm: float | Sequence[float] | np.ndarray,
    ei_Nm2: float | Sequence[float] | np.ndarray,
    *,
    point_masses: Iterable[Sequence[float]] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """Global stiffness and consistent mass matrices of the free beam.

    Parameters
    ----------
    station_m : array_like
        ``(n_el + 1,)`` node stations, m, finite, strictly increasing.
    mass_per_length_kgpm : float or array_like
        ``(n_el,)`` mass per unit length of each element, kg/m, finite, > 0 (a scalar
        is the same for every element).
    ei_Nm2 : float or array_like
        ``(n_el,)`` bending stiffness of each element, N m^2, finite, > 0 (a scalar
        is the same for every element).
    point_masses : iterable of tuple
        ``(station_m, mass_kg)`` or ``(station_m, mass_kg, rot_inertia_kgm2)``; each
        station must be a node (see the module notes); mass (kg) and rotary inertia
        (kg m^2) finite and >= 0.

    Returns
    -------
    stiffness : np.ndarray
        ``(2 n_nodes, 2 n_nodes)`` symmetric positive semi-definite (two zero
        eigenvalues, the rigid-body modes). DOFs ``[w_0, theta_0, w_1, ...]``; entries
        in N/m (w-w), N/rad (w-theta) and N m/rad (theta-theta).
    mass : np.ndarray
        ``(2 n_nodes, 2 n_nodes)`` symmetric positive definite; entries in kg, kg m and
        kg m^2 respectively.

    Raises
    ------
    ValueError
        Any input breaking the rules above (the message names the argument).
    """
    x, m, ei = _check_beam(station_m, mass_per_length_kgpm, ei_Nm2)
    masses = _check_point_masses(point_masses, x)
    return _assemble(x, m, ei, masses)


def _assemble(x: np.ndarray, m: np.ndarray, ei: np.ndarray,
              masses: list[tuple[int, float, float]]) -> tuple[np.ndarray, np.ndarray]:
    n_el = x.size - 1
    n_dof = 2 * (n_el + 1)
    h = np.diff(x)
    hp = h[:, None, None] ** _H_POWER  # (n_el, 4, 4) powers of h per entry
    ke = (ei / h**3)[:, None, None] * _K_UNIT * hp
    me = (m * h / 420.0)[:, None, None] * _M_UNIT * hp
    dof = 2 * np.arange(n_el)[:, None] + np.arange(4)[None, :]  # (n_el, 4) global dofs
    flat = (dof[:, :, None] * n_dof + dof[:, None, :]).ravel()
    size = n_dof * n_dof
    k = np.bincount(flat, weights=ke.ravel(), minlength=size).reshape(n_dof, n_dof)
    mm = np.bincount(flat, weights=me.ravel(), minlength=size).reshape(n_dof, n_dof)
    for node, mass_kg, inertia_kgm2 in masses:
        mm[2 * node, 2 * node] += mass_kg
        mm[2 * node + 1, 2 * node + 1] += inertia_kgm2
    return k, mm


# ------------------------------------------------------------------------------ modes
def beam_modes(
    station_m: Sequence[float] | np.ndarray,
    mass_per_length_kgpm: float | Sequence[float] | np.ndarray,
    ei_Nm2: float | Sequence[float] | np.ndarray,
    *,
    point_masses: Iterable[Sequence[float]] = (),
    n_modes: int = 3,
) -> BeamModes:
    """Lowest elastic bending modes of a free-free Euler-Bernoulli beam.

    Parameters
    ----------
    station_m : array_like
        ``(n_el + 1,)`` node stations, m, finite, strictly increasing, from the base
        (``station_m[0]``, conventionally 0).
    mass_per_length_kgpm : float or array_like
        ``(n_el,)`` mass per unit length of each element (constant in the element),
        kg/m, finite, > 0; a scalar is the same for every element.
    ei_Nm2 : float or array_like
        ``(n_el,)`` bending stiffness of each element (constant in the element),
        N m^2, finite, > 0; a scalar is the same for every element.
    point_masses : iterable of tuple
        ``(station_m, mass_kg)`` or ``(station_m, mass_kg, rot_inertia_kgm2)``, each at
        a node (within ``NODE_REL_TOL`` of the length; never moved to the nearest
        node), mass kg and rotary inertia kg m^2 finite and >= 0.
    n_modes : int
        Number of elastic modes returned, ``1 <= n_modes <= 2 n_el`` (the model's
        ``2 n_nodes`` DOFs less the two rigid-body modes). Only the lowest few are
        accurate: the error of a frequency falls like ``n_el^-4``, and grows with the
        mode number. The round-off of the eigensolver, ``~eps lambda_max ~ n_el^4``,
        grows the other way and takes over beyond ~60 elements (uniform beam, first
        frequency, measured: relative error 2e-6 with 20 elements, 2e-8 with 64,
        4e-7 with 200, 2.5e-4 with 1000).

    Returns
    -------
    BeamModes
        The first ``n_modes`` elastic modes (rigid-body modes dropped), frequencies
        increasing, mass-normalized, signed by the module's convention (displacement
        at the base ``> 0``; if it is ~0, the largest-magnitude displacement ``> 0``).

    Raises
    ------
    ValueError
        An input breaking the rules above (the message names the argument and the
        rule), or an eigenproblem so ill-conditioned (e.g. ``ei_Nm2`` spanning many
        orders of magnitude) that the rigid-body modes are not exactly the two
        lowest, ~zero, eigenvalues.
    """
    x, m, ei = _check_beam(station_m, mass_per_length_kgpm, ei_Nm2)
    masses = _check_point_masses(point_masses, x)
    n = _as_int("n_modes", n_modes)
    n_el = x.size - 1
    if not 1 <= n <= 2 * n_el:
        raise ValueError(f"n_modes must be between 1 and 2 * n_elements = {2 * n_el} "
                         f"(the elastic modes of a {n_el}-element model), got {n}")
    k, mm = _assemble(x, m, ei, masses)
    n_dof = k.shape[0]
    # two rigid-body modes, the n wanted, and one more (if any) to check the count
    last = min(n + 2, n_dof - 1)
    try:
        lam, vec = scipy.linalg.eigh(k, mm, subset_by_index=[0, last], check_finite=False)
    except np.linalg.LinAlgError as exc:  # pragma: no cover - M is PD for valid input
        raise ValueError(f"the beam's eigenproblem could not be solved ({exc}); the mass "
                         f"matrix is numerically singular (check the input ranges)") from exc
    h = np.diff(x)
    _check_rigid_body(lam, ELEMENT_LAMBDA_MAX * float(np.max(ei / (m * h**4))))
    lam_el = lam[2:2 + n]
    v = _without_rigid_body(vec[:, 2:2 + n], mm, x)
    v = v * _mode_signs(v[0::2])
    return BeamModes(station_m=x, omega_rad_s=np.sqrt(lam_el), shape=v[0::2], slope=v[1::2])


def _without_rigid_body(v: np.ndarray, mm: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The elastic mode vectors ``v`` (columns, all DOFs) cleared of the rigid-body motions.

    Round-off leaves a component along the rigid-body motions in the elastic vectors
    (~eps lambda_max / lambda_1: measured 2e-9 of R^T M v for 48 non-uniform
    elements): project it out against the exact rigid-body vectors (K R = 0), then
    renormalize (eigh's vectors are M-normalized; the projection changes that by as
    little). Bending modes then carry no linear or angular momentum to ~1e-15.
    """
    r = np.zeros((mm.shape[0], 2))
    r[0::2, 0] = 1.0  # translation: w = 1, theta = 0
    r[0::2, 1] = x - x[0]  # rotation about the base: w = x - x_0, theta = 1
    r[1::2, 1] = 1.0
    mr = mm @ r
    v = v - r @ np.linalg.solve(r.T @ mr, mr.T @ v)
    return v / np.sqrt(np.einsum("ij,ij->j", v, mm @ v))


def _mode_signs(shape: np.ndarray) -> np.ndarray:
    """Signs (+1/-1, ``(n_modes,)``) making each column's base displacement positive.

    A column whose base entry (row 0) is ``<= BASE_ZERO_REL_TOL`` times its largest
    magnitude is signed by its largest-magnitude entry instead (the first, from the
    base, of equal ones).
    """
    ref = shape[0]
    small = np.abs(ref) <= BASE_ZERO_REL_TOL * np.max(np.abs(shape), axis=0)
    if np.any(small):
        big = shape[np.argmax(np.abs(shape), axis=0), np.arange(shape.shape[1])]
        ref = np.where(small, big, ref)
    return np.where(ref < 0.0, -1.0, 1.0)


def _check_rigid_body(lam: np.ndarray, lambda_bound: float) -> None:
    """Check that exactly the two lowest eigenvalues are the rigid-body modes' zeros.

    Parameters
    ----------
    lam : np.ndarray
        The lowest eigenvalues ``omega^2`` (at least 3, ascending), rad^2/s^2.
    lambda_bound : float
        An upper bound of the model's largest eigenvalue, rad^2/s^2 (sets the
        round-off level, see :data:`RIGID_BODY_REL_TOL`).

    Raises
    ------
    ValueError
        Not exactly two eigenvalues are ~0: it must be ``|lam[0]|, |lam[1]| <=
        tol(lam[2])`` and, when a fourth eigenvalue is given, ``lam[2] > tol(lam[3])``,
        with ``tol(ref) = min(max(RIGID_BODY_REL_TOL * ref, eps * lambda_bound),
        RIGID_BODY_REL_TOL_MAX * ref)``.
    """
    round_off = float(np.finfo(float).eps) * lambda_bound

    def zero_tol(ref: float) -> float:
        return min(max(RIGID_BODY_REL_TOL * ref, round_off), RIGID_BODY_REL_TOL_MAX * ref)

    first = float(lam[2]) if lam.size > 2 else 0.0
    tol = zero_tol(first)
    ok = first > 0.0 and bool(np.all(np.abs(lam[:2]) <= tol))
    if ok and lam.size > 3:
        ok = first > zero_tol(float(lam[3]))
    if not ok:
        raise ValueError(
            "the free-free beam must have exactly two rigid-body modes (eigenvalues ~0, "
            f"here |omega^2| <= {tol:.3g} rad^2/s^2, relative to the first elastic one); "
            f"the lowest eigenvalues omega^2 are {np.array2string(lam[:4], precision=4)} "
            f"rad^2/s^2 (eigensolver round-off ~{round_off:.3g}): the model is too "
            "ill-conditioned (check the ranges of ei_Nm2, mass_per_length_kgpm, "
            "point_masses and of the element lengths)")


# ------------------------------------------------------------------------- validation
def _as_float_array(name: str, value: object) -> np.ndarray:
    """``value`` as a float array; only real numbers (not strings, None, bools, ...)."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:  # e.g. ragged nested lists
        raise ValueError(f"{name} must be a number or an array of numbers, got {value!r}") from exc
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be a number or an array of numbers, got {value!r}")
    return arr.astype(float)


def _as_scalar(name: str, value: object) -> float:
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a number, got {value!r}")
    arr = _as_float_array(name, value)
    if arr.ndim != 0:
        raise ValueError(f"{name} must be a scalar, got an array of shape {arr.shape}")
    return float(arr)


def _as_int(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    return int(value)


def _check_beam(station_m: object, mass_per_length_kgpm: object,
                ei_Nm2: object) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = _as_float_array("station_m", station_m)
    if x.ndim != 1 or x.size < 2:
        raise ValueError(f"station_m must be a 1-D array of at least 2 node stations (one "
                         f"element), got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        i = int(np.argmin(np.isfinite(x)))
        raise ValueError(f"station_m must be finite, got {x[i]} at node {i}")
    dx = np.diff(x)
    if np.any(dx <= 0.0):
        i = int(np.argmax(dx <= 0.0))
        raise ValueError(f"station_m must be strictly increasing, got station_m[{i + 1}] = "
                         f"{x[i + 1]:g} <= station_m[{i}] = {x[i]:g}")
    n_el = x.size - 1
    out = []
    for name, value, unit in (("mass_per_length_kgpm", mass_per_length_kgpm, "kg/m"),
                              ("ei_Nm2", ei_Nm2, "N m^2")):
        a = _as_float_array(name, value)
        if a.ndim == 0:
            a = np.full(n_el, float(a))
        if a.ndim != 1 or a.size != n_el:
            raise ValueError(f"{name} must have one value per element, len(station_m) - 1 = "
                             f"{n_el}, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            i = int(np.argmin(np.isfinite(a)))
            raise ValueError(f"{name} must be finite, got {a[i]} at element {i}")
        if np.any(a <= 0.0):
            i = int(np.argmax(a <= 0.0))
            raise ValueError(f"{name} must be > 0 everywhere, got {a[i]:g} {unit} at element {i}")
        out.append(a)
    return x, out[0], out[1]


def _check_point_masses(point_masses: object, x: np.ndarray) -> list[tuple[int, float, float]]:
    """Validate the point masses; ``[(node index, mass_kg, rot_inertia_kgm2), ...]``."""
    if isinstance(point_masses, (str, bytes)) or not isinstance(point_masses, Iterable):
        raise ValueError(f"point_masses must be an iterable of (station_m, mass_kg[, "
                         f"rot_inertia_kgm2]) tuples, got {point_masses!r}")
    tol = NODE_REL_TOL * float(x[-1] - x[0])
    out: list[tuple[int, float, float]] = []
    for i, entry in enumerate(point_masses):
        where = f"point_masses[{i}]"
        try:
            values = [float(v) for v in entry]
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where} must be (station_m, mass_kg) or (station_m, mass_kg, "
                             f"rot_inertia_kgm2) numbers, got {entry!r}") from exc
        if len(values) not in (2, 3):
            raise ValueError(f"{where} must have 2 or 3 entries (station_m, mass_kg[, "
                             f"rot_inertia_kgm2]), got {len(values)}")
        station, mass = values[0], values[1]
        inertia = values[2] if len(values) == 3 else 0.0
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"{where} must be finite, got {tuple(values)}")
        if mass < 0.0:
            raise ValueError(f"{where} mass_kg must be >= 0, got {mass:g}")
        if inertia < 0.0:
            raise ValueError(f"{where} rot_inertia_kgm2 must be >= 0, got {inertia:g}")
        node = int(np.argmin(np.abs(x - station)))
        if abs(x[node] - station) > tol:
            raise ValueError(f"{where} station_m = {station:g} m is not a node of station_m "
                             f"(nearest node {node} at {x[node]:g} m): point masses are not "
                             f"moved to the nearest node, add the station to station_m")
        out.append((node, mass, inertia))
    return out

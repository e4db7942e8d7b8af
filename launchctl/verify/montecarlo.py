"""Dispersed nonlinear Monte Carlo and frequency-domain robustness studies.

Nonlinear: :func:`run_one` is the campaign engine's run function
(:mod:`launchctl.campaign.runner`): one dispersed verification flight (sensors and
estimator in the loop, every disturbance and the drawn winds on) from the run's
``numpy.random.SeedSequence``; its children ``(.., 0)`` draw the dispersions and
``(.., 1)`` seed the plant noise (and, as stream 1 of that seed, the sensors).

Frequency domain: :func:`frequency_mc` evaluates the margins of dispersed linear
models (each draw re-trimmed and re-linearized along its own nominal flight) with the
nominal schedule; :func:`tornado` moves one parameter at a time to its +-3-sigma
value and records each margin's change.
"""

from __future__ import annotations

import hashlib
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from launchctl.errors import ConfigError, SimulationError, TrimError
from launchctl.laws import get_law
from launchctl.vehicle.config import Vehicle, load_vehicle
from launchctl.vehicle.dispersions import PARAMETERS, apply, draw

HISTORY_SIGNALS = ("attitude_error_deg", "alpha_deg", "qalpha_kPa_deg", "nozzle_angle_deg")
SUMMARY_KEYS = ("burnout_altitude_m", "burnout_speed_mps", "burnout_flight_path_angle_deg",
                "burnout_downrange_m", "max_angle_error_deg", "rms_angle_error_deg", "max_alpha_deg",
                "max_qalpha_Pa_deg", "max_lift_N", "max_nozzle_angle_deg", "saturation_fraction",
                "max_abs_x_m", "error_index", "min_mach", "max_mach", "aero_table_mach_min", "aero_table_mach_max")


#: Version of a campaign configuration. Version 2 (issue 18) embeds every input: the
#: resolved vehicle (its aero table inline), the gain schedule, the pitch program and the
#: bending filters, each with the SHA-256 of the file it was read from. Runs, resumes,
#: replays and reports use the embedded copies and never open a path stored in the store.
CONFIG_VERSION = 2

#: The file inputs of a campaign: configuration key, its ``*_path`` key, and what it is.
FILE_INPUTS = (("gains", "gains_path", "gains file"), ("program", "program_path", "pitch program"),
               ("bending_filter", "bending_filter_path", "bending filter file"))


#: The "kind" of a campaign configuration in its store: the file format's name, kept when the
#: module moved from ``launchctl.montecarlo`` to ``launchctl.verify.montecarlo`` (issue 16) so
#: that the stores written before still open and keep their configuration hash.
STORE_KIND = "launchctl.montecarlo"

def campaign_config(law: str, *, vehicle_path: str | None = None, gains_path: str | None = None,
                    program_path: str | None = None, history_rate_hz: float = 1.0,
                    requirements: Any = None, vehicle_set: Sequence[str] = (),
                    bending_filter_path: str | None = None,
                    path_labels: Mapping[str, str] | None = None) -> dict[str, Any]:
    """The JSON-able configuration of a campaign (its hash identifies the store).

    Every input is read once, here, and embedded (:data:`CONFIG_VERSION`): the vehicle as
    :meth:`Vehicle.to_dict` (its ``--set`` overrides applied, the aero table inline) under
    ``inputs.vehicle``, and each given file (gains, pitch program, bending filters) as its
    parsed JSON under ``inputs.<name>`` with the SHA-256 of its bytes under
    ``input_sha256.<name>``. A file edited in place between a run and its ``--resume``
    therefore changes the configuration, and the resume is refused naming that file; a
    replay or a report of a store copied elsewhere flies the embedded copies. The paths
    are kept for the record only.

    Parameters
    ----------
    law : str
        The registered control law every run flies.
    vehicle_path : str, optional
        The vehicle file (default: the built-in vehicle).
    gains_path : str, optional
        The gain schedule file (default: the law's built-in schedule).
    program_path : str, optional
        The pitch program file (default: the built-in program).
    history_rate_hz : float, optional
        Sample rate of the stored time histories, Hz, in [0.01, 100] (default 1).
    requirements : VerificationRequirements, optional
        The requirements each run is checked against; default
        :meth:`VerificationRequirements.dispersed`, the set of a flight in the dispersion
        table's wind environment.
    vehicle_set : sequence of str, optional
        The ``--set SECTION.KEY=VALUE`` overrides of the vehicle file (stored when given).
    bending_filter_path : str, optional
        The bending filters every run's law flies (issue 17).
    path_labels : mapping of str to str, optional
        What to record for a ``*_path`` key instead of the path the file was read from
        (``lvctl study`` records paths from its folder, which it builds elsewhere and swaps
        into place); the paths are for the record only.

    Returns
    -------
    dict
        ``kind``, ``version``, ``law``, the paths, ``vehicle_hash``, ``history_rate_hz``,
        ``requirements``, ``dispersions``, ``inputs`` (the embedded vehicle, dispersion
        order and files) and ``input_sha256``; every input is built once
        (:func:`campaign_inputs`) to check it.

    Raises
    ------
    ConfigError
        For an unknown law, a bad history rate, an unreadable or invalid input, or a
        ``path_labels`` key that is not a given path of the campaign.
    """
    from launchctl.io import MAX_JSON_ARTIFACT_BYTES, json_object, read_input_bytes
    from launchctl.verify.verification import VerificationRequirements

    get_law(law)  # a ConfigError naming the registered laws
    hr = history_rate_hz
    if isinstance(hr, bool) or not isinstance(hr, int | float) or not (math.isfinite(hr) and 0.01 <= hr <= 100):
        raise ConfigError(f"history_rate_hz must be in [0.01, 100] Hz (at least one sample per 100 s), got {hr!r}")
    veh = load_vehicle(vehicle_path, overrides=vehicle_set)
    req = requirements or VerificationRequirements.dispersed()
    paths = {"gains_path": gains_path, "program_path": program_path, "bending_filter_path": bending_filter_path}
    cfg: dict[str, Any] = {"kind": STORE_KIND, "version": CONFIG_VERSION, "law": law,
                           "vehicle_path": vehicle_path, "vehicle_hash": veh.config_hash(),
                           "gains_path": gains_path, "program_path": program_path,
                           "history_rate_hz": float(history_rate_hz), "requirements": asdict(req),
                           "dispersions": {d.name: d.to_dict() for d in veh.dispersions}}
    if vehicle_set:
        cfg["vehicle_set"] = list(vehicle_set)
    if bending_filter_path is not None:
        cfg["bending_filter_path"] = bending_filter_path
    # the stored JSON sorts keys; the draws follow the table's order, so it is kept beside it
    inputs: dict[str, Any] = {"vehicle": veh.to_dict(), "dispersion_order": [d.name for d in veh.dispersions]}
    digests: dict[str, str] = {}
    for key, pkey, what in FILE_INPUTS:
        path = paths[pkey]
        if path is None:
            continue
        raw = read_input_bytes(path, what, MAX_JSON_ARTIFACT_BYTES)  # one read: the hash is of what is parsed
        inputs[key] = json_object(raw, f"{what} {str(path)!r}")
        digests[key] = hashlib.sha256(raw).hexdigest()
    cfg["inputs"] = inputs
    cfg["input_sha256"] = digests
    for key, label in (path_labels or {}).items():
        if key not in ("vehicle_path", *paths) or cfg.get(key) is None:
            raise ConfigError(f"path_labels: {key!r} is not a path of this campaign")
        cfg[key] = str(label)
    campaign_inputs(cfg)  # every input built as each run builds it: a bad one fails here, not in run 0
    return cfg


@dataclass(frozen=True)
class CampaignInputs:
    """The inputs every run of a campaign flies, built from the copies embedded in its
    configuration (:func:`campaign_config`)."""

    vehicle: Vehicle
    schedule: Any  # launchctl.flight.control.GainSchedule
    program: Any  # launchctl.flight.guidance.GravityTurn, or None: the built-in program
    requirements: Any  # launchctl.verify.verification.VerificationRequirements
    bending_filter: Any  # launchctl.flight.bending_filter.BendingFilter or None


#: One configuration's built inputs (the configuration object itself is kept, so its
#: identity cannot be reused): a campaign's worker builds them once, not once a run.
_INPUTS_CACHE: list[Any] = []


def campaign_inputs(config: Mapping[str, Any]) -> CampaignInputs:
    """Build (and check) the inputs of a campaign from its embedded copies.

    Parameters
    ----------
    config : mapping
        A campaign configuration (:func:`campaign_config`); the inputs of the last one
        built are cached (by identity).

    Returns
    -------
    CampaignInputs
        The vehicle, the gain schedule (the law's built-in one when none is embedded), the
        program (None: the built-in one), the requirements and the bending filter (or None).

    Raises
    ------
    ConfigError
        For a configuration of another version (a store of an older launchctl, which
        named its inputs by path only), a missing or malformed embedded input, or an
        embedded vehicle whose hash is not the stored ``vehicle_hash`` (the store's
        configuration was edited). Each message names the input.
    """
    if _INPUTS_CACHE and _INPUTS_CACHE[0] is config:
        return _INPUTS_CACHE[1]
    from launchctl.flight.bending_filter import BendingFilter
    from launchctl.flight.control import gains_from_dict, make_controller
    from launchctl.flight.guidance import GravityTurn
    from launchctl.vehicle.config import vehicle_from_dict
    from launchctl.verify.verification import VerificationRequirements, default_schedule

    if config.get("version") != CONFIG_VERSION or not isinstance(config.get("inputs"), dict):
        raise ConfigError(f"campaign configuration version {config.get('version')!r} does not embed its inputs "
                          f"(this launchctl reads version {CONFIG_VERSION}): the campaign was made by an older "
                          "launchctl; run it again")
    inputs = config["inputs"]
    if not isinstance(inputs.get("vehicle"), dict):
        raise ConfigError("campaign configuration: inputs.vehicle is missing")
    from pathlib import Path

    vraw = dict(inputs["vehicle"])
    order = inputs.get("dispersion_order")
    table = vraw.get("dispersions")
    if not isinstance(order, list) or not isinstance(table, dict) or sorted(order) != sorted(table):
        raise ConfigError("campaign configuration: inputs.dispersion_order must list the names of "
                          "inputs.vehicle.dispersions")
    vraw["dispersions"] = {k: table[k] for k in order}  # the draws follow the table's order
    veh = vehicle_from_dict(vraw, Path("."), source=f"{config.get('vehicle_path') or '(built-in)'} "
                            "(embedded in the campaign)")
    if veh.config_hash() != config.get("vehicle_hash"):
        raise ConfigError(f"campaign configuration: the embedded vehicle hashes to {veh.config_hash()}, the "
                          f"campaign's vehicle_hash is {config.get('vehicle_hash')!r}")
    law = config["law"]
    for key, pkey, _what in FILE_INPUTS:
        if (config.get(pkey) is not None) != (key in inputs):
            raise ConfigError(f"campaign configuration: {pkey} and inputs.{key} must be given together")
    where = {key: f"{what} {str(config.get(pkey))!r}" for key, pkey, what in FILE_INPUTS}
    sched = gains_from_dict(inputs["gains"], where["gains"]) if "gains" in inputs else default_schedule(law)
    try:
        make_controller(law, sched, veh.nozzle.max_deflection_rad)  # the law of the schedule, its shape
    except ConfigError as exc:
        raise ConfigError(f"{where['gains'] if 'gains' in inputs else 'the built-in gains'}: {exc.message}") from None
    prog = GravityTurn.from_dict(inputs["program"], where["program"]) if "program" in inputs else None
    bf = (BendingFilter.from_dict(inputs["bending_filter"], where["bending_filter"])
          if "bending_filter" in inputs else None)
    req = VerificationRequirements.from_dict(config["requirements"])
    built = CampaignInputs(veh, sched, prog, req, bf)
    _INPUTS_CACHE[:] = [config, built]
    return built


def changed_inputs(stored: Mapping[str, Any], fresh: Mapping[str, Any]) -> list[str]:
    """What differs between a store's configuration and the one the command line gives now,
    in words (``gains file 'g.json' changed since the campaign began (sha256 1a2b.. -> 3c4d..)``):
    the message of a refused ``--resume``. Empty when they are equal.

    Parameters
    ----------
    stored : mapping
        The configuration stored with the campaign.
    fresh : mapping
        The configuration built from the command line now (:func:`campaign_config`).

    Returns
    -------
    list of str
        One sentence per difference: the version, each file input, the vehicle hash, then
        every other key (the embedded copies and dispersions are covered by the hashes).
    """
    out: list[str] = []
    if stored.get("version") != fresh.get("version"):
        return [f"the store's configuration is version {stored.get('version')!r}, this launchctl writes "
                f"{fresh.get('version')!r} (the store was made by an older launchctl)"]
    sd, fd = stored.get("input_sha256") or {}, fresh.get("input_sha256") or {}
    for key, pkey, what in FILE_INPUTS:
        if sd.get(key) != fd.get(key):
            if sd.get(key) and fd.get(key) and stored.get(pkey) == fresh.get(pkey):
                out.append(f"{what} {str(fresh.get(pkey))!r} changed since the campaign began "
                           f"(sha256 {sd[key][:12]} -> {fd[key][:12]})")
            else:
                out.append(f"{what}: the campaign used {stored.get(pkey) or 'none'}, now {fresh.get(pkey) or 'none'}")
    if stored.get("vehicle_hash") != fresh.get("vehicle_hash"):
        out.append(f"the vehicle {fresh.get('vehicle_path') or '(built-in)'} hashes to {fresh.get('vehicle_hash')}, "
                   f"the campaign's to {stored.get('vehicle_hash')}")
    for key in sorted(set(stored) | set(fresh)):
        if key not in ("inputs", "input_sha256", "vehicle_hash", "version", "dispersions") and \
                key not in {p for _, p, _ in FILE_INPUTS} and stored.get(key) != fresh.get(key):
            out.append(f"{key}: the campaign's {_short(stored.get(key))}, now {_short(fresh.get(key))}")
    return out


def _short(v: Any) -> str:
    import json

    t = json.dumps(v, sort_keys=True)
    return t if len(t) <= 60 else t[:57] + "..."


def run_seed_children(seed_seq: np.random.SeedSequence) -> tuple[np.random.SeedSequence, np.random.SeedSequence]:
    """A run's two independent seeds: the dispersion draw's and the noise's (its spawn key
    extended by 0 and 1), so a replay redraws both from the run's stored seed.

    Parameters
    ----------
    seed_seq : numpy.random.SeedSequence
        The run's seed.

    Returns
    -------
    draw_seed, noise_seed : numpy.random.SeedSequence
        Same entropy, spawn keys extended by 0 (the dispersion draw) and 1 (the noise).
    """
    base = tuple(seed_seq.spawn_key)
    return (np.random.SeedSequence(seed_seq.entropy, spawn_key=base + (0,)),
            np.random.SeedSequence(seed_seq.entropy, spawn_key=base + (1,)))


#: Status of a run whose dispersion draw leaves the valid range of the vehicle (a CG beyond
#: the vehicle, an initial attitude at or beyond 90 deg, ...): it is stored as a failed run
#: (every requirement failed, metrics null, ``metrics["message"]`` names the drawn
#: parameter and the rule it broke), so the campaign goes on and a resume skips it.
INVALID_DRAW = "invalid_draw"
#: Status of a frequency-domain model whose drawn vehicle cannot be trimmed or linearized.
LINEARIZATION_FAILED = "linearization_failed"


def _apply_checked(veh: Vehicle, d: Mapping[str, np.ndarray]) -> tuple[Vehicle, dict[str, Any]]:
    """:func:`launchctl.vehicle.dispersions.apply`, and the drawn initial state checked as a flight checks it."""
    from launchctl.flight.sim import initial_state

    vd, init = apply(veh, dict(d))
    initial_state(init["euler0_rad"], init["omega0_B_rad_s"])  # e.g. |theta| < 90 deg
    return vd, init


def _invalid_draw(veh: Vehicle, d: Mapping[str, np.ndarray], exc: ConfigError, req: Any,
                  seed: int) -> dict[str, Any]:
    """The result of a run whose draw is invalid (:data:`INVALID_DRAW`)."""
    from launchctl.flight.guidance import BurnoutTarget

    culprit = ""
    for name, v in d.items():  # the parameter that breaks the rule alone, if one does
        try:
            _apply_checked(veh, {name: v})
        except ConfigError:
            vals = ", ".join(f"{float(x):.6g}" for x in v)
            culprit = f"draw.{name} = {vals if len(v) == 1 else '[' + vals + ']'} {PARAMETERS[name][0]} gives "
            break
    metrics: dict[str, Any] = {k: None for k in SUMMARY_KEYS}
    metrics["status"] = INVALID_DRAW
    metrics["noise_seed"] = seed
    metrics["message"] = f"invalid draw: {culprit}{exc.message}"
    for k, v in d.items():
        for i, x in enumerate(v):
            metrics[f"draw.{k}[{i}]" if len(v) > 1 else f"draw.{k}"] = float(x)
    passes = {k: False for k in req.check({}, BurnoutTarget(), veh.nozzle.max_deflection_rad)}
    return {"status": INVALID_DRAW, "metrics": metrics, "passes": passes, "histories": {}}


def dispersed_flight(config: Mapping[str, Any], seed_seq: np.random.SeedSequence, *,
                     diagnostics: bool = False) -> tuple[Any, dict[str, np.ndarray], int]:
    """The flight of one run of a campaign: ``(verify run, draws, noise seed)``.

    The dispersions are drawn from the run's first seed child, the plant and sensor noise
    seeded from the second (:func:`run_seed_children`); the inputs are the copies
    embedded in ``config`` (:func:`campaign_inputs`).

    Parameters
    ----------
    config : mapping
        The campaign configuration (:func:`campaign_config`).
    seed_seq : numpy.random.SeedSequence
        The run's seed.
    diagnostics : bool, optional
        Keep the records a Rerun recording wants (a replay writes one; the flight is the
        same). Default False.

    Returns
    -------
    run : VerificationRun
        The dispersed flight with its metrics and verdicts (:func:`verify_run`).
    draws : dict of str to numpy.ndarray
        The drawn dispersions (:func:`launchctl.vehicle.dispersions.draw`).
    noise_seed : int
        The seed of the plant and sensor noise (31 bits).

    Raises
    ------
    ConfigError
        For a draw outside the valid range: the error of the rule it broke, with the draws
        on it as ``exc.draws`` and the seed as ``exc.seed``.
    """
    from launchctl.verify.verification import verify_run

    inp = campaign_inputs(config)
    s_disp, s_noise = run_seed_children(seed_seq)
    d = draw(inp.vehicle, np.random.default_rng(s_disp))
    seed = int(s_noise.generate_state(1)[0] & 0x7FFFFFFF)
    try:
        vd, init = _apply_checked(inp.vehicle, d)
    except ConfigError as exc:
        exc.draws, exc.seed = d, seed  # type: ignore[attr-defined]
        raise
    run = verify_run(config["law"], vehicle=vd, schedule=inp.schedule, program=inp.program, seed=seed,
                     requirements=inp.requirements, diagnostics=diagnostics, euler0_rad=init["euler0_rad"],
                     omega0_B_rad_s=init["omega0_B_rad_s"], bending_filter=inp.bending_filter)
    return run, d, seed


def run_one(index: int, seed_seq: np.random.SeedSequence, config: dict[str, Any]) -> dict[str, Any]:
    """One dispersed verification flight of a campaign (:func:`dispersed_flight`) as the
    campaign engine stores it: status, summary metrics, draws, requirement verdicts and
    the histories at ``history_rate_hz``. An invalid draw is a failed run
    (:data:`INVALID_DRAW`), and the campaign goes on.

    Parameters
    ----------
    index : int
        The run's index in the campaign (the engine's signature; not used by the flight).
    seed_seq : numpy.random.SeedSequence
        The run's seed.
    config : dict
        The campaign configuration (:func:`campaign_config`).

    Returns
    -------
    dict
        ``status`` (the flight's, or :data:`INVALID_DRAW`), ``metrics`` (the
        :data:`SUMMARY_KEYS`, None when not finite; ``status``, ``noise_seed`` and the
        draws as ``draw.<name>`` or ``draw.<name>[i]``), ``passes`` (requirement to bool)
        and ``histories`` (each of :data:`HISTORY_SIGNALS` as ``(t_s, values)`` arrays;
        empty for an invalid draw).
    """
    try:
        run, d, seed = dispersed_flight(config, seed_seq)
    except ConfigError as exc:
        if not hasattr(exc, "draws"):
            raise
        inp = campaign_inputs(config)
        return _invalid_draw(inp.vehicle, exc.draws, exc, inp.requirements, exc.seed)  # type: ignore[attr-defined]
    r = run.result
    m = run.metrics
    metrics: dict[str, Any] = {k: (float(m[k]) if m.get(k) is not None and math.isfinite(float(m[k])) else None)
                               for k in SUMMARY_KEYS}
    metrics["status"] = r.status
    metrics["noise_seed"] = seed
    # the drawn dispersions, as metrics "draw.<name>" (components "draw.<name>[i]")
    for k, v in d.items():
        for i, x in enumerate(v):
            metrics[f"draw.{k}[{i}]" if len(v) > 1 else f"draw.{k}"] = float(x)
    # time histories at history_rate_hz for the envelopes
    rate = float(config.get("history_rate_hz", 1.0))
    every = max(1, min(len(r.t), int(round(1.0 / (rate * (r.t[1] - r.t[0])))))) if len(r.t) > 1 else 1
    idx = np.arange(0, len(r.t), every)
    from launchctl.flight.metrics import angle_errors_rad

    err = np.degrees(np.linalg.norm(angle_errors_rad(r), axis=1))
    alpha = np.degrees(r["alpha_rad"])
    hist = {"attitude_error_deg": (r.t[idx], err[idx]), "alpha_deg": (r.t[idx], alpha[idx]),
            "qalpha_kPa_deg": (r.t[idx], (r["dynamic_pressure_Pa"] * alpha / 1000.0)[idx]),
            "nozzle_angle_deg": (r.t[idx], np.degrees(np.abs(r.nozzle_rad[idx]).max(axis=1)))}
    return {"status": r.status, "metrics": metrics, "passes": run.passes, "histories": hist}


# ------------------------------------------------------------------ frequency domain
MARGIN_NAMES = ("gain_margin_lower_dB", "gain_margin_upper_dB", "phase_margin_deg", "delay_margin_s",
                "disk_margin_alpha")


#: Views of the frequency-domain studies: ``flown`` (the loop that flies, every break point,
#: guidance and every channel closed: :func:`launchctl.design.flown.analyse_flown`) or
#: ``alone`` (each channel at its nozzle command with the reference held).
MARGIN_VIEWS = ("flown", "alone")


def _margins_of(vehicle: Vehicle, law: str, times: list[float], schedule: Any, program: Any,
                view: str = "flown") -> dict[str, Any]:
    from launchctl.design.synthesis import analyse
    from launchctl.linear.linearize import linearize_path

    if view not in MARGIN_VIEWS:
        raise ConfigError(f"view must be one of {', '.join(MARGIN_VIEWS)}, got {view!r}")
    path = linearize_path(vehicle, times, program=program)
    worst: dict[str, Any] = {}
    if view == "flown":
        from launchctl.design.flown import FlownLoopConfig, analyse_flown

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fa = analyse_flown(path, schedule, None, FlownLoopConfig.from_vehicle(vehicle), mimo=False)
        for k in MARGIN_NAMES:
            fvals: list[tuple[float, float, str]] = []
            for s in fa.slices:
                for pnt, mm in s.siso.items():
                    fv = float(getattr(mm, k))
                    fvals.append((fv if math.isfinite(fv) else (-math.inf if not mm.closed_loop_stable else math.inf),
                                  s.t_s, pnt))
            fw, ft, fp = min(fvals)
            worst[k] = {"value": fw, "t_s": ft, "loop": fp}
        return {"worst": worst, "all_pass": fa.all_pass, "view": view,
                "failures": sorted({(f["t_s"], f["point"]) for f in fa.failures()})}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = analyse(path, schedule)
    for k in MARGIN_NAMES:
        vals = []
        for (i, lp), mm in res.margins.items():
            v = float(getattr(mm, k))
            vals.append((v if math.isfinite(v) else (-math.inf if not mm.closed_loop_stable else math.inf), i, lp))
        v, i, lp = min(vals)
        worst[k] = {"value": v, "t_s": path.slices[i].data["t_s"], "loop": lp}
    return {"worst": worst, "all_pass": res.all_pass, "view": view,
            "failures": sorted({(path.slices[i].data["t_s"], lp) for (i, lp), p in res.passes.items()
                                if not all(p.values())})}


def default_margin_times(vehicle: Vehicle | None = None, program: Any = None) -> list[float]:
    """Ten slices for the robustness studies: 5 s, Ma 0.5, 0.8, 1, max q, and every 30 s after.

    Parameters
    ----------
    vehicle : Vehicle, optional
        The vehicle of the nominal flight (default: the built-in one).
    program : launchctl.flight.guidance.GravityTurn, optional
        The pitch program (default: the built-in one).

    Returns
    -------
    list of float
        Flight times, s, sorted, rounded to 0.01 s: 5, the times of Mach 0.5, 0.8 and 1 and
        of max q on the nominal flight, then 120, 150, 180, 210 and 235.
    """
    from launchctl.flight.guidance import default_program, fly_nominal
    from launchctl.flight.metrics import flight_metrics

    r = fly_nominal(program if program is not None else default_program(), vehicle)
    m = flight_metrics(r)
    mach = r["mach"]
    ts = [5.0, float(np.interp(0.5, mach[:9000], r.t[:9000])), float(np.interp(0.8, mach[:9000], r.t[:9000])),
          float(m["mach1_time_s"]), float(m["time_of_max_dynamic_pressure_s"]), 120.0, 150.0, 180.0, 210.0, 235.0]
    return sorted(round(t, 2) for t in ts)


def frequency_mc(law: str, n: int, seed: int, *, vehicle: Vehicle | None = None, times: list[float] | None = None,
                 schedule: Any = None, program: Any = None, view: str = "flown") -> dict[str, Any]:
    """Worst margins of ``n`` dispersed linear models (nominal schedule), per margin.

    Each row of ``runs`` has a ``status``: ``"ok"``, :data:`INVALID_DRAW` (the draw leaves
    the vehicle's valid range, as in a nonlinear campaign) or :data:`LINEARIZATION_FAILED`
    (no nominal flight or trim of the drawn vehicle); a failed row has ``worst`` None,
    ``all_pass`` False and a ``message``, and the study goes on. ``worst`` is over the
    ``"ok"`` models (value -inf, run None when there is none); ``pass_fraction`` counts the
    failed ones as failing; ``status_counts`` counts each status.

    ``view="flown"`` (default): the loop that flies, every break point (the nozzle commands
    and the sensed angles and rates), guidance and every channel closed; ``"alone"``: each
    attitude channel at its nozzle command with the reference held. ``loop`` in the worst
    rows names the break point (flown) or the channel (alone).

    Parameters
    ----------
    law : str
        The registered control law.
    n : int
        Number of dispersed models.
    seed : int
        Seed of the study (model ``k`` draws from child ``k`` of ``SeedSequence(seed)``,
        as a campaign's run ``k``).
    vehicle : Vehicle, optional
        The nominal vehicle (default: the built-in one).
    times : list of float, optional
        Slice times, s (default :func:`default_margin_times`).
    schedule : launchctl.flight.control.GainSchedule, optional
        The gain schedule (default: the law's built-in one).
    program : launchctl.flight.guidance.GravityTurn, optional
        The pitch program (default: the built-in one).
    view : str, optional
        ``flown`` (default) or ``alone``.

    Returns
    -------
    dict
        ``law``, ``n``, ``seed``, ``view``, ``times_s``, ``runs`` (per model ``index``,
        ``status``, ``draws``, ``worst`` per margin and ``all_pass``), ``worst`` (per margin
        of :data:`MARGIN_NAMES`: ``value``, ``run``, ``t_s``, ``loop``), ``pass_fraction``
        and ``status_counts``.
    """
    from launchctl.flight.guidance import default_program
    from launchctl.verify.verification import default_schedule

    veh = vehicle if vehicle is not None else load_vehicle()
    prog = program if program is not None else default_program()
    sched = schedule if schedule is not None else default_schedule(law)
    ts = times or default_margin_times(veh, prog)
    kids = np.random.SeedSequence(seed).spawn(n)
    rows: list[dict[str, Any]] = []
    for k, ss in enumerate(kids):
        d = draw(veh, np.random.default_rng(run_seed_children(ss)[0]))
        row: dict[str, Any] = {"index": k, "status": "ok", "draws": {name: v.tolist() for name, v in d.items()}}
        try:
            vd, _ = _apply_checked(veh, d)
        except ConfigError as exc:  # the draw left the valid range: a failed model, the study goes on
            rows.append({**row, "status": INVALID_DRAW, "message": f"invalid draw: {exc.message}", "worst": None,
                         "all_pass": False})
            continue
        try:
            out = _margins_of(vd, law, ts, sched, prog, view)
        except (TrimError, SimulationError) as exc:  # no nominal flight or trim of that vehicle to linearize
            rows.append({**row, "status": LINEARIZATION_FAILED, "message": str(exc).splitlines()[0][:300],
                         "worst": None, "all_pass": False})
            continue
        rows.append({**row, "worst": out["worst"], "all_pass": out["all_pass"]})
    ok = [r for r in rows if r["status"] == "ok"]
    worst: dict[str, Any] = {}
    for mname in MARGIN_NAMES:
        if not ok:
            worst[mname] = {"value": -math.inf, "run": None, "t_s": None, "loop": None}
            continue
        v, i = min((r["worst"][mname]["value"], r["index"]) for r in ok)
        worst[mname] = {"value": v, "run": i, "t_s": rows[i]["worst"][mname]["t_s"],
                        "loop": rows[i]["worst"][mname]["loop"]}
    return {"law": law, "n": n, "seed": seed, "view": view, "times_s": ts, "runs": rows, "worst": worst,
            "pass_fraction": float(np.mean([r["all_pass"] for r in rows])),
            "status_counts": {st: sum(r["status"] == st for r in rows) for st in sorted({r["status"] for r in rows})}}


def tornado(law: str, *, vehicle: Vehicle | None = None, times: list[float] | None = None,
            schedule: Any = None, program: Any = None) -> dict[str, Any]:
    """Each margin's worst value with each parameter alone at -3 and +3 sigma (or the bounds).

    Parameters with several components move them together; the wind azimuth is set to
    0 and pi (tailwind / headwind) with the wind peak at its 3-sigma; the winds are
    otherwise zero. Linear models have no turbulence or gust (they are frozen-time):
    those rows show the effect through the trim only.

    Parameters
    ----------
    law : str
        The registered control law.
    vehicle : Vehicle, optional
        The nominal vehicle (default: the built-in one); its dispersion table gives the
        parameters and their 3-sigma values.
    times, schedule
        As in :func:`frequency_mc`.
    program : launchctl.flight.guidance.GravityTurn, optional
        The pitch program (default: the built-in one).

    Returns
    -------
    dict
        ``law``, ``times_s``, ``nominal`` (worst value of each margin of
        :data:`MARGIN_NAMES`, flown loop) and ``rows``: per parameter ``name``, ``unit``,
        ``scale``, and the worst margins at ``minus`` and ``plus``. Parameters with no
        effect on a frozen-time attitude model (wind azimuth, turbulence, gusts, sensors,
        initial conditions) are skipped.
    """
    from launchctl.flight.guidance import default_program
    from launchctl.verify.verification import default_schedule

    veh = vehicle if vehicle is not None else load_vehicle()
    prog = program if program is not None else default_program()
    sched = schedule if schedule is not None else default_schedule(law)
    ts = times or default_margin_times(veh, prog)
    base = _margins_of(veh, law, ts, sched, prog)["worst"]
    rows = []
    for dsp in veh.dispersions:
        if dsp.name in ("wind_azimuth", "turbulence", "wind_gust", "sensor_noise", "sensor_bias",
                        "initial_attitude", "initial_rate"):
            continue  # no effect on a frozen-time linear model of the attitude loops
        ncomp = PARAMETERS[dsp.name][2]
        res = {}
        for sgn, lab in ((-1.0, "minus"), (1.0, "plus")):
            val = sgn * dsp.scale if dsp.distribution != "halfnormal" else (0.0 if sgn < 0 else dsp.scale)
            zero = {x.name: np.zeros(PARAMETERS[x.name][2]) for x in veh.dispersions}
            zero[dsp.name] = np.full(ncomp, val)
            if dsp.name == "wind_peak":
                zero["wind_azimuth"] = np.array([0.0 if sgn < 0 else math.pi])
                zero["wind_peak"] = np.array([dsp.scale])
            vd, _ = apply(veh, zero)
            res[lab] = _margins_of(vd, law, ts, sched, prog)["worst"]
        rows.append({"name": dsp.name, "unit": dsp.unit, "scale": dsp.scale,
                     "minus": {k: res["minus"][k]["value"] for k in MARGIN_NAMES},
                     "plus": {k: res["plus"][k]["value"] for k in MARGIN_NAMES}})
    return {"law": law, "times_s": ts, "nominal": {k: base[k]["value"] for k in MARGIN_NAMES}, "rows": rows}

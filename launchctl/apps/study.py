"""The main job: the full design-and-verification study on a vehicle (``lvctl study``).

Steps, each writing into the study folder:

1. target the gravity turn to the burnout target, with the closed-loop terminal guidance
   on (the study's ``pitch_program.json`` is rewritten by step 3 with the designed gains);
2. trim and linearize along it -> ``linear_path.npz``;
3. design the PID and UIR schedules and the guidance gains together, on the loop that
   flies (:func:`launchctl.design.system.design_to_fixed_point`, as ``lvctl design``) ->
   ``gains_pid.json``, ``gains_uir.json``, ``pitch_program.json``, ``design/``;
4. the margins of the loop that flies (guidance and every channel closed, every break
   point), their nonlinear confirmation by 6DoF flights, and the margin report of both
   laws -> ``margins/margin_report.html`` (+ .md, .json, PNGs);
5. nonlinear verification on noisy sensing and on truth, with Rerun recordings, and
   the linear-vs-nonlinear reference steps -> ``verification/``;
6. a small Monte Carlo campaign per law and its report -> ``montecarlo/``;
7. ``index.html`` linking everything, with the summary (also printed at the end).
"""

from __future__ import annotations

import contextlib
import html
import json
import sys
import time
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from launchctl.errors import ConfigError
from launchctl.io import atomic_write_text
from launchctl.vehicle.config import load_vehicle


class _Progress:
    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.t0 = time.perf_counter()
        self.steps: list[tuple[str, float]] = []

    def step(self, text: str) -> None:
        if not self.quiet:
            sys.stderr.write(f"[{time.perf_counter() - self.t0:6.1f} s] {text}\n")
            sys.stderr.flush()

    def done(self, name: str, t_start: float) -> None:
        self.steps.append((name, time.perf_counter() - t_start))

    @contextlib.contextmanager
    def stage(self, text: str, name: str) -> Iterator[None]:
        """A step of the study: ``text`` announced, its time recorded as ``name`` when it is done."""
        t_start = time.perf_counter()
        self.step(text)
        yield
        self.done(name, t_start)


def run_study(out_dir: str | Path, *, vehicle_path: str | None = None, force: bool = False,
              mc_runs: int = 16, workers: int = 2, seed: int = 1, quiet: bool = False,
              vehicle_set: Sequence[str] = (), requirements: str | Path | None = None) -> dict[str, Any]:
    """Run the whole study into ``out_dir`` (see module docstring); returns the summary.

    ``vehicle_set`` holds ``SECTION.KEY=VALUE`` overrides of the vehicle file (``--set``),
    applied to every step, the Monte Carlo campaigns included. The study is built in a
    sibling folder and swapped in whole when it is done (:func:`launchctl.io.publish_folder`):
    a kill or a failure leaves the old folder as it was; with ``force`` the study's own
    entries (:data:`STUDY_ENTRIES`) are replaced and any other file in the folder is kept.
    Every path the study records is relative to its folder. ``requirements``: a
    requirements file (:mod:`launchctl.apps.requirements`): the design and the flown margins
    use its ``[margins]``, the verification flights ``[verification.nominal]`` and the
    campaigns ``[verification.dispersed]`` (default: the built-in sets).

    Parameters
    ----------
    out_dir : str or pathlib.Path
        The study folder (created, with its parents, when missing). Its own
        ``vehicle.toml`` and ``requirements.toml`` are used when no others are given.
    vehicle_path : str, optional
        A vehicle file (default: the folder's ``vehicle.toml``, else the built-in vehicle).
    force : bool
        Replace the study's entries of a folder that is not empty.
    mc_runs : int
        Monte Carlo runs per law (>= 1, default 16).
    workers : int
        Worker processes of the campaigns and of the margin confirmation (>= 1, default 2).
    seed : int
        Seed of the verification flights and the campaigns (>= 0, default 1).
    quiet : bool
        No progress lines on stderr.
    vehicle_set : sequence of str
        ``SECTION.KEY=VALUE`` overrides of the vehicle file.
    requirements : str or pathlib.Path, optional
        A requirements file (default: the folder's ``requirements.toml``, else the
        built-in sets).

    Returns
    -------
    dict
        The study summary (also written as ``summary.json``): vehicle, configuration hash,
        seed, the results of each step (``target``, ``slices``, ``design``, ``joint_design``,
        ``flown``, ``confirmation``, ``verification``, ``montecarlo``, ...), ``timing_s``,
        ``total_s`` (s), the ``verdicts`` (:func:`study_verdicts`) and ``all_pass``.

    Raises
    ------
    ConfigError
        A bad ``mc_runs``, ``workers`` or ``seed``; ``out_dir`` is a file, or not empty
        without ``force``; or a bad vehicle or requirements file.
    """
    out = Path(out_dir)
    # every input is checked before anything is computed
    for name, v in (("mc_runs", mc_runs), ("workers", workers), ("seed", seed)):
        if isinstance(v, bool) or not isinstance(v, int) or v < (0 if name == "seed" else 1):
            raise ConfigError(f"{name} must be an integer >= {0 if name == 'seed' else 1}, got {v!r}")
    if out.exists() and not out.is_dir():
        raise ConfigError(f"study folder {str(out)!r} exists and is not a folder")
    from launchctl.apps.workspace import REQUIREMENTS_FILE, VEHICLE_FILE

    inputs = (VEHICLE_FILE, REQUIREMENTS_FILE)  # the folder's own inputs (a workspace: --study DIR)
    if out.exists() and any(p.name not in inputs for p in out.iterdir()) and not force:
        raise ConfigError(f"study folder {out} is not empty; pass --force to overwrite it")
    from launchctl.apps.requirements import load_requirements

    # the folder's vehicle.toml and requirements.toml are the study's unless others are given;
    # then they are kept as they are, else the study writes the ones it used
    own = {name: vehicle_path is None if name == VEHICLE_FILE else requirements is None for name in inputs}
    own = {name: v and (out / name).is_file() for name, v in own.items()}
    if own[VEHICLE_FILE]:
        vehicle_path = str(out / VEHICLE_FILE)
    if own[REQUIREMENTS_FILE]:
        requirements = str(out / REQUIREMENTS_FILE)
    reqs = load_requirements(requirements)
    veh = load_vehicle(vehicle_path, overrides=vehicle_set)
    # the study is built in a sibling folder and swapped in whole at the end (issue 18): a
    # kill leaves the old study or the new one; the user's other files in it are kept
    from launchctl.io import publish_folder

    done: dict[str, Any] = {}

    # a vehicle.toml the study wrote itself (its header says so) is rewritten with the --set
    # items applied; one the user put there is never touched
    mine = own[VEHICLE_FILE] and (out / VEHICLE_FILE).read_text(errors="replace").startswith(_VEHICLE_HEADER)
    written = tuple(name for name in inputs if not own[name] or (name == VEHICLE_FILE and vehicle_set and mine))

    def build(tmp: Path) -> None:
        from launchctl.apps.requirements import requirements_toml
        from launchctl.vehicle.config import vehicle_toml

        if VEHICLE_FILE in written:
            atomic_write_text(tmp / VEHICLE_FILE, vehicle_toml(
                veh, f"{_VEHICLE_HEADER[2:]} ({veh.name}; configuration {veh.config_hash()}), every key\n"
                     f"resolved from {vehicle_path or 'the built-in vehicle'}"
                     + (f" with --set {' '.join(vehicle_set)}" if vehicle_set else "")
                     + ". Commands given --study read it."))
        if REQUIREMENTS_FILE in written:
            atomic_write_text(tmp / REQUIREMENTS_FILE, requirements_toml(reqs))
        done["summary"] = _build_study(tmp, veh, vehicle_path, mc_runs, workers, seed, quiet, vehicle_set, reqs,
                                       vehicle_label=VEHICLE_FILE if own[VEHICLE_FILE] else vehicle_path)

    publish_folder(build, out, owned=STUDY_ENTRIES + written, parents=True)
    return done["summary"]


#: The first words of the vehicle.toml a study writes (its own product, not the user's file).
_VEHICLE_HEADER = "# The vehicle of this study"
#: The entries of a study folder (what ``--force`` replaces; anything else in it is kept).
STUDY_ENTRIES = ("pitch_program.json", "linear_path.npz", "gains_pid.json", "gains_uir.json", "design", "margins",
                 "verification", "montecarlo", "summary.json", "index.html")


def _relative(folder: Path, p: Any) -> Any:
    """``p`` relative to the study folder (the paths a study records stay right when it is
    swapped into place, moved or copied)."""
    if not p:
        return p
    try:
        return str(Path(p).resolve().relative_to(folder.resolve()))
    except ValueError:
        return str(p)


def _build_study(out: Path, veh: Any, vehicle_path: str | None, mc_runs: int, workers: int, seed: int,
                 quiet: bool, vehicle_set: Sequence[str], reqs: Any = None,
                 vehicle_label: str | None = None) -> dict[str, Any]:
    """The study's steps, writing into ``out`` (the sibling folder :func:`run_study` swaps in)."""
    from launchctl.apps.requirements import load_requirements

    reqs = reqs if reqs is not None else load_requirements(None)
    pr = _Progress(quiet)
    summary: dict[str, Any] = {"vehicle": veh.name, "config_hash": veh.config_hash(), "seed": seed,
                               "vehicle_file": vehicle_label, "vehicle_set": list(vehicle_set),
                               "requirements_file": reqs.source}
    with pr.stage("1/6 targeting the gravity turn to the burnout target", "targeting"):
        tres = _study_target(out, veh, summary)
    with pr.stage("2/6 trimming and linearizing along the path", "linearization"):
        path = _study_linearize(out, veh, tres.program, summary)
    with pr.stage("3/6 designing the PID and UIR schedules and the guidance gains together (the loop that flies)",
                  "design"):
        designs, program, path = _study_design(out, veh, tres, path, reqs, summary)
    with pr.stage("4/6 margins of the loop that flies (guidance and every channel closed) and the margin report",
                  "margin report"):
        _study_margins(out, veh, designs, program, path, workers, pr, summary)
    with pr.stage("5/6 nonlinear verification (noisy sensing + Kalman filter, and truth), Rerun logs, steps",
                  "verification"):
        _study_verification(out, veh, designs, program, tres, seed, reqs, summary)
    with pr.stage(f"6/6 Monte Carlo: {mc_runs} dispersed flights per law on {workers} worker(s)", "Monte Carlo"):
        summary["montecarlo"] = _montecarlo(out, veh, vehicle_path, designs, program, mc_runs, workers, seed, quiet,
                                            vehicle_set, reqs.dispersed)

    summary["timing_s"] = dict(pr.steps)
    summary["total_s"] = time.perf_counter() - pr.t0
    summary["verdicts"] = study_verdicts(summary)
    summary["all_pass"] = all(v["passed"] for v in summary["verdicts"])
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1, allow_nan=False, default=str) + "\n")
    atomic_write_text(out / "index.html", _index_html(summary, out))
    return summary


def _study_target(out: Path, veh: Any, summary: dict[str, Any]) -> Any:
    """Step 1: the gravity turn targeted to the burnout target (terminal guidance on) ->
    ``pitch_program.json``; returns the targeting result."""
    from launchctl.flight.guidance import target_gravity_turn

    tres = target_gravity_turn(vehicle=veh, terminal_gain=1.0)
    program = tres.program
    program.save(out / "pitch_program.json", extra={"target": tres.to_dict()["target"],
                                                          "achieved": tres.achieved})
    summary["target"] = {"target": tres.to_dict()["target"], "achieved": tres.achieved,
                         "flights": len(tres.iterations),
                         "failed_requirements": target_failures(tres.target, tres.achieved)}
    return tres


def _study_linearize(out: Path, veh: Any, program: Any, summary: dict[str, Any]) -> Any:
    """Step 2: the trim and linearization along the targeted path -> ``linear_path.npz``."""
    from launchctl.linear.linearize import linearize_path

    path = linearize_path(veh, program=program)
    path.save(out / "linear_path.npz")
    summary["slices"] = len(path.slices)
    return path


def _study_design(out: Path, veh: Any, tres: Any, path: Any, reqs: Any,
                  summary: dict[str, Any]) -> tuple[dict[str, Any], Any, Any]:
    """Step 3: the joint design of both schedules and the guidance gains -> ``design/``,
    ``gains_<law>.json`` and the designed program and path (replacing steps 1 and 2's);
    returns ``(designs by law, program, path)``."""
    from launchctl.design.synthesis import worst_margins
    from launchctl.design.system import design_to_fixed_point, save_design
    from launchctl.flight.control import save_gains

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        jd = design_to_fixed_point(veh, tres.program, path=path, req=reqs.margins)
    save_design(jd, out / "design", vehicle=veh, command="lvctl study")
    designs = dict(jd.attitude)  # {law: DesignResult}, the study's laws in design order
    for law, res in designs.items():
        save_gains(res.schedule, out / f"gains_{law}.json",
                   extra={**veh.hashes(), "all_pass": jd.flown[law].all_pass,
                          "verdict_from": "flown", "alone_all_pass": res.all_pass,
                          "worst_margins": worst_margins(jd.path, res), "guidance_gains": jd.guidance_gains()})
    # the designed program (the guidance gains set) and its linear path replace step 1's and 2's
    program = jd.program
    program.save(out / "pitch_program.json", extra={"target": tres.to_dict()["target"], "achieved": tres.achieved,
                                                     "guidance_gains": jd.guidance_gains()})
    path = jd.path
    path.save(out / "linear_path.npz")
    # per law: the attitude loop alone (the design rule's own view); the flown verdict is step 4's
    summary["design"] = {law: {"all_pass": r.all_pass, "worst": worst_margins(path, r)} for law, r in designs.items()}
    from launchctl.verify.verification import joint_design_failures, margin_set_label

    summary["joint_design"] = {"all_pass": jd.all_pass, "separation_ok": jd.separation_ok(),
                               "guidance_gains": jd.guidance_gains(), "time_s": jd.timings_s["total"],
                               "folder": "design", "failed_requirements": joint_design_failures(
                                   jd, margin_set_label(jd.pid.requirements))}
    return designs, program, path


def _study_margins(out: Path, veh: Any, designs: dict[str, Any], program: Any, path: Any, workers: int,
                   pr: _Progress, summary: dict[str, Any]) -> None:
    """Step 4: the margins of the loop that flies, their nonlinear confirmation and the
    margin report of both laws -> ``margins/``."""
    from launchctl.design.confirm import confirm_margins
    from launchctl.design.flown import FlownLoopConfig, analyse_flown, prediction_table
    from launchctl.outputs.margin_report import write_margin_report

    fcfg = FlownLoopConfig.from_vehicle(veh)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # the final check of the design without the MIMO disk margins; here with them
        flown = {law: analyse_flown(path, designs[law].schedule, designs[law].requirements, fcfg) for law in designs}
    pr.step("   nonlinear confirmation of the flown-loop margins (6DoF flights with a gain or delay inserted)")
    conf = confirm_margins(laws=tuple(designs), channels=("x", "y"), vehicle=veh, program=program,
                           gains={law: d.schedule for law, d in designs.items()}, workers=max(1, workers), path=path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rep = write_margin_report(out / "margins", path, designs, veh, force=True, flown=flown, confirmation=conf)
    summary["flown"] = {law: {"all_pass": fa.all_pass, "worst": fa.worst(), "n_fail": len(fa.failures()),
                              "failed_requirements": flown_failures(fa)}
                        for law, fa in flown.items()}
    summary["confirmation"] = [r for fa in flown.values() for r in prediction_table(fa, conf)]
    summary["margin_report"] = str(Path(rep["html"]).relative_to(out))


def _study_verification(out: Path, veh: Any, designs: dict[str, Any], program: Any, tres: Any, seed: int,
                        reqs: Any, summary: dict[str, Any]) -> None:
    """Step 5: the verification flights (estimated and truth feedback, with Rerun
    recordings) and the reference steps of both laws -> ``verification/``."""
    from launchctl.apps.recordings import record_verification
    from launchctl.verify.verification import (
        VerificationReport,
        rrd_name,
        step_comparison,
        step_times,
    )

    vdir = out / "verification"
    vdir.mkdir(exist_ok=True)
    vrep = VerificationReport(requirements=reqs.nominal)
    for law in designs:
        for fb in ("estimated", "truth"):
            rrd = vdir / rrd_name(law, fb, seed)
            vrep.runs.append(record_verification(rrd, law, vehicle=veh, schedule=designs[law].schedule,
                                                 program=program, seed=seed, feedback=fb,
                                                 requirements=reqs.nominal))
        for name, ts in step_times(veh, program).items():
            c = step_comparison(law, ts, vehicle=veh, schedule=designs[law].schedule, program=program)
            c["point"] = name
            vrep.steps.append(c)
    vdoc = vrep.to_dict()
    for r in vdoc.get("runs", []):
        if isinstance(r, dict) and r.get("rrd"):
            r["rrd"] = _relative(out, r["rrd"])
    atomic_write_text(vdir / "verification.json", json.dumps(vdoc, indent=1, allow_nan=False, default=str) + "\n")
    _verification_plots(vdir, vrep, tres)
    summary["verification"] = verification_entries(vrep, veh)
    for r in summary["verification"].values():
        if r.get("rrd"):
            r["rrd"] = _relative(out, r["rrd"])
    summary["verification_requirements"] = verification_set(vrep.requirements, veh)
    summary["verification_pass"] = vdoc["all_pass"]
    summary["steps"] = vdoc["steps"]


def _verification_plots(vdir: Path, vrep: Any, tres: Any) -> None:
    from launchctl.outputs.plots import (
        plot_angle_errors,
        plot_attitude_and_nozzles,
        plot_trajectory_vectors,
        save_figure,
    )

    runs = {f"{r.law.upper()} ({r.feedback})": r.result for r in vrep.runs if r.feedback == "estimated"}
    save_figure(plot_attitude_and_nozzles(runs), vdir / "attitude_and_nozzles.png")
    save_figure(plot_angle_errors(runs), vdir / "angle_errors.png")
    first = next(iter(runs.values()))
    save_figure(plot_trajectory_vectors(first, 20.0, plane="3d"), vdir / "trajectory_3d.png")
    from launchctl.outputs.plots import OPERATING_POINT_LABELS, new_figure, readable

    fig, axes = new_figure(1, 4, figsize=(16, 3.6))
    for ax, pt in zip(axes.ravel(), ("liftoff", "mach1", "max_q", "burnout"), strict=True):
        name = OPERATING_POINT_LABELS.get(pt) or readable(pt)
        ax.set_title(f"{name}: no step test")
        for c in vrep.steps:
            if c["point"] != pt:
                continue
            ax.plot(c["t"], c["y_nonlinear"], label=f"{c['law'].upper()} nonlinear")
            ax.plot(c["t"], c["y_linear"], "--", label=f"{c['law'].upper()} linear")
            ax.set_title(f"{name} (step at t = {c['t_step_s']:.1f} s)")
        ax.set_xlabel("time after the step [s]")
        ax.set_ylabel("Phi response / step size [-]")
        ax.grid(True, alpha=0.3)
    axes.ravel()[0].legend(fontsize=7)
    fig.suptitle("0.5 deg reference step in the Phi loop: nonlinear 6DoF vs closed-loop linear model")
    save_figure(fig, vdir / "steps.png")


def _montecarlo(out: Path, veh: Any, vehicle_path: str | None, designs: dict[str, Any], program: Any,
                n: int, workers: int, seed: int, quiet: bool, vehicle_set: Sequence[str] = (),
                requirements: Any = None) -> dict[str, Any]:
    from launchctl.campaign.runner import run_campaign
    from launchctl.flight.control import save_gains
    from launchctl.outputs.montecarlo_report import campaign_failures, write_mc_report
    from launchctl.verify.montecarlo import campaign_config, run_one

    mdir = out / "montecarlo"
    mdir.mkdir(exist_ok=True)
    res: dict[str, Any] = {}
    for law in designs:
        gp = mdir / f"gains_{law}.json"
        save_gains(designs[law].schedule, gp)
        pp = mdir / "pitch_program.json"
        program.save(pp)
        # the recorded paths are the study folder's (the folder is built elsewhere and swapped in)
        cfg = campaign_config(law, vehicle_path=vehicle_path, gains_path=str(gp), program_path=str(pp),
                              vehicle_set=vehicle_set, requirements=requirements, path_labels={"gains_path": _relative(out, gp),
                                                                    "program_path": _relative(out, pp)})
        store = mdir / f"campaign_{law}.sqlite"
        s = run_campaign(run_one, cfg, n_runs=n, campaign_seed=seed, store_path=store, workers=workers,
                         force=True, quiet=quiet, progress=None)
        rep = write_mc_report(store, mdir / f"report_{law}", force=True, store_label=_relative(out, store))
        summ = s.to_dict()
        summ["store_path"] = _relative(out, summ.get("store_path"))
        res[law] = {"summary": summ, "report": str(Path(rep["html"]).relative_to(out)),
                    "store": str(store.relative_to(out)), "failures": campaign_failures(store)}
    return res


# ----------------------------------------------------------------------------- verdicts
def target_failures(target: Any, achieved: dict[str, float]) -> list[str]:
    """FAIL lines of the burnout state reached against the target's tolerances.

    Parameters
    ----------
    target : launchctl.flight.guidance.BurnoutTarget
        The burnout target with its altitude and flight-path-angle tolerances.
    achieved : dict of str to float
        The burnout state reached: ``altitude_m`` (m) and ``flight_path_angle_deg`` (deg).

    Returns
    -------
    list of str
        One line per requirement not met (empty when both are).
    """
    from launchctl.verify.verification import failed_rows, format_row, target_rows

    return [format_row(r, "the target's tolerance") for r in failed_rows(target_rows(target, achieved))]


def flown_failures(fa: Any) -> list[str]:
    """FAIL lines of a flown-loop analysis (empty when every requirement is met).

    Parameters
    ----------
    fa : launchctl.design.flown.FlownAnalysis
        The analysis (:func:`launchctl.design.flown.analyse_flown`).

    Returns
    -------
    list of str
        One line per failed margin, naming the requirement set.
    """
    from launchctl.verify.verification import flown_margin_rows, format_row, margin_set_label

    return [format_row(r, margin_set_label(fa.requirements)) for r in flown_margin_rows(fa)] if not fa.all_pass else []


def verification_set(req: Any, veh: Any) -> dict[str, Any]:
    """The requirement set of the study's verification flights: name, one-line text, values.

    Parameters
    ----------
    req : launchctl.verify.verification.VerificationRequirements
        The set.
    veh : launchctl.vehicle.config.Vehicle
        The vehicle (its nozzle deflection limit is named in the text).

    Returns
    -------
    dict
        ``set`` (``nominal``, ``dispersed`` or ``custom``), ``text`` (one line) and
        ``requirements`` (the set's values, by field name).
    """
    from dataclasses import asdict

    from launchctl.verify.verification import describe_requirements, requirement_set_name

    return {"set": requirement_set_name(req), "text": describe_requirements(req, veh.nozzle.max_deflection_rad),
            "requirements": asdict(req)}


def verification_entries(vrep: Any, veh: Any) -> dict[str, dict[str, Any]]:
    """``{"pid/estimated": run summary + "requirement_set" + "failed_requirements" (FAIL lines)}``
    of a :class:`launchctl.verify.verification.VerificationReport`.

    Parameters
    ----------
    vrep : launchctl.verify.verification.VerificationReport
        The verification flights and their requirement set.
    veh : launchctl.vehicle.config.Vehicle
        The vehicle (its nozzle deflection limit).

    Returns
    -------
    dict of str to dict
        Per ``"<law>/<feedback>"``: the run's summary, its ``requirement_set`` name and its
        ``failed_requirements`` lines.
    """
    from launchctl.verify.verification import failed_rows, format_row, requirement_set_name

    req = vrep.requirements
    name = requirement_set_name(req)
    out = {}
    for r in vrep.runs:
        d = r.summary()
        d["requirement_set"] = name
        d["failed_requirements"] = [format_row(x, f"{name} set")
                                    for x in failed_rows(r.rows(req, veh.nozzle.max_deflection_rad))]
        out[f"{r.law}/{r.feedback}"] = d
    return out


def study_verdicts(s: dict[str, Any]) -> list[dict[str, Any]]:
    """Every verdict of a study summary: ``{"name", "passed", "failed_requirements"}``.

    The verdicts: the burnout target reached; the joint design (both laws' flown-loop
    requirements and the bandwidth separation); each law's flown-loop margins (step 4);
    each verification flight (the nominal set); each law's Monte Carlo campaign (every run
    meets the dispersed set). Informational, not verdicts: the attitude loop alone (the
    design rule's own view) and the nonlinear confirmation of the margins (a check of the
    linear prediction).

    Parameters
    ----------
    s : dict
        A study summary (:func:`run_study`); the steps it lacks give no verdict.

    Returns
    -------
    list of dict
        The verdicts, in the order above.
    """
    from launchctl.outputs.montecarlo_report import failure_lines

    out: list[dict[str, Any]] = []
    if "target" in s:
        bad = s["target"].get("failed_requirements", [])
        out.append({"name": "burnout target", "passed": not bad, "failed_requirements": bad})
    if "joint_design" in s:
        jd = s["joint_design"]
        out.append({"name": "joint design (the loop that flies, both laws)", "passed": bool(jd["all_pass"]),
                    "failed_requirements": jd.get("failed_requirements", [])})
    for law, d in s.get("flown", {}).items():
        out.append({"name": f"{law.upper()} margins of the loop that flies", "passed": bool(d["all_pass"]),
                    "failed_requirements": d.get("failed_requirements", [])})
    for name, r in s.get("verification", {}).items():
        out.append({"name": f"verify {name}", "passed": bool(r["all_pass"]),
                    "failed_requirements": r.get("failed_requirements", [])})
    for law, m in s.get("montecarlo", {}).items():
        f = m.get("failures")
        al = m["summary"]["all_requirements"]
        passed = f["n_failed"] == 0 if f else al["passes"] == al["n"]
        out.append({"name": f"Monte Carlo {law.upper()}", "passed": passed,
                    "failed_requirements": failure_lines(f) if f and not passed else []})
    return out


def _index_html(s: dict[str, Any], out: Path) -> str:
    def esc(x: Any) -> str:
        return html.escape(str(x))

    rows = []
    rrds = [Path(r["rrd"]).name for r in s["verification"].values() if r.get("rrd")]
    for name, r in s["verification"].items():
        verdict = (f"PASS ({r.get('requirement_set', 'nominal')} set)" if r["all_pass"] else
                   "; ".join(r.get("failed_requirements") or
                             ["FAIL: " + ", ".join(k for k, v in r["passes"].items() if not v)]))
        rows.append(f"<tr><td>{esc(name)}</td><td>{r['max_angle_error_deg']:.3f}</td><td>{r['rms_angle_error_deg']:.3f}</td>"
                    f"<td>{r['max_alpha_deg']:.2f}</td><td>{r['max_lift_N'] / 1000:.2f}</td><td>{r['max_abs_x_m']:.3f}</td>"
                    f"<td>{r['burnout_altitude_m'] / 1000:.2f}</td><td>{r['burnout_flight_path_angle_deg']:.2f}</td>"
                    f"<td class={'ok' if r['all_pass'] else 'bad'}>{esc(verdict)}</td>"
                    f"<td><a href='verification/{esc(Path(r['rrd']).name) if r.get('rrd') else ''}'>.rrd</a></td></tr>")
    fl_rows = []
    for law, d in s.get("flown", {}).items():
        w = d["worst"]
        for pt in ("xi_cmd", "zeta_cmd", "zeta_diff"):
            if pt not in w:
                continue
            fl_rows.append(f"<tr><td>{law.upper()}</td><td>{pt}</td>"
                           f"<td class={'ok' if d['all_pass'] else 'bad'}>{'met' if d['all_pass'] else 'NOT met'}</td>"
                           + "".join(f"<td>{'unstable' if w[pt][k]['value'] is None else format(w[pt][k]['value'], '.3g')}"
                                     f" ({w[pt][k]['t_s']:.0f} s)</td>"
                                     for k in ("gain_margin_lower_dB", "gain_margin_upper_dB", "phase_margin_deg",
                                               "delay_margin_s", "disk_margin_alpha")) + "</tr>")
    des = []
    for law, d in s["design"].items():
        w = d["worst"]
        des.append(f"<tr><td>{law.upper()}</td><td class={'ok' if d['all_pass'] else 'bad'}>{'met' if d['all_pass'] else 'NOT met'}</td>"
                   + "".join(f"<td>{w[k]['value']:.3g} ({w[k]['loop']}, {w[k]['t_s']:.0f} s)</td>"
                             for k in ("gain_margin_lower_dB", "gain_margin_upper_dB", "phase_margin_deg",
                                       "delay_margin_s", "disk_margin_alpha")) + "</tr>")
    mc = []
    for law, m in s["montecarlo"].items():
        a = m["summary"]["all_requirements"]
        mc.append(f"<tr><td>{law.upper()}</td><td>{a['n']}</td><td>{a['passes']}</td><td>{a['fraction']:.3f}</td>"
                  f"<td>{a['lower_bound']:.3f}</td><td><a href='{esc(m['report'])}'>report</a></td></tr>")
    tgt = s["target"]
    return f"""<!doctype html><html><head><meta charset="utf-8"><title>launchctl study</title>
<style>body{{font-family:sans-serif;max-width:1200px;margin:2em auto}}td,th{{border:1px solid #ccc;padding:3px 6px}}
table{{border-collapse:collapse}}.ok{{background:#d6f5d6}}.bad{{background:#f7d4d4}}img{{max-width:100%}}</style></head><body>
<h1>launchctl study: {esc(s['vehicle'])}</h1>
<p>Configuration {esc(s['config_hash'])}, seed {s['seed']}, total {s['total_s']:.0f} s. Files: <a href="summary.json">summary.json</a>,
<a href="pitch_program.json">pitch program</a>, <a href="linear_path.npz">linear models</a>, <a href="gains_pid.json">PID gains</a>,
<a href="gains_uir.json">UIR gains</a>.</p>
<h2>1. Burnout target</h2><p>Target {tgt['target']['altitude_m'] / 1000:.1f} km, {tgt['target']['flight_path_angle_deg']:.1f} deg;
nominal flight reaches {tgt['achieved']['altitude_m'] / 1000:.2f} km, {tgt['achieved']['flight_path_angle_deg']:.2f} deg
({tgt['flights']} flights of targeting).</p>
<h2>2. Margins along the flight ({s['slices']} slices x 3 channels)</h2>
<p>Requirements: gain margins &ge; 6 dB both sides, phase &ge; 30 deg, delay &ge; 100 ms, disk alpha &ge; 0.5.
<a href="{esc(s['margin_report'])}">Full margin report</a>.</p>
<h3>The loop that flies (guidance and every channel closed; the verdict)</h3>
<p>Worst over the flight at each nozzle command; the report has every break point (the sensed angles and rates too)
and the closed-loop eigenvalues.</p>
<table><tr><th>law</th><th>break point</th><th>verdict (all break points)</th><th>worst lower GM [dB]</th><th>worst upper GM [dB]</th><th>worst PM [deg]</th><th>worst delay margin [s]</th><th>worst disk alpha</th></tr>{''.join(fl_rows)}</table>
<img src="margins/flown_gain_margin_lower_dB.png" alt="lower gain margin of the flown loop versus flight time">
<h3>The attitude loop alone (each channel broken alone, reference held; the old view)</h3>
<table><tr><th>law</th><th>verdict</th><th>worst lower GM [dB]</th><th>worst upper GM [dB]</th><th>worst PM [deg]</th><th>worst delay margin [s]</th><th>worst disk alpha</th></tr>{''.join(des)}</table>
<img src="margins/margin_gm_lower.png" alt="lower gain margin versus flight time">
<h2>3. Nonlinear verification (every disturbance on, sensors + Kalman filter)</h2>
<table><tr><th>run</th><th>max angle error [deg]</th><th>RMS [deg]</th><th>max alpha [deg]</th><th>max lift [kN]</th><th>max |X| [m]</th>
<th>burnout alt [km]</th><th>burnout FPA [deg]</th><th>verdict</th><th>Rerun</th></tr>{''.join(rows)}</table>
<p>Open a recording with <code>rerun verification/{esc(rrds[0] if rrds else "FILE.rrd")}</code>
(the estimated-feedback ones also carry the raw sensor samples and the filter's 3-sigma bounds).</p>
<img src="verification/attitude_and_nozzles.png"><img src="verification/steps.png"><img src="verification/trajectory_3d.png">
<h2>4. Monte Carlo (dispersions and winds of the vehicle file)</h2>
<p>Each run: a dispersed vehicle (the 3-sigma table of the vehicle file: thrust, flow, masses, CG, inertia,
aerodynamics, CoP, nozzle misalignment, servos, sensors, initial state, steady wind, shear, gust, turbulence)
flown on its sensors, checked against the dispersed-flight requirements {esc(_dispersed_text())}.
The report names the parameters that drive each failure.</p>
<table><tr><th>law</th><th>runs</th><th>met every requirement</th><th>fraction</th><th>95 % lower bound</th><th></th></tr>{''.join(mc)}</table>
</body></html>
"""


def _dispersed_text() -> str:
    from launchctl.verify.verification import VerificationRequirements, describe_requirements

    return describe_requirements(VerificationRequirements.dispersed()).removeprefix("requirement set: dispersed ")


def crossrange_text(gg: dict[str, Any]) -> str:
    """The cross-range steering of designed guidance gains, its schedule's ramps included:
    ``0.1 rad/s, 0.14 from 140-170 s``.

    Parameters
    ----------
    gg : dict
        Designed guidance gains: ``crossrange_omega_rad_s`` (rad/s) and optionally
        ``crossrange_schedule``, a list of ``(t_s, omega_rad_s)`` rows.

    Returns
    -------
    str
        The constant frequency, then one ``", <w> from <t0>-<t1> s"`` per ramp of the schedule.
    """
    sched = gg.get("crossrange_schedule") or []
    steps = "".join(f", {w1:g} from {t0:g}-{t1:g} s"
                    for (t0, w0), (t1, w1) in zip(sched, sched[1:], strict=False) if w1 != w0)
    return f"{gg['crossrange_omega_rad_s']:g} rad/s{steps}"


def _scaled(v: Any, k: float) -> Any:
    """A value in other units (``v * k``); a missing one stays missing."""
    return v * k if isinstance(v, int | float) and not isinstance(v, bool) else v


def _flown_detail(d: dict[str, Any]) -> str:
    """The summary's detail of one law's flown-loop margins: failing pairs, worst lower GM."""
    from launchctl.tables import sig

    w = d["worst"]
    return (f" ({d['n_fail']} slice/break-point pairs fail); worst lower GM "
            + ", ".join(f"{pt} {sig(w[pt]['gain_margin_lower_dB']['value'])} dB" for pt in ("xi_cmd", "zeta_cmd")
                        if pt in w and w[pt]['gain_margin_lower_dB']['value'] is not None))


def _alone_detail(d: dict[str, Any]) -> str:
    """The summary's detail of one law's attitude loop alone: its worst five margins."""
    from launchctl.tables import sig

    w = d["worst"]
    return (f"; worst GM {sig(w['gain_margin_lower_dB']['value'])}/{sig(w['gain_margin_upper_dB']['value'])} dB, "
            f"PM {sig(w['phase_margin_deg']['value'])} deg, DM {sig(_scaled(w['delay_margin_s']['value'], 1000))} ms, "
            f"disk {sig(w['disk_margin_alpha']['value'])} (the design rule's view, not a verdict)")


def _law_line(law: str, view: str, all_pass: bool, detail: str) -> str:
    """``  PID <view>: ALL MET|NOT MET<detail>``: one law's margin line of the summary."""
    return f"  {law.upper()} {view}: {'ALL MET' if all_pass else 'NOT MET'}{detail}"


def print_summary(s: dict[str, Any]) -> None:
    """The one-screen summary at the end of the study: each verdict, a ``FAIL`` line per
    failed requirement under it (with its value, its limit and the set that applied), and
    the study's verdict last. Numbers have three significant figures
    (:func:`launchctl.tables.sig`; the burnout altitude and flight-path angle the figures
    their tolerance needs), each with its unit.

    Parameters
    ----------
    s : dict
        A study summary (:func:`run_study`), printed to stdout.
    """
    from launchctl.tables import sig

    fails = {v["name"]: v["failed_requirements"] for v in s.get("verdicts") or study_verdicts(s)}

    def under(name: str) -> None:
        for ln in fails.get(name, []):
            print(f"    {ln}")

    print(f"launchctl study: {s['vehicle']} (config {s['config_hash']}), {sig(s.get('total_s', 0.0))} s")
    if "target" in s:
        a = s["target"]["achieved"]
        tg = s["target"]["target"]
        print(f"  burnout target: {sig(a['altitude_m'] / 1000, 5)} km, {sig(a['flight_path_angle_deg'], 4)} deg "
              f"(target {sig(tg['altitude_m'] / 1000, 5, trim=True)} km, "
              f"{sig(tg['flight_path_angle_deg'], 4, trim=True)} deg)")
        under("burnout target")
    for law, d in s.get("flown", {}).items():
        print(_law_line(law, "margins of the loop that flies", d["all_pass"], _flown_detail(d)))
        under(f"{law.upper()} margins of the loop that flies")
    conf = s.get("confirmation") or []
    if conf:
        ok = [r for r in conf if r["k_lo_ok"] and r["k_hi_ok"] is not False and r["d_crit_ok"]]
        print(f"  nonlinear confirmation: {len(ok)}/{len(conf)} slice/law/channel cases within 1 dB (gains) and "
              f"15 % (delay) of the flown-loop prediction (a check of the prediction, not a verdict)")
    jd = s.get("joint_design")
    if jd:
        gg = jd["guidance_gains"]
        print(f"  joint design (guidance and attitude, the loop that flies): {'ALL MET' if jd['all_pass'] else 'NOT MET'}"
              f", bandwidth separation {'met' if jd['separation_ok'] else 'NOT met'}; cross-range steering "
              f"{crossrange_text(gg)}, path gain {gg['path_gain']:g}, pitch load relief {gg['pitch_load_relief']:g}")
        under("joint design (the loop that flies, both laws)")
    for law, d in s.get("design", {}).items():
        print(_law_line(law, f"attitude loop alone over {s['slices']} slices", d["all_pass"], _alone_detail(d)))
    vset = s.get("verification_requirements")
    if s.get("verification"):
        print(f"  verification, {vset['text'] if vset else 'requirement set: nominal'}")
    width = max((len(n) for n in s.get("verification", {})), default=0)
    for name, r in s.get("verification", {}).items():
        print(f"  verify {name:<{width}}  {'PASS' if r['all_pass'] else 'FAIL'}  max angle error "
              f"{sig(r['max_angle_error_deg'])} deg, max alpha {sig(r['max_alpha_deg'])} deg, max lift "
              f"{sig(_scaled(r['max_lift_N'], 1e-3))} kN, max |X| {sig(r['max_abs_x_m'])} m "
              f"({r.get('requirement_set', 'nominal')} set)")
        under(f"verify {name}")
    for law, m in s.get("montecarlo", {}).items():
        al = m["summary"]["all_requirements"]
        f = m.get("failures")
        print(f"  Monte Carlo {law.upper()}: {al['passes']}/{al['n']} met every requirement "
              f"(95 % lower bound {sig(al['lower_bound'])}; {f['label'] if f else 'dispersed set'})")
        under(f"Monte Carlo {law.upper()}")
    verdicts = s.get("verdicts") or study_verdicts(s)
    failed = [v["name"] for v in verdicts if not v["passed"]]
    if failed:
        print(f"STUDY FAILED: {len(failed)} of {len(verdicts)} verdicts fail: {', '.join(failed)}")
    else:
        print(f"STUDY PASSED: all {len(verdicts)} verdicts pass")
    print("  open: index.html, margins/margin_report.html, verification/*.rrd (rerun FILE)")

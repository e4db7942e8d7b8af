"""``lvctl``: the command-line interface.

Exit status, the same for every command (the table per command is in docs/cli.md):

* 0: every requirement the command checks is met (or the command has no verdict and
  did what was asked);
* 1: a requirement failed, the output is complete and valid; the terminal has one
  ``FAIL <requirement>: <value> > <limit> (<requirement set>)`` line per failure;
* 2: bad input (usage, configuration, files) or a run that could not be done; one
  line on stderr naming the file or option and the cause, whatever failed (:func:`main`
  is the one boundary; an unexpected internal error says so, and ``--debug`` prints its
  traceback);
* 130: interrupted (Ctrl-C); whatever was finished is kept, and the line says how to go on.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from launchctl.errors import LaunchctlError
from launchctl.laws import get_law, law_names


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2
        one_line = message.replace("\r", "\\r").replace("\n", "\\n")
        sys.stderr.write(f"lvctl: error: {one_line}\n")
        raise SystemExit(2)


#: Exit status of every command (module docstring; docs/cli.md has the table per command).
EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


def _exit(ok: bool) -> int:
    """0 when every requirement is met, 1 when one failed (the output is complete)."""
    return EXIT_OK if ok else EXIT_FAILED


def _print_lines(lines: Sequence[str], indent: str = "") -> None:
    for ln in lines:
        print(indent + ln)


#: Upper limits of the campaign sizes (documented in docs/cli.md): a million runs is days of
#: computing on a large cluster; beyond it an argument is a typo, not a plan.
MAX_RUNS = 1_000_000
MAX_WORKERS = 256
#: The help of every ``--requirements`` option (one file holds every set: launchctl.apps.requirements).
REQ_HELP = ("requirements file: TOML with [margins], [verification.nominal], [verification.dispersed] "
            "(launchctl/data/requirements/requirements.toml holds the built-in sets), or a margin "
            "requirements JSON")
#: The largest run index ``montecarlo replay --run`` takes: a store holds at most
#: ``launchctl.campaign.store.MAX_STORE_RUNS`` (10^8) runs (not imported: lvctl starts fast).
MAX_RUN_INDEX = 99_999_999


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Adds "(default: X)" only where the help does not already say what the default is and
    the default is a value (not None: "not given")."""

    def _get_help_string(self, action: argparse.Action) -> str:
        h = action.help or ""
        if "(default" in h or action.required or action.default is None \
                or action.default is argparse.SUPPRESS or isinstance(action.default, bool):
            return h
        return super()._get_help_string(action) or h


def _floats3(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected 3 comma-separated numbers, got {text!r}")
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 3 comma-separated numbers, got {text!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"values must be finite, got {text!r}")
    return vals  # type: ignore[return-value]


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"seed must be an integer >= 0, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"seed must be an integer >= 0, got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    """The ``lvctl`` parser: every sub-command (one helper each), then the options they share.

    Returns
    -------
    argparse.ArgumentParser
        The parser; the sub-command is stored in ``command``.
    """
    ap = _Parser(prog="lvctl", description="launchctl: design and verify the attitude control of a "
                 "thrust-vector-controlled launcher first stage (6DoF).")
    from launchctl import __version__

    ap.add_argument("--version", action="version", version=f"lvctl (launchctl) {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    _add_simulate_parser(sub)
    _add_target_parser(sub)
    _add_linearize_parser(sub)
    _add_design_parser(sub)
    _add_bending_filter_parser(sub)
    _add_margins_parser(sub)
    _add_verify_parser(sub)
    _add_study_parser(sub)
    _add_montecarlo_parser(sub)
    _add_vehicle_set(ap)
    _add_study_options(ap)
    _add_global_options(ap)
    return ap


def _add_simulate_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
    """``lvctl simulate``: its options."""
    sp = sub.add_parser("simulate", help="fly the nonlinear 6DoF first stage once",
                        formatter_class=_Help)
    sp.add_argument("--vehicle", metavar="FILE", default=None,
                    help="vehicle TOML file (default: the built-in Angara-1.2-like vehicle)")
    sp.add_argument("--euler0-deg", metavar="PSI,THETA,PHI", type=_floats3, default=(0.0, 0.0, 0.0),
                    help="initial attitude, deg (psi = roll about the long axis; theta, phi = tilts)")
    sp.add_argument("--disturbances", default="none", metavar="SPEC",
                    help="none | all | comma list of aero,thrust,nozzle,wind (wind: the vehicle file's [wind])")
    sp.add_argument("--seed", type=_seed, default=0, help="seed of the noise generator")
    sp.add_argument("--until", default="burnout", metavar="EVENT",
                    help="burnout | apogee | impact | a time in s")
    sp.add_argument("--output-rate-hz", type=float, default=None, metavar="HZ",
                    help="rate of the recorded histories, Hz (default: the vehicle file's)")
    sp.add_argument("--scenario", choices=("vertical", "gravity-turn"), default="vertical",
                    help="vertical: no guidance (attitude reference zero); gravity-turn: the pitch program")
    sp.add_argument("--controller", choices=("none", *law_names()), default=None,
                    help="attitude controller (default: none for vertical, pid for gravity-turn)")
    sp.add_argument("--gains", metavar="FILE", default=None,
                    help="gain schedule JSON from `lvctl design` (default: the built-in hand-tuned schedule)")
    sp.add_argument("--program", metavar="FILE", default=None,
                    help="pitch program JSON from `lvctl target` (default: the built-in targeted program)")
    sp.add_argument("--slosh", action="store_true",
                    help="propellant slosh in the plant (the vehicle file's [slosh], switched on)")
    sp.add_argument("--flex", action="store_true",
                    help="bending modes in the plant (the vehicle file's [flex], switched on; step flex.step_s)")
    sp.add_argument("--bending-filter", metavar="FILE", default=None,
                    help="bending filters on the law's commands (a JSON of analyses/bending_filter_design.py)")
    _add_json_option(sp)


def _add_target_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
    """``lvctl target``: its options."""
    tp = sub.add_parser("target", help="tune the gravity-turn pitch program to a burnout target",
                        formatter_class=_Help)
    tp.add_argument("--vehicle", metavar="FILE", default=None, help="vehicle TOML file")
    tp.add_argument("--altitude-km", type=float, default=120.0, help="burnout altitude target, km")
    tp.add_argument("--fpa-deg", type=float, default=20.0,
                    help="burnout flight-path angle target, deg above the horizontal")
    tp.add_argument("--controller", choices=law_names(), default="pid", help="controller flown")
    tp.add_argument("--terminal-gain", type=float, default=1.0, metavar="G",
                    help="gain of the closed-loop terminal guidance of the program written (0: the open-loop "
                         "program alone; 1: as `lvctl study` and the built-in program)")
    tp.add_argument("--gains", metavar="FILE", default=None, help="gain schedule JSON")
    tp.add_argument("--out", metavar="FILE", default=None,
                    help="pitch program JSON to write (with --study: DIR/pitch_program.json)")
    tp.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    tp.add_argument("--quiet", action="store_true",
                    help="no progress on stderr (flights flown and their rate: a bar on a terminal, otherwise "
                         "a line every few seconds)")
    _add_json_option(tp)


def _add_linearize_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
    """``lvctl linearize``: its options."""
    lp = sub.add_parser("linearize", help="trim and linearize along the nominal gravity turn",
                        formatter_class=_Help)
    lp.add_argument("--vehicle", metavar="FILE", default=None, help="vehicle TOML file")
    lp.add_argument("--program", metavar="FILE", default=None, help="pitch program JSON (default: built-in)")
    lp.add_argument("--times", metavar="T1,T2,...", default=None,
                    help="flight times of the slices, s (default: every 5 s from 5 s to burnout, "
                         "plus Ma = 1, max q and burnout)")
    lp.add_argument("--out", metavar="FILE", default=None, help="write the path of linear models (.npz)")
    lp.add_argument("--mat", metavar="FILE", default=None,
                    help="also write the path as a MATLAB .mat file: A, B, C, D per slice with the signal "
                         "names and units, t_s, Mach, dynamic pressure (docs/api.md)")
    _add_force_json(lp, "overwrite --out and --mat if they exist")


def _add_design_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
    """``lvctl design``: its options."""
    dp = sub.add_parser("design", help="design the PID and UIR schedules and the guidance gains on the linear "
                                       "models (the loop that flies)", formatter_class=_Help)
    dp.add_argument("--controller", choices=("both", *law_names()), default="both",
                    help="both: the two attitude schedules and the guidance gains together, written into the "
                         "folder --out (gains_pid.json, gains_uir.json, program.json, linear_path.npz, "
                         "design.json); pid or uir: "
                         "that schedule alone, for the guidance of --program, written to the file --out")
    dp.add_argument("--out", metavar="OUT", default=None,
                    help="folder (--controller both) or gains JSON (pid, uir) to write (with --study: DIR/design and the gains, program and linear path in DIR; DIR/gains_<law>.json)")
    dp.add_argument("--mat", metavar="FILE", default=None,
                    help="also write the design as a MATLAB .mat file: the linear path (A, B, C, D per "
                         "slice, signal names and units) and the gain schedules (docs/api.md)")
    dp.add_argument("--path", metavar="FILE", default=None,
                    help="linear path .npz from `lvctl linearize` (default: linearize now)")
    dp.add_argument("--program", metavar="FILE", default=None,
                    help="targeted pitch program JSON from `lvctl target` (default: the built-in one); the "
                         "design keeps its kick, bias and nominal path and sets its guidance gains")
    dp.add_argument("--vehicle", metavar="FILE", default=None, help="vehicle TOML file")
    dp.add_argument("--requirements", metavar="FILE", default=None,
                    help=REQ_HELP + "; the design uses [margins]")
    dp.add_argument("--delay-ms", type=float, default=20.0, help="flight-computer delay in the loop, ms")
    _add_force_json(dp, "overwrite --out and --mat if they exist")


def _add_bending_filter_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
    """``lvctl bending-filter``: its options."""
    bp = sub.add_parser("bending-filter", help="design the bending filters of a gain schedule on the flexible models",
                        formatter_class=_Help)
    _add_gains_options(bp)
    bp.add_argument("--out", metavar="FILE", default=None,
                    help="bending-filter JSON to write (with --study: DIR/bending_filter_<law>.json)")
    bp.add_argument("--vehicle", metavar="FILE", default=None,
                    help="vehicle TOML file (rigid, as the gains were designed; its [slosh] and [flex] are "
                         "switched on for the flexible models)")
    bp.add_argument("--path", metavar="FILE", default=None,
                    help="rigid linear path .npz (default: linearize now); the flexible one is made at its times")
    bp.add_argument("--program", metavar="FILE", default=None, help="pitch program JSON (default: built-in)")
    _add_force_json(bp, "overwrite --out")


def _add_margins_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
    """``lvctl margins``: its options."""
    mp = sub.add_parser("margins", help="margins of a gain schedule along the flight, and the report",
                        formatter_class=_Help)
    _add_gains_options(mp)
    mp.add_argument("--report", metavar="DIR", default=None,
                    help="write the margin report into DIR (with --study: DIR/margins)")
    mp.add_argument("--path", metavar="FILE", default=None, help="linear path .npz (default: linearize now)")
    mp.add_argument("--vehicle", metavar="FILE", default=None, help="vehicle TOML file")
    mp.add_argument("--requirements", metavar="FILE", default=None,
                    help=REQ_HELP + "; the margins use [margins]")
    mp.add_argument("--delay-ms", type=float, default=20.0,
                    help="design delay of the attitude-loop-alone view, ms (the flown loop models the "
                         "flight computer's own hold and latency)")
    mp.add_argument("--view", choices=("flown", "alone", "both"), default="both",
                    help="flown: the whole flight control system, every loop closed (the verdict); "
                         "alone: each attitude channel broken alone with the reference held")
    mp.add_argument("--points", metavar="LIST", default=None,
                    help="flown-loop break points, comma list of xi_cmd,zeta_cmd,zeta_diff (plant input), "
                         "psi_meas,theta_meas,phi_meas,p_meas,q_meas,r_meas (plant output); default these nine; "
                         "also psi_ref,theta_ref,phi_ref (the guidance's outputs: the outer loops and their "
                         "bandwidth separation)")
    mp.add_argument("--confirm", action="store_true",
                    help="confirm the flown-loop gain and delay margins at the nozzle commands with nonlinear "
                         "6DoF flights (bisection on the loop gain and an extra delay)")
    mp.add_argument("--confirm-times", metavar="T1,T2,...", default=None,
                    help="slice times of the confirmation, s (default: Ma 1, max q, 60 s and 115 s)")
    mp.add_argument("--confirm-channels", metavar="LIST", default="x,y",
                    help="channels of the confirmation (x: pitch plane, y: out of plane, z: roll)")
    mp.add_argument("--program", metavar="FILE", default=None,
                    help="pitch program JSON: its guidance is the one analysed (with --path: re-differenced on the "
                         "path's operating points) and flown by the confirmation (default: the built-in program)")
    mp.add_argument("--workers", type=int, default=2,
                    help=f"processes of the confirmation flights, 1 to {MAX_WORKERS}")
    mp.add_argument("--structure", action="store_true",
                    help="also check the slosh and bending (the vehicle file's [slosh] and [flex], switched on): "
                         "the stabilization criterion per slice and mode, in the output and the report")
    mp.add_argument("--bending-filter", metavar="FILE", default=None,
                    help="bending filters in the loop (a JSON of analyses/bending_filter_design.py)")
    _add_force_json(mp, "overwrite files in --report")


def _add_verify_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
    """``lvctl verify``: its options."""
    vp = sub.add_parser("verify", help="nonlinear verification on noisy sensing (and truth) with Rerun logs",
                        formatter_class=_Help)
    vp.add_argument("--controller", choices=(*law_names(), "both"), default="both", help="law(s) to verify")
    vp.add_argument("--vehicle", metavar="FILE", default=None, help="vehicle TOML file")
    vp.add_argument("--gains-pid", metavar="FILE", default=None, help="PID gains JSON (default: the shipped design)")
    vp.add_argument("--gains-uir", metavar="FILE", default=None, help="UIR gains JSON (default: the shipped design)")
    vp.add_argument("--program", metavar="FILE", default=None, help="pitch program JSON (default: built-in)")
    vp.add_argument("--seed", type=_seed, default=1, help="seed of the plant noise and (stream 1) the sensors")
    vp.add_argument("--rrd", metavar="DIR", default=None,
                    help="write one Rerun recording per run into DIR, verify_<law>_<feedback>_seed<seed>.rrd "
                         "(as `lvctl study` names them; estimated feedback: with the raw sensor samples and "
                         "the filter's 3-sigma bounds)")
    vp.add_argument("--steps", action="store_true",
                    help="also compare 0.5 deg reference steps, nonlinear vs linear, at liftoff, Ma 1, max q, burnout")
    vp.add_argument("--requirements", metavar="FILE", default=None,
                    help=REQ_HELP + "; verify uses [verification.nominal] (default: the built-in still-air set)")
    vp.add_argument("--out", metavar="FILE", default=None, help="write the JSON summary to FILE")
    _add_force_json(vp, "overwrite existing output files")


def _add_study_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
    """``lvctl study``: its options."""
    st = sub.add_parser("study", help="the main job: target, linearize, design, margins, verify, Monte Carlo",
                        formatter_class=_Help)
    st.add_argument("--out", "--study", dest="out", metavar="DIR", required=True,
                    help="study folder (index.html is written there); its vehicle.toml and requirements.toml, when present, are the study's vehicle and requirements unless --vehicle or --requirements are given")
    st.add_argument("--vehicle", metavar="FILE", default=None, help="vehicle TOML file (default: built-in)")
    st.add_argument("--mc-runs", type=int, default=16,
                    help=f"Monte Carlo runs per law, 1 to {MAX_RUNS:,}")
    st.add_argument("--workers", type=int, default=2,
                    help=f"worker processes of the Monte Carlo, 1 to {MAX_WORKERS}")
    st.add_argument("--seed", type=_seed, default=1, help="seed of the verification and the campaign")
    st.add_argument("--force", action="store_true", help="overwrite a non-empty study folder")
    st.add_argument("--requirements", metavar="FILE", default=None,
                    help=REQ_HELP + "; the design and margins use [margins], the verification [verification.nominal], "
                                    "the campaigns [verification.dispersed]")
    st.add_argument("--quiet", action="store_true", help="no progress lines")
    st.add_argument("--json", action="store_true", help="print the summary as one JSON object")


def _add_montecarlo_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
    """``lvctl montecarlo`` and its actions ``run``, ``report`` and ``replay``."""
    mcp = sub.add_parser("montecarlo", help="dispersed nonlinear Monte Carlo campaigns: run, report, replay",
                         description="Dispersed Monte Carlo of the verification flight (sensors and estimator in "
                         "the loop, every disturbance on, the vehicle file's [dispersions] drawn per run), "
                         "streamed into a resumable SQLite store.")
    mcs = mcp.add_subparsers(dest="mc_command", metavar="ACTION", parser_class=_Parser)
    _add_mc_run_parser(mcs)
    _add_mc_report_parser(mcs)
    _add_mc_replay_parser(mcs)


def _add_mc_run_parser(mcs: argparse._SubParsersAction[_Parser]) -> None:
    """``lvctl montecarlo run``: its options."""
    mr = mcs.add_parser("run", help="run (or resume) a campaign into a store",
                        formatter_class=_Help)
    mr.add_argument("--runs", type=int, required=True, metavar="N",
                    help=f"number of runs, 1 to {MAX_RUNS:,}")
    mr.add_argument("--controller", choices=law_names(), default="pid", help="control law flown")
    ex = mr.add_mutually_exclusive_group()
    ex.add_argument("--workers", type=int, default=1, metavar="K",
                    help=f"local worker processes, 1 to {MAX_WORKERS} (1: serial, in this process)")
    ex.add_argument("--scheduler", metavar="ADDR", default=None,
                    help="Dask scheduler address, e.g. tcp://host:8786 (launchctl importable on its workers)")
    mr.add_argument("--store", metavar="FILE", default=None,
                    help="campaign store (SQLite) to write (with --study: DIR/montecarlo/campaign_<law>.sqlite)")
    mr.add_argument("--resume", action="store_true",
                    help="continue an existing store (same configuration and seed): run only the missing runs; a larger "
                         "--runs than the store's extends the campaign (the new runs get the seeds of a campaign of "
                         "--runs runs from the start), a smaller one is refused")
    mr.add_argument("--force", action="store_true", help="overwrite an existing store")
    mr.add_argument("--seed", type=_seed, default=1,
                    help="campaign seed; run i uses SeedSequence(seed, spawn_key=(i,))")
    mr.add_argument("--vehicle", metavar="FILE", default=None,
                    help="vehicle TOML file with its [dispersions] table (default: the built-in vehicle)")
    mr.add_argument("--gains", metavar="FILE", default=None, help="gain schedule JSON (default: the shipped design)")
    mr.add_argument("--program", metavar="FILE", default=None, help="pitch program JSON (default: built-in)")
    mr.add_argument("--bending-filter", metavar="FILE", default=None,
                    help="bending filters on the law's commands in every run (with --set flex.enabled=true)")
    mr.add_argument("--requirements", metavar="FILE", default=None,
                    help=REQ_HELP + "; a campaign uses [verification.dispersed] (default: the built-in dispersed set)")
    mr.add_argument("--history-rate-hz", type=float, default=1.0, metavar="HZ",
                    help="rate of the stored time histories (envelopes), 0.01 to 100 Hz")
    mr.add_argument("--quiet", action="store_true",
                    help="no progress on stderr (runs done, rate and time left: a bar on a terminal, otherwise a "
                         "line every few seconds); the summary is still printed")
    _add_json_option(mr)


def _add_mc_report_parser(mcs: argparse._SubParsersAction[_Parser]) -> None:
    """``lvctl montecarlo report``: its options."""
    mrep = mcs.add_parser("report", help="write the HTML/JSON report of a campaign store",
                          formatter_class=_Help)
    _add_store_file(mrep, "campaign store (from `lvctl montecarlo run`; with --study: "
                          "DIR/montecarlo/campaign_<controller>.sqlite)", "reported")
    mrep.add_argument("--out", metavar="DIR", default=None,
                      help="report folder (mc_report.html, mc_report.json and the PNG figures; with --study: DIR/montecarlo/report_<law>)")
    mrep.add_argument("--force", action="store_true", help="overwrite an existing report in DIR")
    mrep.add_argument("--frequency-runs", type=int, default=0, metavar="M",
                      help="also the margins of M dispersed linear models (about 1 s each; 0: off)")
    mrep.add_argument("--frequency-seed", type=_seed, default=None, metavar="S",
                      help="seed of the linear models (default: the campaign seed, so that model k has the "
                           "draws of run k)")
    mrep.add_argument("--tornado", action="store_true",
                      help="also the tornado charts of the margins (each parameter alone at -3/+3 sigma; ~30 s)")
    _add_json_option(mrep)


def _add_mc_replay_parser(mcs: argparse._SubParsersAction[_Parser]) -> None:
    """``lvctl montecarlo replay``: its options."""
    mrp = mcs.add_parser("replay", help="re-run one run of a store alone and check that it is identical",
                         formatter_class=_Help)
    _add_store_file(mrp, "campaign store (with --study: DIR/montecarlo/campaign_<controller>.sqlite)", "replayed")
    mrp.add_argument("--run", type=int, required=True, metavar="I",
                     help=f"run index, 0 to N-1 of the store (at most {MAX_RUN_INDEX:,})")
    mrp.add_argument("--rrd", metavar="F", default=None, help="also write a Rerun recording (.rrd) of the flight")
    _add_force_json(mrp, "overwrite --rrd if it exists")


def _add_store_file(parser: argparse.ArgumentParser, store_help: str, verb: str) -> None:
    """The campaign store ``FILE`` (optional with ``--study``) and ``--controller``, the law
    whose campaign is ``verb`` with ``--study``."""
    parser.add_argument("store_file", metavar="FILE", nargs="?", default=None, help=store_help)
    parser.add_argument("--controller", choices=law_names(), default=None,
                        help=f"with --study: the law whose campaign is {verb} (default: pid)")


def _add_force_json(parser: argparse.ArgumentParser, force_help: str) -> None:
    """``--force`` (what it overwrites: ``force_help``) and ``--json``, the last options of most commands."""
    parser.add_argument("--force", action="store_true", help=force_help)
    _add_json_option(parser)


def _add_json_option(parser: argparse.ArgumentParser) -> None:
    """``--json``: the command's result as one JSON object on stdout."""
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _add_gains_options(parser: argparse.ArgumentParser) -> None:
    """``--gains`` and ``--controller`` of the commands that analyse one gain schedule."""
    parser.add_argument("--gains", metavar="GAINS", default=None,
                        help="gains JSON (from `lvctl design`; with --study: DIR/gains_<controller>.json)")
    parser.add_argument("--controller", choices=law_names(), default=None,
                        help="with --study: the law whose gains are read (default: pid)")


#: Help of ``--set`` (every command that takes ``--vehicle``; docs/vehicle-file.md, "Variants").
SET_HELP = ("override one key of the vehicle, the value in TOML syntax (engine.thrust_sl_N=2.0e6, "
            "'vehicle.name=\"test\"'); repeatable, applied in order over the file and its base; validated "
            "like the file")


def _add_vehicle_set(parser: argparse.ArgumentParser) -> None:
    """Give every (sub)command that takes ``--vehicle`` the ``--set`` option, listed after it."""
    for action in list(parser._actions):
        if isinstance(action, argparse._SubParsersAction):
            for p in action.choices.values():
                _add_vehicle_set(p)
    veh = parser._option_string_actions.get("--vehicle")
    if veh is None or "--set" in parser._option_string_actions:
        return
    new = parser.add_argument("--set", dest="vehicle_set", action="append", default=None,
                              metavar="SECTION.KEY=VALUE", help=SET_HELP)
    for group in (parser._actions, parser._optionals._group_actions):
        if veh in group:
            group.remove(new)
            group.insert(group.index(veh) + 1, new)


def _load_vehicle(a: argparse.Namespace) -> Any:
    """The vehicle of ``--vehicle`` with the ``--set`` overrides: how every command loads it."""
    from launchctl.vehicle.config import load_vehicle

    return load_vehicle(a.vehicle, overrides=_vehicle_sets(a))


def _vehicle_sets(a: argparse.Namespace) -> tuple[str, ...]:
    """The ``--set`` items of a command (none for a command without ``--vehicle``), then the
    switches ``--slosh`` and ``--flex`` as the items that turn them on."""
    sets = tuple(getattr(a, "vehicle_set", None) or ())
    return sets + tuple(f"{part}.enabled=true" for part in ("slosh", "flex") if getattr(a, part, False))


def _check_out(path: str, force: bool) -> None:
    from pathlib import Path

    from launchctl.errors import ConfigError

    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{path} is a folder; give a file name")
    if p.exists() and not force:
        raise ConfigError(f"{path} exists; pass --force to overwrite it")
    if not p.parent.is_dir() and str(p.parent) not in ("", "."):
        what = "is not a folder" if p.parent.exists() else "does not exist"
        raise ConfigError(f"output folder {str(p.parent)!r} {what}")


def _controller(name: str, gains_path: str | None, veh: Any) -> Any:
    from launchctl.flight.control import load_gains, make_controller
    from launchctl.flight.guidance import default_gains

    if name == "none":
        return None
    sched = load_gains(gains_path) if gains_path else default_gains(veh, name)
    return make_controller(name, sched, veh.nozzle.max_deflection_rad)


def _parse_times(text: str | None) -> list[float] | None:
    from launchctl.errors import ConfigError

    if text is None:
        return None
    try:
        ts = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ConfigError(f"--times must be comma-separated times in s, got {text!r}") from None
    if not ts or not all(math.isfinite(t) and t >= 0 for t in ts):
        raise ConfigError(f"--times must be finite times >= 0 s, got {text!r}")
    return ts


def _cmd_linearize(a: argparse.Namespace) -> int:
    import numpy as np

    from launchctl.flight.guidance import GravityTurn, default_program
    from launchctl.linear.linearize import linearize_path

    if a.out:
        _check_out(a.out, a.force)
    _check_mat(a)
    veh = _load_vehicle(a)
    prog = GravityTurn.load(a.program) if a.program else None
    _check_made_for(a, veh, program=prog if prog is not None else default_program())
    from launchctl.progress import Steps

    with Steps("linearize", "slices", enabled=not a.json) as steps:
        path = linearize_path(veh, _parse_times(a.times), program=prog, progress=steps)
    if a.out:
        path.save(a.out)
    if a.mat:
        from launchctl.linear.matlab import write_mat

        write_mat(a.mat, path)
    rows = []
    for s in path.slices:
        d = s.data
        poles = np.array(d["poles_real"]) + 1j * np.array(d["poles_imag"])
        big = poles[np.abs(poles) > 1e-6]
        rows.append({"t_s": d["t_s"], "mach": d["mach"], "dynamic_pressure_Pa": d["dynamic_pressure_Pa"],
                     "unstable_aero_pole_rad_s": d["unstable_aero_pole_rad_s"],
                     "M_alpha_per_s2": d["M_alpha_per_s2"], "M_delta_per_s2": d["M_delta_per_s2"],
                     "trim_residual": d["trim_residual"],
                     "poles": [[float(p.real), float(p.imag)] for p in sorted(big, key=lambda z: -z.real)]})
    if a.json:
        print(json.dumps({"out": a.out, "mat": a.mat, "config_hash": veh.config_hash(), "slices": rows},
                         allow_nan=False))
    else:
        from launchctl.tables import Table, complex_text

        tab = Table([("t", "s"), ("Mach", ""), ("qbar", "Pa"), ("unstable aero pole", "rad/s"),
                     ("M_alpha", "1/s^2"), ("M_delta", "1/s^2"), ("trim residual", ""),
                     ("open-loop poles, |p| > 1e-6", "rad/s")])
        for r in rows:
            tab.add_row([r["t_s"], r["mach"], r["dynamic_pressure_Pa"], r["unstable_aero_pole_rad_s"],
                         r["M_alpha_per_s2"], r["M_delta_per_s2"], r["trim_residual"],
                         " ".join(complex_text(*p) for p in r["poles"])])
        print(tab.render())
        for f in (a.out, a.mat):
            if f:
                print(f"wrote {f}")
    return 0


def _check_mat(a: argparse.Namespace) -> None:
    """Refuse a bad ``--mat`` before anything is computed: a ``.mat`` name in an existing
    folder, not an existing file without ``--force``, not ``--out`` itself nor inside a
    ``--out`` folder (``design --controller both`` replaces that folder whole)."""
    if not a.mat:
        return
    from launchctl.errors import ConfigError
    from launchctl.linear.matlab import check_mat_file

    if a.out:
        mat, out = Path(a.mat).resolve(), Path(a.out).resolve()
        if mat == out:
            raise ConfigError(f"--mat {a.mat} is the --out file: give the .mat file another name")
        if getattr(a, "controller", None) == "both" and out in mat.parents:
            raise ConfigError(f"--mat {a.mat} is inside the --out folder {a.out}, which the design replaces whole: "
                              "write it elsewhere")
    check_mat_file(a.mat)
    _check_out(a.mat, a.force)


def _design_inputs(a: argparse.Namespace) -> tuple[Any, Any, Any, Any, Any]:
    """The vehicle, the linear path, the requirements, the loop config and the program."""
    from launchctl.apps.requirements import load_requirements
    from launchctl.design.loops import LoopConfig
    from launchctl.errors import ConfigError
    from launchctl.linear.linearize import LinearPath, linearize_path

    req = load_requirements(a.requirements).margins  # (checked before anything is computed)
    veh = _load_vehicle(a)
    prog = _design_program(a, veh)
    if a.path:
        path = LinearPath.load(a.path)
    else:
        from launchctl.progress import Steps

        with Steps(f"{a.command}: linearize", "slices", enabled=not getattr(a, "json", False)) as steps:
            path = linearize_path(veh, program=prog, progress=steps)
    if a.path:
        _check_made_for(a, veh, path=path)
    if a.path and prog is not None:
        _check_path_program(path, prog, a.path)
    if not (math.isfinite(a.delay_ms) and 0 <= a.delay_ms <= 500):
        raise ConfigError(f"--delay-ms must be in [0, 500] ms, got {a.delay_ms}")
    return veh, path, req, LoopConfig(delay_s=a.delay_ms / 1000.0), prog


def _design_program(a: argparse.Namespace, veh: Any) -> Any:
    """The pitch program the design starts from (``--program``, else the built-in one)."""
    from launchctl.flight.guidance import GravityTurn, default_program

    prog = GravityTurn.load(a.program) if getattr(a, "program", None) else default_program()
    _check_made_for(a, veh, program=prog)
    return prog


#: The program fields that set the nominal flight (the linear path's operating points).
_TRAJECTORY_FIELDS = ("t_kick_s", "kick_rad", "pitchover_s", "blend_s", "q_exo_Pa", "bias_rad", "bias_ramp_s")


def _check_path_program(path: Any, prog: Any, where: str) -> None:
    from launchctl.errors import ConfigError

    pm = path.meta.get("program")
    if not isinstance(pm, dict):
        return
    for k in _TRAJECTORY_FIELDS:
        v = pm.get(k)
        if isinstance(v, int | float) and not math.isclose(float(v), float(getattr(prog, k)), rel_tol=1e-9,
                                                           abs_tol=1e-12):
            raise ConfigError(f"--path {where} was linearized on a program with {k} = {v}, the program has "
                              f"{getattr(prog, k)}: re-run `lvctl linearize --program ...`")


def _cmd_design(a: argparse.Namespace) -> int:
    if a.controller == "both":
        return _cmd_design_both(a)
    import warnings

    from launchctl.design.synthesis import worst_margins
    from launchctl.flight.control import save_gains
    from launchctl.linear.linearize import relinearize_guidance

    _check_out(a.out, a.force)
    _check_mat(a)
    veh, path, req, cfg, prog = _design_inputs(a)
    from launchctl.design.system import design_law
    from launchctl.progress import Steps

    title = get_law(a.controller).title or a.controller
    with warnings.catch_warnings(), Steps(f"design: {title}", "slices", enabled=not a.json) as steps:
        warnings.simplefilter("ignore")
        # the law's steps: each slice designed, then analysed (a slice counts whole when analysed)
        res = design_law(a.controller, path, req, cfg, servo_bandwidth_rad_s=veh.nozzle.servo_bandwidth_rad_s,
                         max_deflection_rad=veh.nozzle.max_deflection_rad,
                         progress=lambda d, n: steps(d // 2, n // 2))
    worst = worst_margins(path, res)
    # the verdict is the loop that flies (guidance and every channel closed); the design rule
    # itself works on the attitude loop alone
    from launchctl.design.flown import FlownLoopConfig, analyse_flown

    if a.program:
        path = relinearize_guidance(path, veh, prog)  # the guidance gains of --program
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fa = analyse_flown(path, res.schedule, req, FlownLoopConfig.from_vehicle(veh), mimo=False)
    fw = fa.worst()
    flown_worst = {p: fw[p]["gain_margin_lower_dB"]["value"] for p in ("xi_cmd", "zeta_cmd", "zeta_diff")}
    save_gains(res.schedule, a.out, extra={**veh.hashes(), "requirements": req.to_dict(),
                                           "delay_s": cfg.delay_s, "all_pass": fa.all_pass,
                                           "verdict_from": "flown", "alone_all_pass": res.all_pass,
                                           "worst_margins": worst,
                                           "flown_worst_gain_margin_lower_dB": flown_worst})
    if a.mat:
        from launchctl.linear.matlab import write_mat

        write_mat(a.mat, path, {a.controller: res.schedule})
    from launchctl.verify.verification import flown_margin_rows, format_row, margin_set_label

    label = margin_set_label(req, a.requirements)
    bad = [format_row(r, label) for r in flown_margin_rows(fa)] if not fa.all_pass else []
    row = {"out": a.out, "controller": a.controller, "slices": len(path.slices), "all_pass": fa.all_pass,
           "verdict_from": "flown (guidance and every loop closed)", "flown_failures": len(fa.failures()),
           **{f"flown_worst_gain_margin_lower_dB_{p}": v for p, v in flown_worst.items()},
           "alone_all_pass": res.all_pass,
           **{f"alone_worst_{k}": v["value"] for k, v in worst.items()}}
    if a.json:
        row["requirements"] = label
        row["failed_requirements"] = bad
    _emit(row, a.json)
    if not a.json:
        _verdict(bad, f"every flown-loop requirement met at every slice and break point ({label})")
    return _exit(fa.all_pass)


#: Files ``lvctl design --controller both`` writes into its folder.
DESIGN_FILES = ("gains_pid.json", "gains_uir.json", "program.json", "linear_path.npz", "design.json")


def _cmd_design_both(a: argparse.Namespace) -> int:
    import warnings
    from pathlib import Path

    from launchctl.errors import ConfigError

    out = Path(a.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {a.out} is a file; --controller both writes a folder (gains_pid.json, "
                          "gains_uir.json, program.json, design.json)")
    if out.is_dir():
        # the folder is replaced whole: refuse one that holds anything but a design
        others = sorted(p.name for p in out.iterdir() if p.name not in DESIGN_FILES)
        if others:
            raise ConfigError(f"--out {a.out} holds other files ({', '.join(others[:3])}"
                              f"{', ...' if len(others) > 3 else ''}); the design replaces the folder whole: give a "
                              "new folder or one written by `lvctl design`")
        if any((out / f).exists() for f in DESIGN_FILES) and not a.force:
            raise ConfigError(f"{a.out} already holds a design; pass --force to overwrite it")
    if not out.parent.exists():
        raise ConfigError(f"output folder {str(out.parent)!r} does not exist")
    _check_mat(a)
    if getattr(a, "study_publish", False) and not a.force:
        from launchctl.apps.workspace import gains_file

        for law in law_names():
            if (a.study_dir / gains_file(law)).exists():
                raise ConfigError(f"--study {a.study} already holds {gains_file(law)}; pass --force to replace "
                                  "the study's design")
    veh, path, req, cfg, prog = _design_inputs(a)
    from launchctl.design.system import design_to_fixed_point, save_design
    from launchctl.progress import Phases

    # its rounds' phases on stderr (attitude laws, guidance search, final check); --json: none
    with warnings.catch_warnings(), Phases("design", enabled=not a.json) as phases:
        warnings.simplefilter("ignore")
        d = design_to_fixed_point(veh, prog, path=path, req=req, loop_config=cfg, progress=phases)
    save_design(d, out, vehicle=veh, command="lvctl " + " ".join(sys.argv[1:]) if sys.argv[1:] else "lvctl design")
    published = _publish_design(a, out)
    if a.mat:
        from launchctl.linear.matlab import write_mat

        write_mat(a.mat, d.path, d.schedules)
    s = d.summary()
    row: dict[str, Any] = {"out": str(out), "slices": len(path.slices), "all_pass": d.all_pass,
                           "verdict_from": "flown (guidance and every loop closed), both laws",
                           "separation_ok": d.separation_ok(), **d.guidance_gains()}
    for law, v in s["laws"].items():
        row[f"{law}_flown_failures"] = v["flown_failures"]
        for p in ("xi_cmd", "zeta_cmd"):
            row[f"{law}_flown_worst_gain_margin_lower_dB_{p}"] = v["worst"][p]["gain_margin_lower_dB"]
        row[f"{law}_separation_worst_ratio_y"] = v["separation_worst_ratio"].get("y")
    row["design_time_s"] = round(d.timings_s["total"], 2)
    if published:
        row["study_files"] = published
    from launchctl.verify.verification import joint_design_failures

    bad = joint_design_failures(d, _margin_label(req, a.requirements))
    if a.json:
        row["failed_requirements"] = bad
    _emit(row, a.json)
    if not a.json:
        _verdict(bad, "every flown-loop requirement of both laws and the bandwidth separation met "
                      f"({_margin_label(req, a.requirements)})")
    return _exit(d.all_pass)


def _publish_design(a: argparse.Namespace, out: Path) -> list[str]:
    """``design --study DIR``: the design's gains, program and linear path also become the
    study's (``DIR/gains_<law>.json``, ``DIR/pitch_program.json``, ``DIR/linear_path.npz``, as
    ``lvctl study`` lays them out); the files written."""
    if not getattr(a, "study_publish", False):
        return []
    from launchctl.apps.workspace import PATH_FILE, PROGRAM_FILE
    from launchctl.io import atomic_write_bytes

    pairs = [(f, f) for f in sorted(p.name for p in out.glob("gains_*.json"))]
    pairs += [("program.json", PROGRAM_FILE), ("linear_path.npz", PATH_FILE)]
    done = []
    for src, dst in pairs:
        if (out / src).is_file():
            atomic_write_bytes(a.study_dir / dst, (out / src).read_bytes())
            done.append(str(a.study_dir / dst))
    return done


def _margin_label(req: Any, path: str | None) -> str:
    from launchctl.verify.verification import margin_set_label

    return margin_set_label(req, path)


def _verdict(bad: Sequence[str], passed: str) -> None:
    """The FAIL lines, or one PASS line."""
    _print_lines(bad or [f"PASS: {passed}"])


def _float_list(text: str, name: str) -> list[float]:
    from launchctl.errors import ConfigError

    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ConfigError(f"{name} must be a comma list of numbers, got {text!r}") from None
    if not vals or not all(math.isfinite(v) for v in vals):
        raise ConfigError(f"{name} must be a comma list of finite numbers, got {text!r}")
    return vals


def _cmd_bending_filter(a: argparse.Namespace) -> int:
    """Design the bending filters (:func:`launchctl.design.bending.design_bending_filters`)."""
    from launchctl.design.bending import check_bending_filters, design_bending_filters
    from launchctl.errors import ConfigError
    from launchctl.flight.control import load_gains
    from launchctl.linear.linearize import LinearPath, linearize_path
    from launchctl.vehicle.config import replace as vreplace

    _check_out(a.out, a.force)
    veh = _load_vehicle(a)
    prog = _design_program(a, veh)
    sched = load_gains(a.gains)
    _check_made_for(a, veh, gains={sched.law: sched})
    rp = LinearPath.load(a.path) if a.path else linearize_path(veh, program=prog)
    if len(rp.slices[0].state_names) > 15:
        raise ConfigError("--path must be the rigid vehicle's path (it has slosh or bending states)")
    if a.path:
        _check_made_for(a, veh, path=rp)
    vf = vreplace(veh, slosh=vreplace(veh.slosh, enabled=True), flex=vreplace(veh.flex, enabled=True))
    fp = linearize_path(vf, times=[float(s.data["t_s"]) for s in rp.slices], program=prog)
    bf, rows = design_bending_filters(fp, rp, sched, sched.law, vf)
    checks = check_bending_filters(fp, rp, sched, sched.law, vf, bf)
    bf.save(a.out)
    n_ok = sum(c.ok for c in checks)
    bad = [f"FAIL bending criterion at t = {c.t_s:.1f} s: " + "; ".join(c.failed) for c in checks if not c.ok]
    out = {"out": a.out, "law": sched.law, "slices": len(checks), "slices_passing": n_ok,
           "design_rows": [{k: r[k] for k in ("t_s", "lowpass_ratio", "lowpass_zeta")} for r in rows],
           "failed_requirements": bad}
    if a.json:
        print(json.dumps(out))
        return _exit(not bad)
    print(f"{sched.law.upper()} bending filters -> {a.out}: {n_ok} of {len(checks)} slices meet the criterion "
          "(first mode phase-stabilized, modes 2-3 gain-stabilized, frequencies +-20 %, rigid requirements "
          "with the filters; docs/flex.md)")
    _verdict(bad, "every slice meets the bending criterion")
    return _exit(not bad)


def _margins_choices(a: argparse.Namespace, path: Any) -> tuple[tuple[str, ...] | None, list[str],
                                                                 list[float] | None]:
    """The break points, confirmation channels and confirmation times of ``lvctl margins``,
    checked (and ``--workers``)."""
    from launchctl.design import flown as fl
    from launchctl.errors import ConfigError

    points = None
    if a.points:
        points = tuple(p.strip() for p in a.points.split(",") if p.strip())
        for p in points:
            if p not in fl.ALL_POINTS:
                raise ConfigError(f"--points: unknown break point {p!r} (known: {', '.join(fl.ALL_POINTS)})")
    channels = [c.strip() for c in a.confirm_channels.split(",") if c.strip()]
    for c in channels:
        if c not in ("x", "y", "z"):
            raise ConfigError(f"--confirm-channels: unknown channel {c!r} (x, y or z)")
    ctimes = None
    if a.confirm_times:
        ctimes = _float_list(a.confirm_times, "--confirm-times")
        t_end = path.slices[-1].data["t_s"]
        for t in ctimes:
            if not 0 < t < t_end:
                raise ConfigError(f"--confirm-times: {t:g} s is outside the flight (0 to {t_end:.2f} s)")
    if isinstance(a.workers, bool) or a.workers < 1 or a.workers > 256:
        raise ConfigError(f"--workers must be in [1, 256], got {a.workers}")
    return points, channels, ctimes


def _margins_loop(a: argparse.Namespace, veh: Any, path: Any, prog: Any) -> tuple[Any, Any, Any, Any]:
    """``(path, program, flown-loop config, bending filters)`` of ``lvctl margins``.

    With ``--program`` and ``--path`` the path is re-differenced with the program's
    guidance; an existing report without ``--force`` and a path with structural states
    are refused.
    """
    from launchctl.design import flown as fl
    from launchctl.errors import ConfigError

    program = None
    if a.program:
        program = prog
        if a.path:
            # the flown loop with --program's guidance gains on the path's operating points
            from launchctl.linear.linearize import relinearize_guidance

            path = relinearize_guidance(path, veh, program)
    if a.report and not a.force:
        from launchctl.outputs.margin_report import REPORT_FILES

        for f in REPORT_FILES:
            if (Path(a.report) / f).exists():
                raise ConfigError(f"{str(Path(a.report) / f)!r} exists; pass --force to overwrite the report")
    fcfg = fl.FlownLoopConfig.from_vehicle(veh)
    if len(getattr(path.slices[0], "state_names", ())) > 15:
        raise ConfigError("the margins run on the rigid vehicle (the path has slosh or bending states): switch "
                          "[slosh] and [flex] off and pass --structure to check them")
    bfilt = None
    if a.bending_filter:
        from dataclasses import replace as _dc_replace

        from launchctl.flight.bending_filter import BendingFilter

        bfilt = BendingFilter.load(a.bending_filter)
        fcfg = _dc_replace(fcfg, bending_filter=bfilt)  # the rigid margins with the filters in the loop
    return path, program, fcfg, bfilt


@dataclass
class _MarginRun:
    """What ``lvctl margins`` computed: the inputs it analysed and every result."""

    sched: Any
    req: Any
    label: str
    cfg: Any  # the attitude-loop-alone design configuration
    fcfg: Any  # the flown-loop configuration
    res: Any  # the attitude loop alone (launchctl.design.synthesis.analyse)
    fa: Any  # the loop that flies, or None (--view alone)
    rows: Any
    worst: Any
    conf: Any  # the nonlinear confirmation, or None
    structure: Any  # the slosh and bending check, or None
    bfilt: Any  # the bending filters, or None
    report: Any  # the paths of the report, or None


def _margins_verdict(m: _MarginRun) -> tuple[bool, list[Any]]:
    """The margin verdict (the flown loop's when analysed, else the loop alone's) and the
    requirement rows that fail it."""
    from launchctl.verify.verification import alone_margin_rows, flown_margin_rows

    if m.fa is not None:
        # the verdict: every flown-loop requirement, and the bandwidth separation of the
        # guidance loops when their break points (psi_ref, theta_ref, phi_ref) were analysed
        sep_ok = all(c["all_ok"] for c in m.fa.separation()["channels"].values())
        verdict_ok = m.fa.all_pass and sep_ok
        bad_rows = flown_margin_rows(m.fa) if not verdict_ok else []
    else:
        verdict_ok = m.res.all_pass
        bad_rows = [r for r in alone_margin_rows(m.worst, m.req) if not r.passed] if not verdict_ok else []
        if not verdict_ok and not bad_rows:  # a failure that is not one of the five margins
            from launchctl.verify.verification import RequirementRow

            bad_rows = [RequirementRow("closed_loop_stable", "a slice unstable or not confirmed", "every slice stable",
                                       "", False, "==")]
    return verdict_ok, bad_rows


def _margins_summary(a: argparse.Namespace, m: _MarginRun) -> tuple[dict[str, Any], bool, list[str]]:
    """``(JSON summary, verdict, FAIL lines)`` of ``lvctl margins``, the slosh and bending
    criterion included."""
    from launchctl.design import flown as fl
    from launchctl.verify.verification import format_row

    verdict_ok, bad_rows = _margins_verdict(m)
    bad = [format_row(r, m.label) for r in bad_rows]
    out: dict[str, Any] = {"gains": a.gains, "law": m.sched.law, "all_pass": verdict_ok,
                           "verdict_from": "flown" if m.fa is not None else "alone",
                           "requirements": m.req.to_dict(), "requirement_set": m.label,
                           "failed_requirements": bad, "report": m.report}
    if m.fa is not None:
        out["flown"] = m.fa.to_dict()
    if a.view != "flown":
        out["alone"] = {"all_pass": m.res.all_pass, "worst": m.worst, "rows": m.rows,
                        "delay_s": m.cfg.delay_s}
    if m.conf is not None:
        out["confirmation"] = m.conf.to_dict()
        if m.fa is not None:
            out["confirmation_vs_prediction"] = fl.prediction_table(m.fa, m.conf)
    structure, bfilt = m.structure, m.bfilt
    if structure is not None:
        out["structure"] = {k: v for k, v in structure.items() if k != "bode"}
        n = len(structure["rows"])
        ok = structure["n_pass"] == n if structure["n_pass"] is not None else structure["n_pass_unfiltered"] == n
        if not ok:
            verdict_ok = False
            bad.append(f"FAIL slosh and bending criterion: {structure['n_pass'] if bfilt is not None else structure['n_pass_unfiltered']}"
                       f" of {n} slices, required: every slice ({'with' if bfilt is not None else 'without'} "
                       "bending filters; docs/flex.md)")
        out["all_pass"] = verdict_ok
        out["failed_requirements"] = bad
    return out, verdict_ok, bad


def _print_margins(a: argparse.Namespace, m: _MarginRun, verdict_ok: bool) -> None:
    """The terminal output of ``lvctl margins`` (without ``--json``), up to the FAIL lines."""
    from launchctl.design import flown as fl

    fa, res, conf, structure = m.fa, m.res, m.conf, m.structure
    law = m.sched.law.upper()
    if fa is not None:
        print(f"{law} schedule {a.gains}, the loop that flies (guidance and all channels closed, "
              f"{m.fcfg.delay_s * 1e3:.0f} ms hold): {'ALL REQUIREMENTS MET' if verdict_ok else 'REQUIREMENTS NOT MET'}")
        print(fl.worst_table(fa))
        for ch, d in fa.separation()["channels"].items():
            wr = d["worst"]
            print(f"  bandwidth separation, channel {ch}: attitude / guidance crossover at least "
                  f"{wr['ratio']:.2f} (t = {wr['t_s']:.1f} s; required >= {fl.BANDWIDTH_SEPARATION:g})"
                  + ("" if d["all_ok"] else "  NOT MET"))
        nfail = len(fa.failures())
        if nfail:
            print(f"{nfail} slice/break-point pairs fail; the JSON (--json) and the report list them")
    if a.view != "flown":
        print(f"attitude loop alone (each channel broken alone, reference held, {m.cfg.delay_s * 1e3:.0f} ms delay): "
              f"{'all requirements met' if res.all_pass else 'requirements not met'}")
        from launchctl.verify.verification import alone_worst_table

        print(alone_worst_table(m.worst, m.req))
    if conf is not None:
        print("nonlinear confirmation (6DoF, guidance active, gain or delay inserted at the nozzle command):")
        print(fl.prediction_text(fa, conf) if fa is not None else conf.table())
    if structure is not None:
        n = len(structure["rows"])
        print(f"slosh and bending: {structure['n_pass_unfiltered']} of {n} slices meet the criterion without bending "
              "filters" + (f", {structure['n_pass']} of {n} with them" if m.bfilt is not None else ""))
    if m.report:
        print(f"report: {m.report['html']}")


def _cmd_margins(a: argparse.Namespace) -> int:
    """``lvctl margins``: the margins of a gain schedule along the flight (and the report)."""
    import warnings

    from launchctl.design import flown as fl
    from launchctl.design.synthesis import analyse, margin_rows, worst_margins
    from launchctl.flight.control import load_gains
    from launchctl.io import json_safe

    sched = load_gains(a.gains)
    veh, path, req, cfg, prog = _design_inputs(a)
    _check_made_for(a, veh, gains={sched.law: sched})
    points, channels, ctimes = _margins_choices(a, path)
    path, program, fcfg, bfilt = _margins_loop(a, veh, path, prog)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = analyse(path, sched, req, cfg)
        fa = fl.analyse_flown(path, sched, req, fcfg, points=points) if a.view != "alone" else None
        structure = None
        if a.structure:
            from launchctl.design.bending import structural_report

            structure = structural_report(path, veh, sched, bending_filter=bfilt, program=prog)
    rows = margin_rows(path, res)
    worst = worst_margins(path, res)
    conf = None
    if a.confirm:
        from launchctl.design.confirm import confirm_margins
        from launchctl.progress import Steps

        with Steps("margins: nonlinear confirmation", "searches", enabled=not a.json) as steps:
            conf = confirm_margins(ctimes, laws=[sched.law], channels=channels, vehicle=veh, program=program,
                                   gains={sched.law: sched}, workers=a.workers, path=path, progress=steps)
    report = None
    if a.report:
        from launchctl.outputs.margin_report import write_margin_report

        report = write_margin_report(a.report, path, {sched.law: res}, veh, force=True,
                                     flown={sched.law: fa} if fa is not None else None,
                                     confirmation=conf,
                                     bending={sched.law: structure} if structure is not None else None)
    m = _MarginRun(sched, req, _margin_label(req, a.requirements), cfg, fcfg, res, fa, rows, worst, conf, structure,
                   bfilt, report)
    out, verdict_ok, bad = _margins_summary(a, m)
    if a.json:
        print(json.dumps(json_safe(out), allow_nan=False))
        return _exit(verdict_ok)
    _print_margins(a, m, verdict_ok)
    view = "the loop that flies" if fa is not None else "the attitude loop alone"
    _verdict(bad, f"every requirement of {view} met at every slice and break point ({m.label})")
    return _exit(verdict_ok)


def _verify_rrd_folder(a: argparse.Namespace, laws: Sequence[str]) -> None:
    """Check the recordings of ``lvctl verify --rrd DIR`` (every one, before the first
    flight) and make the folder."""
    from launchctl.errors import ConfigError
    from launchctl.verify.verification import rrd_name

    d = Path(a.rrd)
    if d.exists() and not d.is_dir():
        raise ConfigError(f"--rrd {a.rrd} exists and is not a folder")
    for law in laws:  # every recording checked before the first flight
        for fb in ("estimated", "truth"):
            if (d / rrd_name(law, fb, a.seed)).exists() and not a.force:
                raise ConfigError(f"{d / rrd_name(law, fb, a.seed)} exists; pass --force to overwrite it")
    d.mkdir(parents=True, exist_ok=True)


def _verify_flights(a: argparse.Namespace, laws: Sequence[str], scheds: dict[str, Any], veh: Any, prog: Any,
                    req: Any) -> Any:
    """The verification flights of ``lvctl verify`` (estimated and truth feedback per law,
    and the reference steps with ``--steps``) as a :class:`launchctl.verify.verification.VerificationReport`."""
    from launchctl.apps.recordings import record_verification
    from launchctl.verify.verification import (
        VerificationReport,
        rrd_name,
        step_comparison,
        step_times,
        verify_run,
    )

    rep = VerificationReport(requirements=req)
    for law in laws:
        sched = scheds[law]
        for fb in ("estimated", "truth"):
            kw = {"vehicle": veh, "schedule": sched, "program": prog, "seed": a.seed, "feedback": fb,
                  "requirements": req}
            rep.runs.append(record_verification(Path(a.rrd) / rrd_name(law, fb, a.seed), law, **kw) if a.rrd
                            else verify_run(law, **kw))
        if a.steps:
            for name, t in step_times(veh, prog).items():
                c = step_comparison(law, t, vehicle=veh, schedule=sched, program=prog)
                c["point"] = name
                rep.steps.append(c)
    return rep


def _print_verify(rep: Any, veh: Any, label: str, set_name: str, bad: Sequence[str], n_fail: int) -> None:
    """The terminal output of ``lvctl verify`` (without ``--json``): the requirements, the
    runs, the steps, the FAIL lines and the verdict."""
    from launchctl.tables import sig
    from launchctl.verify.verification import describe_requirements, run_table

    req = rep.requirements
    print(describe_requirements(req, veh.nozzle.max_deflection_rad))
    print(run_table(rep.runs))
    for c in rep.steps:
        nl, li = c["nonlinear"], c["linear"]
        print(f"step {c['law']} at {c['point']} (t = {sig(c['t_step_s'])} s): overshoot {sig(nl['overshoot_pct'])} % "
              f"(linear {sig(li['overshoot_pct'])} %), settling {sig(nl['settling_time_s'])} s "
              f"(linear {sig(li['settling_time_s'])} s)")
    _print_lines(bad)
    if n_fail == 0:
        print(f"VERIFICATION PASSED: every requirement of the {label} met in all {len(rep.runs)} runs")
    else:
        print(f"VERIFICATION FAILED: {n_fail} of {len(rep.runs)} runs fail a requirement of the {label}")
        if set_name == "nominal":
            dsp = type(req).dispersed()
            print(f"note: the nominal set is the still-air one (alpha <= {req.max_alpha_deg:g} deg, lift <= "
                  f"{req.max_lift_N / 1e3:g} kN); a Monte Carlo campaign in the dispersed winds checks the "
                  f"dispersed set (alpha <= {dsp.max_alpha_deg:g} deg, lift <= {dsp.max_lift_N / 1e3:g} kN)")


def _cmd_verify(a: argparse.Namespace) -> int:
    """``lvctl verify``: the nonlinear verification flights of one law or both."""
    from launchctl.apps.requirements import load_requirements
    from launchctl.flight.control import load_gains
    from launchctl.flight.guidance import GravityTurn
    from launchctl.io import atomic_write_text

    req = load_requirements(a.requirements).nominal
    veh = _load_vehicle(a)
    prog = GravityTurn.load(a.program) if a.program else None
    laws = ("pid", "uir") if a.controller == "both" else (a.controller,)
    gains = {"pid": a.gains_pid, "uir": a.gains_uir}
    from launchctl.flight.guidance import default_program
    from launchctl.verify.verification import default_schedule

    scheds = {law: load_gains(gains[law]) if gains[law] else None for law in laws}
    _check_made_for(a, veh, program=prog if prog is not None else default_program(),
                    gains={law: scheds[law] or default_schedule(law) for law in laws})
    if a.out:
        _check_out(a.out, a.force)
    if a.rrd:
        _verify_rrd_folder(a, laws)
    rep = _verify_flights(a, laws, scheds, veh, prog, req)
    from launchctl.verify.verification import failed_rows, format_row, requirement_set_name

    doc = rep.to_dict()
    req = rep.requirements
    set_name = requirement_set_name(req)
    label = f"{set_name} set" + (f" of requirements file {a.requirements}" if a.requirements else "")
    bad: list[str] = []
    for r in rep.runs:
        bad += [format_row(x, label) + f" [{r.law}/{r.feedback}]"
                for x in failed_rows(r.rows(req, veh.nozzle.max_deflection_rad))]
    n_fail = sum(not r.all_pass for r in rep.runs)
    # the verdict: every run, estimated and truth feedback (doc["all_pass"]: the estimated runs)
    ok = n_fail == 0
    doc["requirement_set"] = set_name
    doc["all_runs_pass"] = ok
    doc["failed_requirements"] = bad
    if a.out:
        atomic_write_text(a.out, json.dumps(doc, indent=1, allow_nan=False, default=str) + "\n")
    if a.json:
        print(json.dumps(doc, allow_nan=False, default=str))
    else:
        _print_verify(rep, veh, label, set_name, bad, n_fail)
    return _exit(ok)


def _cmd_study(a: argparse.Namespace) -> int:
    from launchctl.apps.study import print_summary, run_study
    from launchctl.errors import ConfigError

    if not (1 <= a.mc_runs <= MAX_RUNS and 1 <= a.workers <= MAX_WORKERS):
        raise ConfigError(f"--mc-runs must be in [1, {MAX_RUNS}] and --workers in [1, {MAX_WORKERS}], "
                          f"got {a.mc_runs} and {a.workers}")
    s = run_study(a.out, vehicle_path=a.vehicle, vehicle_set=_vehicle_sets(a), force=a.force, mc_runs=a.mc_runs,
                  workers=a.workers, seed=a.seed, quiet=a.quiet, requirements=a.requirements)
    if a.json:
        print(json.dumps(s, allow_nan=False, default=str))
    else:
        print_summary(s)
    # the verdicts: study.study_verdicts (target, joint design, flown margins, each verification
    # flight, each Monte Carlo campaign)
    return _exit(bool(s.get("all_pass", all(v["passed"] for v in s.get("verdicts", [])))))


def _cmd_simulate(a: argparse.Namespace) -> int:
    from launchctl.flight.guidance import GravityTurn, default_program
    from launchctl.flight.metrics import flight_metrics
    from launchctl.flight.sim import simulate

    veh = _load_vehicle(a)
    e = [math.radians(v) for v in a.euler0_deg]
    ctrl_name = a.controller or ("pid" if a.scenario == "gravity-turn" else "none")
    guidance = None
    if a.scenario == "gravity-turn":
        guidance = GravityTurn.load(a.program) if a.program else default_program()
    elif a.program:
        guidance = GravityTurn.load(a.program)
    if guidance is not None or (a.gains and ctrl_name != "none"):
        from launchctl.flight.control import load_gains

        _check_made_for(a, veh, program=guidance,
                        gains={ctrl_name: load_gains(a.gains)} if a.gains and ctrl_name != "none" else None)
    ctrl = _controller(ctrl_name, a.gains, veh)
    if a.bending_filter:
        from launchctl.errors import ConfigError
        from launchctl.flight.bending_filter import BendingFilter

        if not hasattr(ctrl, "add_bending_filter"):
            raise ConfigError("--bending-filter needs a compiled control law (--controller pid or uir)")
        ctrl.add_bending_filter(BendingFilter.load(a.bending_filter))
    r = simulate(veh, euler0_rad=e, disturbances=a.disturbances, seed=a.seed, until=a.until,
                 output_rate_hz=a.output_rate_hz, controller=ctrl, guidance=guidance)
    from launchctl.provenance import versions

    m = flight_metrics(r)
    m["scenario"] = a.scenario
    m["controller"] = ctrl_name
    m["software_versions"] = versions()
    _emit(m, a.json)
    # no requirement beyond the flight itself: reaching the requested stop (--until) is the
    # verdict; a flight that ended otherwise (impact, tumbling, lost_control, ...) exits 1
    if not r.success and not a.json:
        print(f"FAIL completed: status {r.status} ({r.message}), required: reach {r.until} "
              f"(--until {a.until})")
    return _exit(r.success)


def _cmd_target(a: argparse.Namespace) -> int:
    from launchctl.errors import ConfigError
    from launchctl.flight.control import load_gains
    from launchctl.flight.guidance import BurnoutTarget, target_gravity_turn

    if not (math.isfinite(a.terminal_gain) and 0.0 <= a.terminal_gain <= 1.0):
        raise ConfigError(f"--terminal-gain must be in [0, 1] (0: off, 1: the full terminal law), got {a.terminal_gain}")
    _check_out(a.out, a.force)
    veh = _load_vehicle(a)
    tgt = BurnoutTarget(altitude_m=a.altitude_km * 1000.0, flight_path_angle_deg=a.fpa_deg)
    gains = load_gains(a.gains) if a.gains else None
    if gains is not None:
        _check_made_for(a, veh, gains={a.controller: gains})
    from launchctl.progress import progress_bar

    # the solve's flights are not known in advance: the count and the rate, no time left
    bar = progress_bar(None, "target", "flights", enabled=not (a.quiet or a.json))
    try:
        res = target_gravity_turn(tgt, veh, a.controller, gains, terminal_gain=a.terminal_gain, progress=bar.update)
    finally:
        bar.close()
    d = res.to_dict()
    res.program.save(a.out, extra={"target": d["target"], "achieved": res.achieved,
                                   "controller": a.controller, **veh.hashes(),
                                   "flights": len(res.iterations)})
    from launchctl.verify.verification import failed_rows, format_row, target_rows

    bad = [format_row(r, "the target's tolerance") for r in failed_rows(target_rows(tgt, res.achieved))]
    summary = {"out": a.out, "converged": res.converged, "flights": len(res.iterations),
               "kick_deg": math.degrees(res.program.kick_rad),
               "bias_deg": math.degrees(res.program.bias_rad),
               **{f"achieved_{k}": v for k, v in res.achieved.items()}}
    if a.json:
        summary["failed_requirements"] = bad
    _emit(summary, a.json)
    if not a.json:
        _print_lines(bad or [f"PASS: burnout within {tgt.altitude_tol_m / 1e3:g} km and {tgt.fpa_tol_deg:g} deg of "
                             f"the target ({tgt.altitude_m / 1e3:g} km, {tgt.flight_path_angle_deg:g} deg)"])
    # a target out of reach raises TargetingError (exit 2, no program written)
    return _exit(res.converged and not bad)


def _cmd_montecarlo(a: argparse.Namespace) -> int:
    from pathlib import Path

    from launchctl.errors import ConfigError

    if a.mc_command is None:
        sys.stderr.write("lvctl: error: montecarlo needs an action: run, report or replay "
                         "(lvctl montecarlo ACTION --help)\n")
        return 2
    if a.mc_command == "run":
        return _mc_run(a)
    if a.mc_command == "report":
        return _mc_report(a)
    if a.rrd:
        p = Path(a.rrd)
        if p.suffix != ".rrd":
            raise ConfigError(f"--rrd must name a .rrd file, got {a.rrd!r}")
        if p.exists() and not a.force:
            raise ConfigError(f"{a.rrd} exists; pass --force to overwrite it")
    from launchctl.outputs.montecarlo_report import failure_lines, replay_summary
    from launchctl.verify.replay import replay_stored_run

    if not 0 <= a.run <= MAX_RUN_INDEX:
        raise ConfigError(f"--run must be in [0, {MAX_RUN_INDEX}], got {a.run}")
    if a.rrd:
        from launchctl.outputs.rerun_log import check_rrd_target

        check_rrd_target(a.rrd)
    rp = replay_stored_run(a.store_file, a.run, recording=bool(a.rrd))
    if a.rrd:  # the workflow flew it; the writer is called here
        from launchctl.outputs.rerun_log import write_verification_rrd

        write_verification_rrd(a.rrd, rp.recording)
    res = replay_summary(rp, rrd=a.rrd)
    if a.json:
        print(json.dumps(res, allow_nan=True, default=str))
    else:
        m = res["metrics"]
        print(f"run {res['index']} of {a.store_file}: status {res['status']}, seed {json.dumps(res['seed'])}, "
              f"noise seed {m.get('noise_seed')}, {res['wall_s']:.2f} s")
        from launchctl.tables import key_value_text

        for k in ("max_angle_error_deg", "rms_angle_error_deg", "max_alpha_deg", "max_qalpha_Pa_deg", "max_lift_N",
                  "max_nozzle_angle_deg", "max_abs_x_m", "burnout_altitude_m", "burnout_flight_path_angle_deg"):
            print(f"  {k:<32}{key_value_text(k, m.get(k))}")
        if isinstance(m.get("message"), str):  # e.g. an invalid draw: the parameter and the rule it broke
            print(f"  message: {m['message']}")
        print("  failed: " + (", ".join(res["failed"]) or "none"))
        _print_lines(failure_lines(res["failures"]), "  ")
        if res["identical"]:
            print("IDENTICAL to the stored run (status, metrics, passes, seed and histories bit for bit)")
        else:
            print("DIFFERS from the stored run: " + "; ".join(res["differences"][:10]))
        if res["rrd"]:
            print(f"recording: {res['rrd']}" + ("" if res.get("rrd_flight_identical") else
                                                " (WARNING: the recorded flight differs from the stored run)"))
    # 0: the run replays bit for bit and meets every requirement; 1: it differs, or it fails a
    # requirement (as stored: a failing run replayed faithfully is still a failing flight)
    return _exit(res["identical"] and res["failures"]["n_failed"] == 0)


def _stored_vehicle_hash(store: str) -> str | None:
    """The vehicle hash a campaign store records (``None``: no store, or not a readable one;
    the runner then says why)."""
    from launchctl.campaign.store import CampaignStore

    if not Path(store).is_file():
        return None
    try:
        with CampaignStore.open(store, verify=False) as st:
            h = st.config.get("vehicle_hash")
    except Exception:  # noqa: BLE001 - the runner's own check names the problem
        return None
    return h if isinstance(h, str) else None


def _mc_run_config(a: argparse.Namespace) -> dict[str, Any]:
    """The campaign configuration of ``lvctl montecarlo run`` (its file paths absolute),
    after the checks of its sizes and input files."""
    from launchctl.errors import ConfigError
    from launchctl.verify.montecarlo import campaign_config

    if not 1 <= a.runs <= MAX_RUNS:
        raise ConfigError(f"--runs must be in [1, {MAX_RUNS}], got {a.runs}")
    if not 1 <= a.workers <= MAX_WORKERS:
        raise ConfigError(f"--workers must be in [1, {MAX_WORKERS}], got {a.workers}")
    if not (math.isfinite(a.history_rate_hz) and 0.01 <= a.history_rate_hz <= 100):
        raise ConfigError(f"--history-rate-hz must be in [0.01, 100] Hz, got {a.history_rate_hz}")

    def absolute(p: str | None) -> str | None:
        return None if p is None else str(Path(p).resolve())

    from launchctl.apps.requirements import load_requirements

    req = load_requirements(a.requirements).dispersed if a.requirements else None
    from launchctl.flight.control import load_gains
    from launchctl.flight.guidance import GravityTurn, default_program
    from launchctl.verify.verification import default_schedule

    veh = _load_vehicle(a)
    if not (a.resume and _stored_vehicle_hash(a.store) not in (None, veh.config_hash())):
        # (a --resume with another vehicle is refused by the store, naming what changed)
        _check_made_for(a, veh, program=GravityTurn.load(a.program) if a.program else default_program(),
                        gains={a.controller: load_gains(a.gains) if a.gains else default_schedule(a.controller)})
    return campaign_config(a.controller, vehicle_path=absolute(a.vehicle), vehicle_set=_vehicle_sets(a),
                           gains_path=absolute(a.gains), requirements=req,
                           program_path=absolute(a.program), history_rate_hz=a.history_rate_hz,
                           bending_filter_path=absolute(a.bending_filter))


def _print_mc_run(a: argparse.Namespace, s: Any, dig: dict[str, Any], ok: bool, rate: float) -> None:
    """The terminal output of ``lvctl montecarlo run`` (without ``--json``): the campaign,
    the pass fractions, the verdict with its drivers and the worst runs."""
    from launchctl.outputs.montecarlo_report import GOAL, failure_lines
    from launchctl.tables import Column, Table, sig, sig_vs, signed

    fails = dig["failures"]
    where = f"{s.workers} process(es)" if s.mode != "dask" else f"Dask at {a.scheduler}"
    print(f"campaign {s.name!r}: {s.n_done}/{s.n_runs} runs, controller {a.controller.upper()}, seed "
          f"{s.campaign_seed}, config {s.config_hash[:12]}, store {a.store}")
    print(f"ran {s.n_new} new run(s) (skipped {s.n_skipped} already stored) in {s.wall_s:.1f} s on {where}: "
          f"{rate:.2f} runs/s")
    print("status: " + ", ".join(f"{k} {v}" for k, v in s.status_counts.items()))
    print(_requirements_line(fails))
    tab = Table([Column("requirement"), Column("pass"), Column("runs"), Column("fraction", align=">"),
                 Column("lower 95%", align=">"),
                 Column(f"goal {sig(100 * GOAL, trim=True)} %")])
    for name, r in dig["requirements"].items():
        tab.add_row([name, r["passes"], r["n"], sig_vs(r["fraction"], GOAL), sig_vs(r["lower_bound"], GOAL),
                     r["standing"]])
    print(tab.render())
    failing = [k for k, r in dig["requirements"].items() if r["failures"] and k != "(all requirements)"]
    alls = dig["requirements"]["(all requirements)"]
    if ok and not failing:
        print(f"VERDICT: every requirement met in all {s.n_done} runs (pass probability >= "
              f"{sig_vs(100 * alls['lower_bound'], 100 * GOAL)} % at 95 % confidence; {fails['label']})")
    else:
        _print_lines(failure_lines(fails))
        print(f"VERDICT: {alls['passes']} of {s.n_done} runs meet every requirement of the {fails['label']}; failing: "
              + ", ".join(f"{k} ({dig['requirements'][k]['failures']})" for k in failing))
        for k, d in dig["drivers"].items():
            print(f"  top driver of {k}: {d['feature']} ({signed(d['shift_sigma'])} sigma in the failing runs, "
                  f"r = {signed(d['r'])}, p = {sig(d['p_value'])})")
    if dig["worst"]:
        print("worst runs (largest requirement ratio metric/limit; > 1 fails):")
        worst = Table([Column("run"), Column("ratio", align=">"), Column("requirement"), Column("failed"),
                       Column("seed"), Column("replay")], indent="  ")
        for w in dig["worst"]:
            worst.add_row([w["index"], sig_vs(w["worst_ratio"], 1.0), w["worst_requirement"],
                           ",".join(w["failed"]) or "-", json.dumps(w["seed"]), w["replay"]])
        print(worst.render())
    for n in [*s.notes, *dig["notes"]]:
        print(f"note: {n}")
    print(f"report: lvctl montecarlo report {a.store} --out DIR")


def _mc_run(a: argparse.Namespace) -> int:
    """``lvctl montecarlo run``: run (or resume) a campaign into its store and summarize it."""
    from launchctl.campaign import RunFailedError, run_campaign
    from launchctl.errors import SimulationError
    from launchctl.outputs.montecarlo_report import campaign_digest, failure_lines
    from launchctl.verify.montecarlo import changed_inputs, run_one

    cfg = _mc_run_config(a)
    try:
        s = run_campaign(run_one, cfg, n_runs=a.runs, campaign_seed=a.seed, store_path=a.store,
                         workers=a.workers, scheduler_address=a.scheduler, resume=a.resume, force=a.force,
                         progress=False if (a.quiet or a.json) else None, quiet=a.quiet or a.json,
                         explain_mismatch=changed_inputs)
    except RunFailedError as exc:  # one line; the finished runs are in the store
        raise SimulationError(Exception.__str__(exc) + f" [seed {json.dumps(exc.seed)}]") from None
    dig = campaign_digest(a.store)
    fails = dig["failures"]
    ok = fails["n_failed"] == 0  # the verdict: every run meets every requirement of the campaign's set
    rate = s.n_new / s.wall_s if s.wall_s > 0 else math.nan
    if a.json:
        print(json.dumps({"summary": s.to_dict(), "runs_per_s": rate, **dig,
                          "failed_requirements": failure_lines(fails) if not ok else []},
                         allow_nan=True, default=str))
        return _exit(ok)
    _print_mc_run(a, s, dig, ok, rate)
    return _exit(ok)


def _requirements_line(fails: dict[str, Any]) -> str:
    """``requirement set: dispersed (...)``: the set the campaign's runs were checked against."""
    from launchctl.verify.verification import VerificationRequirements, describe_requirements

    return describe_requirements(VerificationRequirements.from_dict(fails["requirements"]))


def _mc_report(a: argparse.Namespace) -> int:
    from launchctl.campaign import CampaignStore
    from launchctl.errors import ConfigError
    from launchctl.outputs.montecarlo_report import (
        campaign_inputs,
        check_report_target,
        write_mc_report,
    )
    from launchctl.verify.montecarlo import STORE_KIND, frequency_mc, tornado

    if a.frequency_runs < 0:
        raise ConfigError(f"--frequency-runs must be >= 0, got {a.frequency_runs}")
    check_report_target(a.out, force=a.force, frequency=a.frequency_runs > 0, tornado=a.tornado)
    freq = torn = None
    if a.frequency_runs > 0 or a.tornado:
        with CampaignStore.open(a.store_file) as st:
            cfg, seed = st.config, st.campaign_seed
        if cfg.get("kind") != STORE_KIND:
            raise ConfigError(f"{a.store_file!r} is not a launchctl.montecarlo campaign store")
        veh, sched, prog, _ = campaign_inputs(cfg)
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if a.frequency_runs > 0:
                fseed = a.frequency_seed if a.frequency_seed is not None else seed
                freq = frequency_mc(cfg["law"], a.frequency_runs, fseed, vehicle=veh, schedule=sched, program=prog)
            if a.tornado:
                torn = tornado(cfg["law"], vehicle=veh, schedule=sched, program=prog)
    paths = write_mc_report(a.store_file, a.out, force=a.force, frequency=freq, tornado=torn)
    doc = json.loads(open(paths["json"], encoding="utf-8").read())
    from launchctl.outputs.montecarlo_report import failure_lines

    fails = doc["failures"]
    bad = failure_lines(fails) if fails["n_failed"] else []
    fr = doc["frequency"]
    if fr:
        for k, w in fr["worst"].items():
            if not w["pass"]:
                from launchctl.verify.verification import RequirementRow, format_row

                bad.append(format_row(RequirementRow(
                    k, w["value"], float(w["requirement"]), "" if w["unit"] == "-" else w["unit"], False, ">=",
                    f"in dispersed linear model {w['run']} (t = {float(w['t_s']):.1f} s, loop {w['loop']}; worst of "
                    f"{fr['n']})"), "default margin requirements"))
        n_bad = sum(not r["all_pass"] for r in fr["runs"])
        if n_bad and not any(not w["pass"] for w in fr["worst"].values()):
            bad.append(f"FAIL frequency-domain checks: {n_bad} of {fr['n']} dispersed linear models fail the "
                       "closed-loop stability or the Nyquist consistency check (default margin requirements)")
    # the verdict: every run meets every requirement, and every dispersed linear model (if any) its margins
    ok = not bad
    if a.json:
        print(json.dumps({"paths": paths, "verdict": doc["verdict"], "requirements": doc["requirements"],
                          "frequency_worst": (doc["frequency"] or {}).get("worst"), "requirement_set": fails["set"],
                          "failed_requirements": bad}, allow_nan=False))
        return _exit(ok)
    print(doc["verdict"])
    print(_requirements_line(fails))
    for r in doc["requirements"].values():
        print(f"  {r['sentence']}; {r['standing_text']}")
    if doc["frequency"]:
        for k, w in doc["frequency"]["worst"].items():
            from launchctl.tables import sig, with_unit

            unit = "" if w.get("unit") in (None, "-") else w["unit"]
            print(f"  worst {k} over {doc['frequency']['n']} dispersed linear models: {with_unit(w['value'], unit)} "
                  f"(model {w['run']}, t = {sig(w['t_s'])} s, loop {w['loop']}): {'pass' if w['pass'] else 'FAIL'}")
    _print_lines(bad or failure_lines(fails))
    print(f"report: {paths['html']}")
    return _exit(ok)


def _emit(obj: dict[str, Any], as_json: bool) -> None:
    if as_json:
        print(json.dumps(obj, sort_keys=False, allow_nan=False, default=str))
        return
    from launchctl.tables import key_value_text

    # the text view: numbers to 3 significant figures, with the unit the key's suffix names
    # (max_alpha_deg  1.08 deg; launchctl.tables.key_value_text); --json keeps every figure
    w = max(len(k) for k in obj)
    for k, v in obj.items():
        print(f"{k:<{w}}  {key_value_text(k, v)}")


#: Help of the global options (docs/cli.md; accepted before or after the command).
DEBUG_HELP = ("on a failure, also print the Python traceback (an internal error's line asks for it); the exit "
              "status is the same")
ALLOW_OUTSIDE_HELP = ("let a path named inside a vehicle file (aero.table) leave that file's folder (by default "
                      "it must resolve inside it, symbolic links followed)")


#: Help of ``--study`` (every command; launchctl.apps.workspace has the table of the files).
STUDY_HELP = ("study folder as a workspace: read its vehicle.toml, requirements.toml, pitch_program.json, "
              "linear_path.npz and gains_<law>.json for the inputs not given explicitly, and write this "
              "command's product there (docs/cli.md, \"Study folders\")")
#: Help of ``--allow-vehicle-mismatch``.
MISMATCH_HELP = ("use input files made for another vehicle configuration (an off-design check, on purpose); "
                 "without it such a file is refused")
#: The commands that read files recording the vehicle they were made for.
_CHECKED_COMMANDS = ("simulate", "target", "linearize", "design", "bending-filter", "margins", "verify", "run")


def _add_study_options(parser: argparse.ArgumentParser, name: str = "") -> None:
    """``--study DIR`` on every command (``lvctl study`` has it as its ``--out``), and
    ``--allow-vehicle-mismatch`` on those that check their input files."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    for action in subs:
        for n, p in action.choices.items():
            _add_study_options(p, n)
    if subs or not name or "--study" in parser._option_string_actions:
        return
    parser.add_argument("--study", metavar="DIR", default=None, help=STUDY_HELP)
    if name in _CHECKED_COMMANDS:
        parser.add_argument("--allow-vehicle-mismatch", action="store_true", help=MISMATCH_HELP)


def _study_fill(a: argparse.Namespace, dest: str, rel: str, *, read: bool = False, make: str = "") -> None:
    """``a.<dest> = DIR/rel`` when the option was not given. ``read``: an input, taken only when
    the folder holds it; ``make``: an input the command needs, refused when missing, naming the
    command that writes it."""
    if getattr(a, dest, None) is not None:
        return
    from launchctl.errors import ConfigError

    p = a.study_dir / rel
    if (read or make) and not p.exists():
        if make:
            raise ConfigError(f"--study {a.study} has no {rel}: make it with `{make}`")
        return
    setattr(a, dest, str(p))
    a.sources.from_study[dest] = rel


def _apply_study(a: argparse.Namespace) -> None:
    """Fill the inputs and outputs of a command from ``--study DIR`` (launchctl.apps.workspace)."""
    from launchctl.apps import workspace as ws

    a.sources = ws.Sources()
    cmd = a.mc_command if a.command == "montecarlo" else a.command
    if a.command == "study" or not getattr(a, "study", None):
        _require_outputs(a, cmd)
        return
    d = ws.study_folder(a.study, create=cmd in ("target", "linearize", "design"))
    a.study_dir = d
    a.sources.study = d
    s = f"--study {a.study}"
    if hasattr(a, "vehicle"):
        _study_fill(a, "vehicle", ws.VEHICLE_FILE, read=True)
    if hasattr(a, "requirements"):
        _study_fill(a, "requirements", ws.REQUIREMENTS_FILE, read=True)
    law: str = getattr(a, "controller", None) or "pid"  # the law of the files read and written
    target = f"lvctl target {s}"
    design = f"lvctl design {s}"
    if cmd == "simulate":
        if a.scenario == "gravity-turn":
            _study_fill(a, "program", ws.PROGRAM_FILE, make=target)
        ctrl = a.controller or ("pid" if a.scenario == "gravity-turn" else "none")
        if ctrl != "none":
            _study_fill(a, "gains", ws.gains_file(ctrl), read=True)
    elif cmd == "target":
        _study_fill(a, "gains", ws.gains_file(a.controller), read=True)
        _study_fill(a, "out", ws.PROGRAM_FILE)
    elif cmd == "linearize":
        _study_fill(a, "program", ws.PROGRAM_FILE, make=target)
        _study_fill(a, "out", ws.PATH_FILE)
    elif cmd == "design":
        _study_fill(a, "program", ws.PROGRAM_FILE, make=target)
        _study_fill(a, "path", ws.PATH_FILE, read=True)
        if a.out is None:
            a.study_publish = a.controller == "both"  # the products also go to the folder's top
        _study_fill(a, "out", ws.DESIGN_DIR if a.controller == "both" else ws.gains_file(a.controller))
    elif cmd in ("bending-filter", "margins"):
        _study_fill(a, "gains", ws.gains_file(law), make=design)
        _study_fill(a, "program", ws.PROGRAM_FILE, make=target)
        _study_fill(a, "path", ws.PATH_FILE, read=True)
        if cmd == "margins":
            _study_fill(a, "report", ws.MARGINS_DIR)
        else:
            _study_fill(a, "out", ws.bending_filter_file(law))
    elif cmd == "verify":
        laws = ("pid", "uir") if a.controller == "both" else (a.controller,)
        for lw in laws:
            _study_fill(a, f"gains_{lw}", ws.gains_file(lw), make=design)
        _study_fill(a, "program", ws.PROGRAM_FILE, make=target)
        (d / ws.VERIFICATION_DIR).mkdir(exist_ok=True)
        _study_fill(a, "rrd", ws.VERIFICATION_DIR)
        _study_fill(a, "out", f"{ws.VERIFICATION_DIR}/verification.json")
    elif cmd == "run":
        _study_fill(a, "gains", ws.gains_file(a.controller), make=design)
        _study_fill(a, "program", ws.PROGRAM_FILE, make=target)
        (d / ws.MONTECARLO_DIR).mkdir(exist_ok=True)
        _study_fill(a, "store", ws.store_file(a.controller))
    elif cmd in ("report", "replay"):
        _study_fill(a, "store_file", ws.store_file(law),
                    make=f"lvctl montecarlo run {s} --controller {law} --runs N")
        if cmd == "report":
            _study_fill(a, "out", ws.mc_report_dir(law))
    _require_outputs(a, cmd)


def _require_outputs(a: argparse.Namespace, cmd: str | None) -> None:
    """The outputs (and inputs) a command needs, given explicitly or by ``--study``."""
    from launchctl.errors import ConfigError

    need = {"target": ("out",), "design": ("out",), "bending-filter": ("gains", "out"), "margins": ("gains",),
            "run": ("store",), "report": ("store_file", "out"), "replay": ("store_file",)}.get(cmd or "", ())
    for dest in need:
        if getattr(a, dest, None) is None:
            flag = "the campaign store FILE" if dest == "store_file" else "--" + dest.replace("_", "-")
            raise ConfigError(f"lvctl {'montecarlo ' if a.command == 'montecarlo' else ''}{cmd} needs {flag} "
                              "(or --study DIR)")
    law = getattr(a, "controller", None)
    gains = getattr(a, "gains", None)
    if cmd in ("bending-filter", "margins") and law is not None and gains is not None \
            and "gains" not in a.sources.from_study:
        from launchctl.flight.control import load_gains

        if load_gains(gains).law != law:
            raise ConfigError(f"--controller {law} does not match --gains {gains} (a {load_gains(gains).law} "
                              "schedule): give one of them")


def _check_made_for(a: argparse.Namespace, veh: Any, *, program: Any = None, gains: Any = None,
                    path: Any = None) -> None:
    """Refuse (or with ``--allow-vehicle-mismatch`` warn about) an input made for another
    vehicle configuration: the program, the gain schedules ``{law: schedule}`` and the
    linear path of a command, each named as the user gave it (launchctl.apps.workspace)."""
    from launchctl.apps.workspace import check_inputs

    src = getattr(a, "sources", None)
    # the command that makes the file again: into the study (replacing it), or a new file
    s = f" --study {a.study}" if getattr(a, "study", None) else ""
    v = f" --vehicle {a.vehicle}" if a.vehicle and not (src and "vehicle" in src.from_study) else ""
    if s:
        v += " --force"
    vs = "".join(f" --set {x}" for x in (getattr(a, "vehicle_set", None) or ()))

    def label(dest: str, flag: str, default: str) -> str:
        value = getattr(a, dest, None)
        return src.label(dest, flag, value, default) if src is not None else (f"{flag} {value}" if value else default)

    checks: dict[str, tuple[dict[str, object], str, str]] = {}
    if program is not None:
        what = label("program", "--program", "the built-in pitch program")
        regen = f"run `lvctl target{s}{v}{vs}" + ("" if s else " --out program.json") + "`" + \
            ("" if s else " and pass --program program.json")
        checks[what] = ({"config_hash": program.config_hash, "design_hash": program.design_hash}, "targeted on", regen)
    for law, sched in (gains or {}).items():
        if sched is None:
            continue
        dest = "gains" if hasattr(a, "gains") else f"gains_{law}"
        what = label(dest, "--" + dest.replace("_", "-"), f"the shipped {law.upper()} gains")
        regen = f"run `lvctl design{s}{v}{vs}" + ("" if s else " --out DIR") + "`"
        checks[what] = (sched.meta, "designed for", regen)
    if path is not None:
        what = label("path", "--path", "the linear path")
        regen = f"run `lvctl linearize{s}{v}{vs}" + ("" if s else " --out path.npz") + "`"
        checks[what] = (path.meta, "linearized for", regen)
    for w in check_inputs(checks, veh.hashes(), bool(getattr(a, "allow_vehicle_mismatch", False))):
        sys.stderr.write(f"lvctl: {w}\n")


def _add_global_options(parser: argparse.ArgumentParser, top: bool = True) -> None:
    """``--debug`` and ``--allow-outside-paths``: documented on ``lvctl`` itself, accepted
    after any (sub)command too (``lvctl simulate ... --debug``; hidden there)."""
    for action in list(parser._actions):
        if isinstance(action, argparse._SubParsersAction):
            for p in action.choices.values():
                _add_global_options(p, top=False)
    if "--debug" in parser._option_string_actions:
        return
    kw: dict[str, Any] = {} if top else {"default": argparse.SUPPRESS}
    parser.add_argument("--debug", action="store_true", help=DEBUG_HELP if top else argparse.SUPPRESS, **kw)
    parser.add_argument("--allow-outside-paths", action="store_true",
                        help=ALLOW_OUTSIDE_HELP if top else argparse.SUPPRESS, **kw)


#: The options of a command that name files, in the order a failure line lists them.
_FILE_OPTIONS = ("store_file", "store", "vehicle", "gains", "gains_pid", "gains_uir", "program", "path",
                 "requirements", "out", "mat", "report", "rrd")


def _command_name(a: argparse.Namespace) -> str:
    sub = getattr(a, "mc_command", None) if a.command == "montecarlo" else None
    return f"lvctl {a.command}" + (f" {sub}" if sub else "")


def _files_of(a: argparse.Namespace) -> str:
    """``--store s.db, --vehicle v.toml``: the files of a command, for a failure whose
    exception names none (a full disk while writing, a corrupt input)."""
    out = []
    for k in _FILE_OPTIONS:
        v = getattr(a, k, None)
        if isinstance(v, str) and v:
            out.append(f"{'store' if k == 'store_file' else '--' + k.replace('_', '-')} {v}")
    return ", ".join(out) if out else "no file options"


def _through(exc: BaseException, package: str) -> bool:
    """True when the exception was raised inside ``package`` (one of its traceback frames)."""
    tb = exc.__traceback__
    while tb is not None:
        if f"/{package}/" in tb.tb_frame.f_code.co_filename.replace("\\", "/"):
            return True
        tb = tb.tb_next
    return type(exc).__module__.split(".")[0] == package


def _one_line(text: str, limit: int = 2000) -> str:
    t = str(text).replace("\r", "\\r").replace("\n", "\\n")
    return t if len(t) <= limit else t[:limit - 3] + "..."


def failure_line(exc: BaseException, a: argparse.Namespace) -> str:
    """The one stderr line of a failed command (without ``lvctl: ``): what failed, naming
    the file or the option, and why. Every exception maps to one (exit status 2).

    Parameters
    ----------
    exc : BaseException
        The exception that ended the command.
    a : argparse.Namespace
        The parsed command line (names the command, its input files, the store or
        scheduler).

    Returns
    -------
    str
        The message: a launchctl error's own text, or a line for broken pipes, memory,
        the Dask scheduler, SQLite, OS, JSON/UTF-8 and zip errors, else an internal-error
        line pointing to ``--debug``.
    """
    import errno as _errno
    import json as _json
    import sqlite3
    import zipfile
    import zlib

    cmd, files = _command_name(a), _files_of(a)
    name = type(exc).__name__
    if isinstance(exc, LaunchctlError):
        return str(exc)
    if isinstance(exc, BrokenPipeError):
        return "the output was closed before it was complete (broken pipe)"
    if isinstance(exc, MemoryError):
        return (f"out of memory (MemoryError) in {cmd}: an input or option asks for more memory than this "
                f"machine has ({files})")
    scheduler = getattr(a, "scheduler", None)
    if scheduler and _through(exc, "distributed") and not getattr(exc, "filename", None):
        store = getattr(a, "store", None)
        kept = f"; the runs finished before are kept in {store}" if store and Path(store).exists() else ""
        return f"Dask scheduler {scheduler!r} (--scheduler): {name}: {exc}{kept}"
    if isinstance(exc, sqlite3.Error):
        store = getattr(a, "store", None) or getattr(a, "store_file", None)
        where = f"campaign store {store!r}" if store else f"a database of {cmd}"
        return f"{where}: {exc} (sqlite3.{name})"
    if isinstance(exc, OSError):
        what = exc.strerror or str(exc) or name
        code = _errno.errorcode.get(exc.errno) if isinstance(exc.errno, int) else None
        tag = name + (f" {code}" if code else "")
        if exc.filename is not None:
            f = str(exc.filename) + (f" -> {exc.filename2}" if getattr(exc, "filename2", None) else "")
            return f"{f!r}: {what} ({tag})"
        return f"{what} ({tag}) in {cmd} ({files})"
    if isinstance(exc, _json.JSONDecodeError | UnicodeDecodeError):
        return f"an input of {cmd} is not valid JSON or UTF-8 text ({name}: {exc}) ({files})"
    if isinstance(exc, zipfile.BadZipFile | zlib.error | EOFError):
        return f"an input of {cmd} is a corrupt or truncated .npz/zip file ({name}: {exc}) ({files})"
    return (f"internal error ({name}: {exc}) in {cmd}; the run could not be done; run it again with --debug for "
            "the traceback (and report it)")


def interrupt_line(a: argparse.Namespace, argv: Sequence[str]) -> str:
    """The one stderr line of Ctrl-C (without ``lvctl: ``): what was kept and how to go on.

    Every output is written atomically and a campaign commits each finished run, so what
    was finished is kept and nothing is half-written.

    Parameters
    ----------
    a : argparse.Namespace
        The parsed command line.
    argv : sequence of str
        The command's arguments (for the resume hint of ``montecarlo run``).

    Returns
    -------
    str
        The message; for ``montecarlo run``, the runs the store keeps and the command that
        resumes the campaign.
    """
    import shlex

    if a.command == "montecarlo" and getattr(a, "mc_command", None) == "run":
        store = Path(a.store)
        if not store.exists():
            return "interrupted (Ctrl-C) before the campaign store was created; nothing was written"
        n = "the"
        try:
            import sqlite3

            con = sqlite3.connect(f"file:{store.resolve()}?mode=ro", uri=True, timeout=1.0)
            try:
                n = f"{int(con.execute('SELECT COUNT(*) FROM runs').fetchone()[0])} of the {a.runs}"
            finally:
                con.close()
        except Exception:  # noqa: BLE001 - only the count of the hint
            pass
        args = [x for x in argv if x != "--force"]
        if "--resume" not in args:
            args.append("--resume")
        return (f"interrupted (Ctrl-C); the store {str(store)!r} keeps {n} runs finished so far (each run is "
                f"committed whole); resume with: lvctl {shlex.join(args)}")
    if a.command == "montecarlo":
        return "interrupted (Ctrl-C); no file was changed (outputs are replaced whole, never half-written)"
    return ("interrupted (Ctrl-C); the files already written are complete and none is half-written; run the "
            "command again to finish")


def main(argv: Sequence[str] | None = None) -> int:
    """Run one ``lvctl`` command: the entry point of the command line.

    Parses the arguments, applies ``--study DIR``, checks the vehicle, runs the
    sub-command's handler. Any exception becomes one ``lvctl: ...`` line on stderr
    (:func:`failure_line`, with the traceback under ``--debug``); Ctrl-C becomes the line
    of :func:`interrupt_line`.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments without the program name (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: the handler's (0 success, 1 a requirement failed), 2 for a bad input
        or any error (and no command given), 130 after Ctrl-C.
    """
    import os
    import sys as _sys

    from launchctl import interrupt, provenance
    from launchctl.vehicle.config import ALLOW_OUTSIDE_PATHS_ENV

    ap = build_parser()
    args = list(argv if argv is not None else _sys.argv[1:])
    a = ap.parse_args(args)
    provenance.COMMAND[:] = args
    if a.command is None:
        ap.print_help()
        return EXIT_BAD_INPUT
    env_before = os.environ.get(ALLOW_OUTSIDE_PATHS_ENV)
    if getattr(a, "allow_outside_paths", False):
        os.environ[ALLOW_OUTSIDE_PATHS_ENV] = "1"  # inherited by the campaign's worker processes
    with interrupt.watching() as ctrl_c:
        try:
            _apply_study(a)  # --study DIR: the folder's files for the options not given
            if _vehicle_sets(a):
                _load_vehicle(a)  # a bad --set (or vehicle) is refused before anything is computed or written
            handler = {"simulate": _cmd_simulate, "target": _cmd_target,
                       "linearize": _cmd_linearize, "design": _cmd_design, "margins": _cmd_margins,
                       "bending-filter": _cmd_bending_filter,
                       "verify": _cmd_verify, "study": _cmd_study, "montecarlo": _cmd_montecarlo}[a.command]
            rc = handler(a)
            if ctrl_c.is_set():  # a Ctrl-C whose exception compiled code dropped (launchctl.interrupt)
                raise KeyboardInterrupt
            return rc
        except KeyboardInterrupt:
            sys.stderr.write(f"lvctl: {_one_line(interrupt_line(a, args), 2000)}\n")
            return EXIT_INTERRUPTED
        except Exception as exc:  # the one error boundary: exit 2, one line (not 1: "a requirement failed")
            if ctrl_c.is_set():  # the failure followed a Ctrl-C that compiled code dropped
                sys.stderr.write(f"lvctl: {_one_line(interrupt_line(a, args), 2000)}\n")
                return EXIT_INTERRUPTED
            if isinstance(exc, BrokenPipeError):  # stdout closed by its reader (`lvctl ... | head`)
                try:
                    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit
                except (OSError, ValueError):
                    pass
            if getattr(a, "debug", False):
                import traceback

                traceback.print_exception(exc, file=sys.stderr)
            try:
                line = failure_line(exc, a)
            except Exception as exc2:  # noqa: BLE001 - never a traceback from the boundary itself
                line = f"internal error ({type(exc).__name__}; {type(exc2).__name__} describing it)"
            sys.stderr.write(f"lvctl: {_one_line(line)}\n")
            return EXIT_BAD_INPUT
        finally:
            provenance.COMMAND.clear()  # only the files this command writes record it
            if env_before is None:
                os.environ.pop(ALLOW_OUTSIDE_PATHS_ENV, None)
            else:
                os.environ[ALLOW_OUTSIDE_PATHS_ENV] = env_before


if __name__ == "__main__":
    raise SystemExit(main())

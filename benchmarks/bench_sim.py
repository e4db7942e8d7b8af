"""Speed benchmarks of the simulator (a benchmark, not a test: no pass/fail, only figures).

Every ``bench_*`` function returns a flat-ish ``dict`` of measured figures. Timings are
the best of N runs after a warm-up run (the warm-up also loads or compiles the numba
cache), measured with :func:`time.perf_counter`, with the garbage collector disabled
during each timed run. The process is pinned to one CPU while a benchmark runs
(:func:`one_core`), and the numba/BLAS thread pools are limited to one thread.

Benchmarks
----------
bench_open_loop
    The 240 s vertical flight to burnout, undisturbed and with every disturbance on.
bench_vs_nlsys
    The same equations through python-control (``ct.input_output_response`` on
    :func:`launchctl.linear.pcontrol.plant_nlsys`) vs :func:`launchctl.flight.sim.simulate`.
bench_vs_jsbsim
    JSBSim's J246 launcher (``benchmarks/peer_jsbsim.py``) vs our 240 s flight.
bench_cli
    Wall time of a whole ``lvctl simulate --json`` process, warm and cold cache.
"""

from __future__ import annotations

import os

# One thread for every pool (must be set before numpy/numba start their pools).
for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import contextlib  # noqa: E402
import gc  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Iterator  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from launchctl.flight.sim import initial_state, simulate  # noqa: E402
from launchctl.vehicle.config import load_vehicle  # noqa: E402

FLIGHT_S = 240.0  # the comparison horizon (burnout is at 240.0015 s)

TARGETS = {
    "nlsys_speedup_min": 5.0,
    "nlsys_rel_diff_max": 1e-4,
    "jsbsim_ratio_min": 2.0,
    "cli_warm_s_max": 3.0,
}


# ----------------------------------------------------------------------- helpers
@contextlib.contextmanager
def one_core() -> Iterator[int | None]:
    """Pin this process (and the children it starts) to one CPU; restore afterwards."""
    if not hasattr(os, "sched_getaffinity"):  # pragma: no cover - non-Linux
        yield None
        return
    before = os.sched_getaffinity(0)
    cpu = max(before)  # highest-numbered allowed CPU (cpu 0 tends to take interrupts)
    os.sched_setaffinity(0, {cpu})
    try:
        yield cpu
    finally:
        os.sched_setaffinity(0, before)


def best_of(fn: Callable[[], Any], repeats: int, warmup: int = 1) -> tuple[float, list[float], Any]:
    """Run ``fn`` ``warmup`` times untimed, then ``repeats`` timed; (best, all, last result)."""
    out = None
    for _ in range(warmup):
        out = fn()
    walls: list[float] = []
    gc_was = gc.isenabled()
    for _ in range(repeats):
        gc.collect()
        gc.disable()
        try:
            t0 = time.perf_counter()
            out = fn()
            walls.append(time.perf_counter() - t0)
        finally:
            if gc_was:
                gc.enable()
    return min(walls), walls, out


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    """``|a - b| / |b|`` (2-norms)."""
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b))


# ----------------------------------------------------------------------- a. open loop
def bench_open_loop(repeats: int = 7) -> dict[str, Any]:
    """The vertical flight to burnout, undisturbed and with every disturbance on.

    The uncontrolled vehicle with disturbances diverges and hits the ground long before
    burnout, so that case is reported per simulated second.
    """
    veh = load_vehicle()
    out: dict[str, Any] = {"benchmark": "open_loop", "repeats": repeats,
                           "step_s": veh.simulation.step_s}
    with one_core() as cpu:
        out["cpu"] = cpu
        for key, dist in (("undisturbed", "none"), ("disturbed", "all")):
            best, walls, r = best_of(
                lambda d=dist: simulate(veh, disturbances=d, seed=0, until="burnout"), repeats)
            sim_s = r.t_final_s
            out[key] = {
                "disturbances": dist,
                "until": "burnout",
                "status": r.status,
                "message": r.message,
                "sim_seconds": sim_s,
                "wall_s": best,
                "wall_s_all": walls,
                "wall_s_per_sim_second": best / sim_s,
                "sim_seconds_per_wall_second": sim_s / best,
                "rk4_steps": int(math.ceil(sim_s / veh.simulation.step_s - 1e-9)),
                "final_altitude_m": float(r.x[-1, 2]),
                "final_vz_mps": float(r.x[-1, 5]),
            }
    # the uncontrolled disturbed vehicle cannot fly 240 s; the same equations flown 240 s
    # with every disturbance on, under the compiled PID at 100 Hz, are in bench_flight.
    out["disturbed_240s_equivalent_wall_s"] = out["disturbed"]["wall_s_per_sim_second"] * 240.0
    return out


# ----------------------------------------------------------------------- b. vs python-control
def bench_vs_nlsys(repeats: int = 3) -> dict[str, Any]:
    """``ct.input_output_response`` on :func:`plant_nlsys` vs :func:`simulate`, 0..240 s.

    python-control 0.10.2 passes ``method='RK45'`` to ``scipy.integrate.solve_ivp``
    unless told otherwise and leaves the tolerances at scipy's defaults (rtol 1e-3,
    atol 1e-6); ``t_eval`` defaults to ``timepts``. We pass ``rtol=1e-6`` and evaluate
    at 100 Hz (24001 points, where the output function is also called).
    """
    import control as ct

    from launchctl.linear.pcontrol import plant_nlsys

    veh = load_vehicle()
    plant = plant_nlsys(veh, disturbances=False)
    x0 = initial_state()
    t_eval = np.linspace(0.0, FLIGHT_S, int(round(FLIGHT_S * 100)) + 1)
    ivp_kwargs = {"rtol": 1e-6}

    def run_ct():
        return ct.input_output_response(plant, t_eval, 0.0, x0, solve_ivp_kwargs=ivp_kwargs)

    def run_ours():
        return simulate(veh, disturbances="none", until=FLIGHT_S)

    with one_core() as cpu:
        ct_best, ct_walls, resp = best_of(run_ct, repeats)
        our_best, our_walls, r = best_of(run_ours, max(repeats, 7))
    if not resp.success:
        raise RuntimeError(f"input_output_response failed: {resp.message}")

    # number of right-hand-side calls (a separate, untimed run with a counting wrapper)
    calls = [0]

    def counting(t, x, u, params):
        calls[0] += 1
        return plant.updfcn(t, x, u, params)

    counter = ct.nlsys(counting, plant.outfcn, states=plant.state_labels,
                       inputs=plant.input_labels, outputs=plant.output_labels)
    ct.input_output_response(counter, t_eval, 0.0, x0, solve_ivp_kwargs=ivp_kwargs)

    # where python-control's time goes: the same solve with only 2 evaluation points
    # (the output function and the dense-output interpolation then run twice, not 24001x)
    with one_core():
        solve_only, _, _ = best_of(
            lambda: ct.input_output_response(plant, t_eval, 0.0, x0, evaluation_times=t_eval[[0, -1]],
                                             solve_ivp_kwargs=ivp_kwargs), repeats)
    # an accurate reference (untimed), to say which of the two is the closer
    ref = ct.input_output_response(plant, t_eval[[0, -1]], 0.0, x0,
                                   solve_ivp_kwargs={"rtol": 1e-11, "atol": 1e-9}).states[:, -1]

    x_ct = resp.states[:, -1]
    x_our = r.x[-1]
    if abs(resp.time[-1] - FLIGHT_S) > 1e-12 or abs(r.t[-1] - FLIGHT_S) > 1e-9:
        raise RuntimeError(f"not compared at {FLIGHT_S} s: {resp.time[-1]}, {r.t[-1]}")
    speedup = ct_best / our_best
    rel_pos = _rel(x_ct[0:3], x_our[0:3])
    rel_vel = _rel(x_ct[3:6], x_our[3:6])
    return {
        "benchmark": "vs_nlsys",
        "cpu": cpu,
        "repeats": repeats,
        "python_control": {
            "call": "ct.input_output_response(plant_nlsys(), t_eval, 0, x0, "
                    "solve_ivp_kwargs={'rtol': 1e-6})",
            "method": "RK45 (python-control default)",
            "rtol": 1e-6,
            "atol": "1e-6 (scipy default)",
            "t_eval_points": int(t_eval.size),
            "rhs_calls": calls[0],
            "wall_s": ct_best,
            "wall_s_all": ct_walls,
            "wall_s_with_2_eval_points": solve_only,
            "rel_diff_position_vs_reference": _rel(x_ct[0:3], ref[0:3]),
            "rel_diff_velocity_vs_reference": _rel(x_ct[3:6], ref[3:6]),
        },
        "launchctl": {
            "call": "simulate(until=240.0, disturbances='none')",
            "method": f"fixed-step RK4, h = {veh.simulation.step_s} s, compiled loop",
            "wall_s": our_best,
            "wall_s_all": our_walls,
            "rel_diff_position_vs_reference": _rel(x_our[0:3], ref[0:3]),
            "rel_diff_velocity_vs_reference": _rel(x_our[3:6], ref[3:6]),
        },
        "reference": "ct.input_output_response, RK45, rtol 1e-11, atol 1e-9",
        "speedup": speedup,
        "speedup_target_min": TARGETS["nlsys_speedup_min"],
        "speedup_meets_target": speedup >= TARGETS["nlsys_speedup_min"],
        "t_compare_s": FLIGHT_S,
        "final_altitude_m": {"nlsys": float(x_ct[2]), "launchctl": float(x_our[2])},
        "final_vz_mps": {"nlsys": float(x_ct[5]), "launchctl": float(x_our[5])},
        "rel_diff_position": rel_pos,
        "rel_diff_velocity": rel_vel,
        "rel_diff_target_max": TARGETS["nlsys_rel_diff_max"],
        "rel_diff_meets_target": max(rel_pos, rel_vel) <= TARGETS["nlsys_rel_diff_max"],
    }


# ----------------------------------------------------------------------- c. vs JSBSim
def bench_vs_jsbsim(repeats: int = 3) -> dict[str, Any]:
    """JSBSim's J246 ascent (240 s at 120 Hz) vs our 240 s flight (100 Hz RK4)."""
    bench_dir = str(Path(__file__).resolve().parent)
    if bench_dir not in sys.path:
        sys.path.insert(0, bench_dir)
    from peer_jsbsim import run_jsbsim_j246

    veh = load_vehicle()
    with one_core() as cpu:
        peer = run_jsbsim_j246(duration_s=FLIGHT_S, rate_hz=120.0, repeats=repeats)
        our_best, our_walls, r = best_of(
            lambda: simulate(veh, disturbances="none", until=FLIGHT_S), max(repeats, 7))
    ours_rate = r.t_final_s / our_best
    peer_rate = peer["sim_seconds_per_wall_second"]
    ratio = ours_rate / peer_rate
    return {
        "benchmark": "vs_jsbsim",
        "cpu": cpu,
        "launchctl": {
            "sim_seconds": r.t_final_s,
            "step_s": veh.simulation.step_s,
            "wall_s": our_best,
            "wall_s_all": our_walls,
            "us_per_step": our_best / (r.t_final_s / veh.simulation.step_s) * 1e6,
            "sim_seconds_per_wall_second": ours_rate,
        },
        "jsbsim": {k: peer[k] for k in ("peer", "aircraft", "script", "rate_hz", "steps",
                                        "sim_seconds", "wall_s", "wall_s_all", "us_per_step",
                                        "sim_seconds_per_wall_second", "final_altitude_m",
                                        "final_speed_mps", "hold_down_released",
                                        "srb_jettisoned", "runs_identical")},
        "ratio": ratio,
        "ratio_target_min": TARGETS["jsbsim_ratio_min"],
        "ratio_meets_target": ratio >= TARGETS["jsbsim_ratio_min"],
    }


# ----------------------------------------------------------------------- d. CLI process
def _cli_command() -> list[str]:
    lvctl = Path(sys.executable).with_name("lvctl")
    if lvctl.exists():
        return [str(lvctl)]
    return [sys.executable, "-m", "launchctl"]


def _run_cli(cmd: list[str], env: dict[str, str]) -> tuple[float, dict[str, Any]]:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, cwd=str(REPO), capture_output=True, text=True,
                          timeout=300)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {proc.returncode}: {proc.stderr.strip()}")
    return wall, json.loads(proc.stdout)


def bench_cli(repeats: int = 3) -> dict[str, Any]:
    """Wall time of a whole ``lvctl simulate --json`` process (start-up included).

    Warm: the project's numba cache is present (one untimed run first makes sure of it),
    best of ``repeats``. Cold: one run with ``NUMBA_CACHE_DIR`` pointing at a fresh,
    empty temporary directory, so numba compiles everything (the project's own cache is
    not touched).
    """
    cmd = [*_cli_command(), "simulate", "--json"]
    env = dict(os.environ)
    env.pop("NUMBA_CACHE_DIR", None)
    with one_core() as cpu:
        _run_cli(cmd, env)  # warm-up: fills the project's cache if needed
        walls = []
        metrics: dict[str, Any] = {}
        for _ in range(repeats):
            w, metrics = _run_cli(cmd, env)
            walls.append(w)
        cold_dir = tempfile.mkdtemp(prefix="lvctl-numba-cold-")
        try:
            cold_env = dict(env, NUMBA_CACHE_DIR=cold_dir)
            cold, cold_metrics = _run_cli(cmd, cold_env)
            n_cache_files = sum(1 for _ in Path(cold_dir).rglob("*.nbi"))
        finally:
            shutil.rmtree(cold_dir, ignore_errors=True)
    # the import cost alone (python + launchctl modules, no simulation)
    with one_core():
        imp = [_run_cli([sys.executable, "-c", "import json, launchctl.flight.sim, launchctl.flight.metrics;"
                         "print('{}')"], env)[0] for _ in range(repeats)]
    warm = min(walls)
    return {
        "benchmark": "cli",
        "cpu": cpu,
        "command": " ".join(cmd),
        "warm_wall_s": warm,
        "warm_wall_s_all": walls,
        "warm_target_max_s": TARGETS["cli_warm_s_max"],
        "warm_meets_target": warm <= TARGETS["cli_warm_s_max"],
        "cold_wall_s": cold,
        "cold_numba_index_files_written": n_cache_files,
        "import_only_wall_s": min(imp),
        "status": metrics.get("status"),
        "t_final_s": metrics.get("t_final_s"),
        "cold_and_warm_agree": cold_metrics == metrics,
    }


BENCHMARKS: list[Callable[[], dict[str, Any]]] = [
    bench_open_loop, bench_vs_nlsys, bench_vs_jsbsim, bench_cli,
]

"""A writer that loops forever over one output file, for the SIGKILL tests.

Run as ``python kill_writer.py MODE TARGET [stall]``; it prints ``started`` (flushed)
once its inputs are built and then rewrites ``TARGET`` in a loop, alternating two
versions, until it is killed. With ``stall``, ``os.replace`` is wrapped to print
``stalled`` and sleep: the process is then killed with its temporary file complete but
not yet renamed (a deterministic mid-write kill). ``tests/test_atomic_writes.py``
imports this file (by path) for the version builders, so the writer and the checks
share one definition of every version.

Modes: ``bytes`` (:func:`launchctl.io.atomic_write_bytes`, 48 MB payloads), ``gains``
(:func:`launchctl.flight.control.save_gains`), ``program`` (:meth:`GravityTurn.save`),
``linpath`` (:meth:`LinearPath.save`), ``rrd`` (:func:`launchctl.outputs.rerun_log.write_rrd`),
``store`` (:meth:`CampaignStore.write_run`, resuming from the first missing run).
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

BYTES_SIZE = 48 * 1024 * 1024
N_GAIN_TIMES = 6000
N_PATH_POINTS = 30000
N_SLICES = 400
STORE_RUNS = 1_000_000
STORE_HISTORY = 4000
STORE_NAMES = ("a", "b", "c", "d")
STORE_SEED = 7


# ----------------------------------------------------------------------- versions
def payload(version: int, size: int = BYTES_SIZE) -> bytes:
    """A self-describing payload: magic, version, length, then a fill pattern."""
    head = b"LCKILL" + version.to_bytes(2, "little") + size.to_bytes(8, "little")
    return head + bytes([version % 251]) * (size - len(head))


def schedule(version: int) -> Any:
    from launchctl.flight.control import GainSchedule

    t = np.linspace(0.0, 240.0, N_GAIN_TIMES)
    g = np.empty((3, 4, t.size))
    for lp in range(3):
        for k in range(4):
            g[lp, k] = (version + 1) * (1.0 + 0.1 * lp + 0.01 * k) + 1e-4 * np.arange(t.size)
    return GainSchedule(t, g, "pid")


def program(version: int) -> Any:
    from launchctl.flight.guidance import GravityTurn

    tt = tuple(float(v) for v in np.arange(N_PATH_POINTS) * 0.01)
    ang = tuple(float(v) for v in 0.1 * np.sin(np.arange(N_PATH_POINTS) * 1e-3 * (version + 1)))
    return GravityTurn(kick_rad=0.01 * (version + 1), path_gain=1.0,
                       nominal_path_t_s=tt, nominal_path_angle_rad=ang)


def linear_path(version: int) -> Any:
    from launchctl.linear.linearize import LinearPath, LinearSlice

    sl = []
    for i in range(N_SLICES):
        base = version * 1000.0 + i
        sl.append(LinearSlice(np.full((15, 15), base), np.full((15, 9), base + 0.5),
                              np.full((10, 15), base + 0.25), np.zeros((10, 9)),
                              np.full(16, base), np.zeros(9),
                              {"t_s": float(i), "mach": 0.1 * i, "dynamic_pressure_Pa": 100.0 * i,
                               "airspeed_mps": 30.0 * i, "M_alpha_per_s2": 0.01 * i, "thrust_N": 1.0e6,
                               "J_s_kgm2": 1.0e7, "version": version}))
    return LinearPath(sl, meta={"config_hash": f"kill-test-{version}"})


def sim_result() -> Any:
    from launchctl.flight.sim import simulate

    return simulate(until=60.0, disturbances="all", seed=11)


def store_config() -> dict[str, Any]:
    return {"name": "kill-test", "kind": "store-kill", "n": STORE_HISTORY}


def store_record(index: int) -> Any:
    """The record of run ``index``: a deterministic function of the index."""
    from launchctl.campaign.store import RunRecord, run_seed

    t = np.arange(STORE_HISTORY, dtype=float) * 0.01
    hist = {name: (t, np.sin(t * (k + 1)) + index) for k, name in enumerate(STORE_NAMES)}
    result = {"status": "ok" if index % 3 else "fail",
              "metrics": {"index": index, "square": index * index, "x": index / 7.0},
              "passes": {"even": index % 2 == 0}, "histories": hist}
    return RunRecord.from_result(index, run_seed(STORE_SEED, index), result,
                                 finished_utc="2024-01-01T00:00:00.000Z")


# ----------------------------------------------------------------------- loops
def _stall_rename() -> None:
    import os
    import time

    def stalled(*args: Any, **kw: Any) -> None:
        print("stalled", flush=True)
        time.sleep(1e6)

    os.replace = stalled  # type: ignore[assignment]


def main(mode: str, target: str, stall: bool = False) -> None:
    if mode == "bytes":
        from launchctl.io import atomic_write_bytes

        versions = [payload(1), payload(2)]

        def write(k: int) -> None:
            atomic_write_bytes(target, versions[k % 2])
    elif mode == "gains":
        from launchctl.flight.control import save_gains

        versions = [schedule(1), schedule(2)]

        def write(k: int) -> None:
            save_gains(versions[k % 2], target)
    elif mode == "program":
        versions = [program(1), program(2)]

        def write(k: int) -> None:
            versions[k % 2].save(target)
    elif mode == "linpath":
        versions = [linear_path(1), linear_path(2)]

        def write(k: int) -> None:
            versions[k % 2].save(target)
    elif mode == "rrd":
        from launchctl.outputs.rerun_log import write_rrd

        r = sim_result()

        def write(k: int) -> None:
            write_rrd(target, r, extra_meta={"kill_version": 1 + k % 2})
    elif mode == "store":
        from launchctl.campaign.store import CampaignStore

        st = CampaignStore.open(target)
        start = len(st)
        print("started", flush=True)
        for i in range(start, STORE_RUNS):
            st.write_run(i, store_record(i))
        return
    else:
        raise SystemExit(f"unknown mode {mode}")
    print("started", flush=True)
    if stall:
        _stall_rename()
    k = 0
    while True:
        write(k)
        k += 1


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], stall=sys.argv[3:] == ["stall"])

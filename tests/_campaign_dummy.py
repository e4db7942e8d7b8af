"""A cheap, deterministic, picklable run function for the campaign-engine tests.

Imported by ``tests/test_campaign_engine.py`` and by the subprocess of the kill test
(``python -c "import _campaign_dummy; _campaign_dummy.main(...)"``), so the function has
the same module name everywhere (process-pool and Dask workers import it by name).
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any

import numpy as np

CONFIG: dict[str, Any] = {
    "name": "dummy",
    "sigma": 1.0,
    "limit": 2.5,
    "n_samples": 32,
    "n_history": 40,
    "sleep_s": 0.0,
    "campaign": {"worst_metric": "peak", "n_worst": 3},
}


def dummy_run(index: int, seed_seq: np.random.SeedSequence, config: dict[str, Any]) -> dict[str, Any]:
    """Normal draws -> a few metrics, two requirements and one time history."""
    rng = np.random.default_rng(seed_seq)
    x = rng.normal(0.0, config["sigma"], size=config["n_samples"])
    if config["sleep_s"]:
        time.sleep(config["sleep_s"])
    peak = float(np.max(np.abs(x)))
    mean = float(np.mean(x))
    t = np.linspace(0.0, 1.0, config["n_history"])
    y = np.cumsum(rng.normal(0.0, 0.1, size=t.size))
    return {
        "status": "ok" if peak < 3.0 else "high",
        "metrics": {"peak": peak, "mean": mean, "std": np.float64(np.std(x)),
                    "n_big": np.int64(np.sum(np.abs(x) > 2.0)), "none": None,
                    "tag": f"run-{index}", "nan": float("nan") if index % 7 == 3 else 0.0},
        "passes": {"peak": peak < config["limit"], "mean": np.bool_(abs(mean) < 0.3)},
        "histories": {"walk": (t, y)},
    }


def cpu_run(index: int, seed_seq: np.random.SeedSequence, config: dict[str, Any]) -> dict[str, Any]:
    """A CPU-bound variant (for the benchmark): ``config["work"]`` matrix products."""
    rng = np.random.default_rng(seed_seq)
    a = rng.normal(size=(40, 40)) / 40.0
    m = np.eye(40)
    for _ in range(int(config.get("work", 100))):
        m = m @ a + np.eye(40)
    v = float(np.abs(m).max())
    return {"status": "ok", "metrics": {"v": v}, "passes": {"small": v < 10.0}}


def main(store_path: str, n_runs: int, campaign_seed: int, workers: int, config_json: str) -> None:
    """Run a campaign (the kill test's subprocess), resuming the store if it exists."""
    from launchctl.campaign import run_campaign

    run_campaign(dummy_run, json.loads(config_json), n_runs=n_runs, campaign_seed=campaign_seed,
                 store_path=store_path, workers=workers, resume=True, quiet=True)


def race(mode: str, store_path: str, n_runs: int, campaign_seed: int, config_json: str, out_path: str) -> None:
    """One writer of the race test (``tests/test_store_race.py``): ``mode`` is ``run`` (a new
    store), ``force`` (replace it) or ``resume``. Writes what it reports to ``out_path``
    (``{"mode", "outcome": "ok" | "refused", "n_done", "message", "t_end"}``) atomically."""
    import os

    from launchctl.campaign import run_campaign
    from launchctl.errors import ConfigError

    doc: dict[str, Any] = {"mode": mode}
    try:
        s = run_campaign(dummy_run, json.loads(config_json), n_runs=n_runs, campaign_seed=campaign_seed,
                         store_path=store_path, resume=mode == "resume", force=mode == "force", quiet=True)
        doc.update(outcome="ok", n_done=s.n_done, n_new=s.n_new)
    except ConfigError as exc:
        doc.update(outcome="refused", message=exc.message)
    doc["t_end"] = time.time()
    tmp = out_path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(doc, f)
    os.replace(tmp, out_path)


if __name__ == "__main__":  # pragma: no cover - manual use
    main(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5])

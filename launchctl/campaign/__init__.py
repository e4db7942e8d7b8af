"""Generic, reproducible Monte Carlo campaigns (the physics lives in the run function).

* :func:`run_campaign` runs ``run_fn(index, seed_seq, config)`` for ``n_runs`` runs,
  serially, on a local process pool or on a Dask cluster, streaming every finished run
  into an SQLite :class:`CampaignStore` (one transaction per run; resumable after a crash
  or SIGKILL), and returns a :class:`CampaignSummary` computed from the store.
* Run ``i``'s seed is ``SeedSequence(campaign_seed, spawn_key=(i,))`` (=
  ``SeedSequence(campaign_seed).spawn(n)[i]``): records are bit-identical in every mode,
  and :func:`replay_run` recomputes one run alone.
* :mod:`.stats`: Clopper-Pearson bounds, the zero-failure run count, percentile envelopes.
"""

from launchctl.campaign.runner import (
    CampaignSummary,
    RequirementStats,
    RunFailedError,
    WorstRun,
    campaign_options,
    replay_run,
    run_campaign,
    summarize,
)
from launchctl.campaign.stats import (
    Envelopes,
    clopper_pearson_interval,
    clopper_pearson_lower,
    percentile_envelopes,
    zero_failure_runs,
)
from launchctl.campaign.store import CampaignStore, RunRecord, canonical_json, config_hash, run_seed

__all__ = [
    "CampaignStore",
    "CampaignSummary",
    "Envelopes",
    "RequirementStats",
    "RunFailedError",
    "RunRecord",
    "WorstRun",
    "campaign_options",
    "canonical_json",
    "clopper_pearson_interval",
    "clopper_pearson_lower",
    "config_hash",
    "percentile_envelopes",
    "replay_run",
    "run_campaign",
    "run_seed",
    "summarize",
    "zero_failure_runs",
]

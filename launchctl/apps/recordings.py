"""Fly and record: the verification flight with its Rerun recording, in one call.

An application-level convenience: :func:`launchctl.verify.verification.verify_run` flies
(a workflow, writing nothing) and :func:`launchctl.outputs.rerun_log.write_verification_rrd`
writes (a writer); this calls one then the other, as ``lvctl verify --rrd`` and the study do.
"""

from __future__ import annotations

import os
from typing import Any

from launchctl.outputs.rerun_log import check_rrd_target, write_verification_rrd
from launchctl.verify.verification import VerificationRun, verify_run

__all__ = ["record_verification"]


def record_verification(path: str | os.PathLike[str], law: str, **kwargs: Any) -> VerificationRun:
    """Fly :func:`launchctl.verify.verification.verify_run` (``kwargs`` are its own) with the
    records a recording wants, and write it to ``path``
    (:func:`launchctl.outputs.rerun_log.write_verification_rrd`). The target is checked
    before the flight (:func:`launchctl.outputs.rerun_log.check_rrd_target`), so a bad path
    costs no flight.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.rrd`` file.
    law : str
        The control law's registered name.
    **kwargs
        Other keywords of :func:`launchctl.verify.verification.verify_run` (not ``diagnostics``,
        always on).

    Returns
    -------
    VerificationRun
        The flown run, ``rrd`` set to the file written.
    """
    check_rrd_target(path)
    return write_verification_rrd(path, verify_run(law, diagnostics=True, **kwargs))

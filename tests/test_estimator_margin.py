"""The estimator's effect on the margins: critical gains flown on the sensors.

The margins issue lets the linear flown-loop analysis leave the estimator out if its
effect on the margins is below 0.5 dB. These tests show it on the nonlinear 6DoF: the
lower critical loop gain ``k_lo`` found with the estimating flight computer (gyros,
attitude sensor, MEKF, the law on the estimate;
:func:`launchctl.design.confirm.critical_gain_estimated`) against the one found with
truth feedback by the same search (:func:`launchctl.design.confirm.confirm_margins`,
same window, pulse, grid and tolerance), at max q (t = 86.31 s).

Reference numbers:

* truth-feedback ``k_lo``: the measured table of the :mod:`launchctl.design.confirm`
  module docstring (86.31 s: PID y 0.957, UIR y 0.729, PID x 0.476), recomputed here by
  :func:`confirm_margins` (the comparison uses the recomputed values);
* estimated-feedback ``k_lo``: measured with this code (the table in the docstring of
  :func:`critical_gain_estimated`, seed 1: PID y 0.9525, UIR y 0.7260, PID x 0.4801);
  the tolerance, 1 %, is about one final bracket (0.1 dB), i.e. one search step more or
  less;
* the 0.5 dB bound is the issue's criterion and is not loosened.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from launchctl.design.confirm import (
    EstimatedSliceSetup,
    _continue_estimated,
    confirm_margins,
    critical_gain_estimated,
    fly_trial_estimated,
    prepare_slice_estimated,
)
from launchctl.errors import ConfigError
from launchctl.flight.sim import LoopInsertion

# the design the margins issue diagnosed (tests/data/margins_issue): what the table pins
sys.path.insert(0, str(Path(__file__).parent / "_helpers"))
import margins_issue as MI  # noqa: E402

PROGRAM = MI.program()
GAINS = {law: MI.gains(law) for law in ("pid", "uir")}

T_MAX_Q = 86.31
#: The issue's criterion: the estimator may be left out of the linear analysis if it
#: moves the margins by less than this.
MAX_EFFECT_DB = 0.5

# (law, channel): (truth k_lo of the confirm module's table, estimated k_lo measured, seed 1)
CASES = {("pid", "y"): (0.957, 0.9525), ("uir", "y"): (0.729, 0.7260), ("pid", "x"): (0.476, 0.4801)}


@pytest.fixture(scope="module")
def truth() -> dict[tuple[str, str], float]:
    """Truth-feedback k_lo at max q by the confirmation's own search (default settings)."""
    res = confirm_margins([T_MAX_Q], laws=("pid", "uir"), channels=("x", "y"), kinds=("k_lo",), workers=1,
                          program=PROGRAM, gains=GAINS)
    out = {}
    for law, ch in CASES:
        k = res.row(T_MAX_Q, law, ch).k_lo
        assert k is not None
        out[(law, ch)] = k
    return out


@pytest.fixture(scope="module")
def setup_pid() -> EstimatedSliceSetup:
    return prepare_slice_estimated(T_MAX_Q, "pid", seed=1, program=PROGRAM, gains=GAINS["pid"])


def test_continuations_repeat_bit_identical_and_leave_the_prefix_alone(setup_pid) -> None:
    s = setup_pid
    hook = s.hook
    k_before, p_before = hook.k, hook.est.kf.P.copy()
    # the prefix flew on the estimate: small but nonzero estimation errors at t_on
    assert 0 < np.max(np.abs(s.attitude_error_deg)) < 0.05
    assert 0 < np.max(np.abs(s.rate_error_degps)) < 0.1
    ins = LoopInsertion(s.t_on_s)  # gain 1, no delay, no pulse
    a = _continue_estimated(s, s.x0.copy(), ins)
    b = _continue_estimated(s, s.x0.copy(), ins)
    assert a.status == b.status == "done"
    assert np.array_equal(a.x, b.x) and np.array_equal(a.cmd, b.cmd)
    # the stored flight computer itself was not flown (each continuation flew a copy)
    assert hook.k == k_before and np.array_equal(hook.est.kf.P, p_before)
    # a whole trial repeats exactly too
    t1 = fly_trial_estimated(s, "y", gain=0.97)
    t2 = fly_trial_estimated(s, "y", gain=0.97)
    assert t1 == t2 and t1.stable


@pytest.mark.parametrize(("law", "channel"), list(CASES))
def test_estimator_moves_k_lo_by_less_than_half_a_dB(truth, law: str, channel: str) -> None:
    k_truth_table, k_est_measured = CASES[(law, channel)]
    k_truth = truth[(law, channel)]
    assert k_truth == pytest.approx(k_truth_table, abs=0.0015)  # the table's 3 digits
    c = critical_gain_estimated(T_MAX_Q, law, channel, "k_lo", seed=1, program=PROGRAM, gains=GAINS[law])
    assert c.value is not None and c.note == ""
    assert c.stable_end is not None and c.unstable_end is not None
    assert c.unstable_end < c.value < c.stable_end < 1.0
    assert c.value == pytest.approx(k_est_measured, rel=0.01)
    diff_dB = 20.0 * math.log10(c.value / k_truth)
    assert abs(diff_dB) < MAX_EFFECT_DB, f"{law} {channel}: estimator moves k_lo by {diff_dB:+.3f} dB"


@pytest.mark.parametrize("seed", [2, 3])
def test_other_seeds_pid_y(truth, seed: int) -> None:
    # PID y, the out-of-plane channel with the smallest margin, with other sensor draws:
    # measured -0.249 dB (seed 2; mostly the growth-rate fit merging a 0.6 rad/s pole
    # into the 1.1 rad/s cluster, see critical_gain_estimated) and -0.131 dB (seed 3)
    c = critical_gain_estimated(T_MAX_Q, "pid", "y", seed=seed, program=PROGRAM, gains=GAINS["pid"])
    assert c.value is not None
    assert abs(20.0 * math.log10(c.value / truth[("pid", "y")])) < MAX_EFFECT_DB


def test_bad_input(setup_pid) -> None:
    with pytest.raises(ConfigError, match="seed"):
        prepare_slice_estimated(T_MAX_Q, "pid", seed=-1)
    with pytest.raises(ConfigError, match="kind"):
        critical_gain_estimated(T_MAX_Q, "pid", "y", "k_mid", setup=setup_pid)
    with pytest.raises(ConfigError, match="setup is for"):
        critical_gain_estimated(60.0, "pid", "y", setup=setup_pid)
    with pytest.raises(ConfigError, match="channel"):
        fly_trial_estimated(setup_pid, "w")

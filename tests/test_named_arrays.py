"""Named core arrays (issue 16 item 2): every signal of ``aux`` has its index constant named
after it, the guidance parameters are addressed by name, and no magic index into ``aux`` or
``gparams`` is left in the package. The layouts themselves are checked against the objects
that write them."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from launchctl.core import fcs
from launchctl.core import model as M
from launchctl.flight.guidance import GravityTurn

ROOT = Path(__file__).resolve().parents[1] / "launchctl"


def test_each_aux_signal_has_its_named_index():
    for i, (name, _unit) in enumerate(M.AUX_SIGNALS):
        assert getattr(M, "A_" + name.upper()) == i, name
    consts = [n for n in dir(M) if n.startswith("A_") and isinstance(getattr(M, n), int)]
    assert len(consts) == M.N_AUX  # and no other A_ constant (the old short names are gone)


def test_no_magic_index_into_aux_or_the_guidance_parameters():
    pat = re.compile(r"\b(aux|gparams|gp)\[\d")
    hits = [f"{f.relative_to(ROOT.parent)}:{n}: {line.strip()}"
            for f in sorted(ROOT.rglob("*.py"))
            for n, line in enumerate(f.read_text(encoding="utf-8").splitlines(), 1) if pat.search(line)]
    assert hits == []


def test_the_gravity_turn_prefix_is_written_by_name():
    gt = GravityTurn(t_kick_s=5.0, kick_rad=0.01, pitchover_s=12.0, blend_s=4.0, q_exo_Pa=1500.0, bias_rad=0.002,
                     bias_ramp_s=8.0, crossrange_omega_rad_s=0.13, crossrange_tilt_limit_rad=0.05,
                     crossrange_load_relief=0.3, pitch_load_relief=0.4, crossrange_integral_rad_per_m_s=1e-5)
    g = gt.kernel().gparams
    want = {fcs.GT_T_KICK_S: 5.0, fcs.GT_KICK_RAD: 0.01, fcs.GT_PITCHOVER_S: 12.0, fcs.GT_BLEND_S: 4.0,
            fcs.GT_Q_EXO_PA: 1500.0, fcs.GT_BIAS_RAD: 0.002, fcs.GT_BIAS_RAMP_S: 8.0,
            fcs.GT_XR_OMEGA_RAD_S: 0.13, fcs.GT_XR_TILT_LIMIT_RAD: 0.05, fcs.GT_XR_LOAD_RELIEF: 0.3,
            fcs.GT_PITCH_LOAD_RELIEF: 0.4, fcs.GT_XI_GAIN: 1e-5, fcs.GT_S_QBAR_MAX_PA: 0.0, fcs.GT_XI: 0.0}
    for i, v in want.items():
        assert g[i] == v, i
    assert math.isnan(g[fcs.GT_S_BIAS_START_S]) and math.isnan(g[fcs.GT_XI_T]) and g[fcs.GT_STEP_T_S] == math.inf
    assert np.all(g[fcs.GT_STEP_T_S + 1:fcs.GT_STEP_T_S + 4] == 0.0)
    assert g.shape[0] == fcs.GT_PREFIX  # no path table or terminal block on this program

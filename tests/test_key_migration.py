"""The one rad/s spelling (``_rad_s``) and the migration of the three vehicle-file keys that
were spelt ``_radps`` (``launchctl.vehicle.config.RENAMED_KEYS``).

The reference numbers are the built-in vehicle's hashes as written by every design, path and
store made before the rename (``5b29ecead2964c3b`` / ``52e1238c881188cc``, from the commit
before it, 7fe4f9b): a file written under the old names must load to the same vehicle and the
same hashes, so nothing made before the rename is refused.
"""

from __future__ import annotations

import re
import shutil
import warnings
from pathlib import Path

import pytest

from launchctl.errors import ConfigError
from launchctl.vehicle.config import DEFAULT_VEHICLE, RENAMED_KEYS, load_vehicle, vehicle_from_dict

#: The built-in vehicle's hashes before the rename (``git show 7fe4f9b`` and
#: ``load_vehicle().hashes()`` there).
OLD_HASHES = {"config_hash": "5b29ecead2964c3b", "design_hash": "52e1238c881188cc"}
PACKAGE = Path(__file__).resolve().parents[1] / "launchctl"


def _old_spelling(text: str) -> str:
    for (_sec, old), new in RENAMED_KEYS.items():
        text = re.sub(rf"^{new}\b", old, text, flags=re.M)
    return text


def _beside_its_table(folder: Path, name: str, text: str) -> Path:
    shutil.copy(DEFAULT_VEHICLE.parent / "aero_angara12.csv", folder / "aero_angara12.csv")
    p = folder / name
    p.write_text(text, encoding="utf-8")
    return p


def test_the_built_in_vehicle_keeps_its_hashes_across_the_rename():
    assert load_vehicle().hashes() == OLD_HASHES


def test_a_file_with_the_old_key_names_loads_the_same_vehicle_with_a_warning(tmp_path):
    text = DEFAULT_VEHICLE.read_text(encoding="utf-8")
    old = _old_spelling(text)
    assert old != text and "max_rate_radps" in old and "servo_bandwidth_radps" in old and "max_body_rate_radps" in old
    p = _beside_its_table(tmp_path, "old.toml", old)
    with pytest.warns(FutureWarning) as rec:
        v = load_vehicle(p)
    msgs = [str(w.message) for w in rec]
    assert len(msgs) == 3
    assert any("nozzle.max_rate_radps is now called nozzle.max_rate_rad_s" in m and "old.toml" in m for m in msgs)
    ref = load_vehicle()
    assert v.nozzle == ref.nozzle and v.simulation == ref.simulation
    assert v.hashes() == OLD_HASHES


def test_old_and_new_name_together_is_a_clear_error(tmp_path):
    text = DEFAULT_VEHICLE.read_text(encoding="utf-8")
    text = text.replace("max_rate_rad_s = 0.56", "max_rate_rad_s = 0.56\nmax_rate_radps = 0.56")
    p = _beside_its_table(tmp_path, "both.toml", text)
    with pytest.raises(ConfigError, match=r"nozzle.max_rate_radps and nozzle.max_rate_rad_s are both given in "
                                          r"vehicle file .*both.toml.*keep max_rate_rad_s only"):
        load_vehicle(p)


def test_set_with_the_old_name_sets_the_new_key():
    with pytest.warns(FutureWarning, match="nozzle.servo_bandwidth_radps is now called nozzle.servo_bandwidth_rad_s"):
        v = load_vehicle(overrides=["nozzle.servo_bandwidth_radps=30.0"])
    assert v.nozzle.servo_bandwidth_rad_s == 30.0
    assert v.hashes() == load_vehicle(overrides=["nozzle.servo_bandwidth_rad_s=30.0"]).hashes()
    with pytest.raises(ConfigError, match="nozzle.max_rate_rad_s must be > 0"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)
            load_vehicle(overrides=["nozzle.max_rate_radps=-1"])


def test_an_embedded_vehicle_of_an_older_store_is_read_silently():
    """A campaign store of an older launchctl embeds ``to_dict()`` under the old names."""
    d = load_vehicle().to_dict()
    for (sec, old), new in RENAMED_KEYS.items():
        d[sec][old] = d[sec].pop(new)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        v = vehicle_from_dict(d, DEFAULT_VEHICLE.parent)
    assert v.hashes() == OLD_HASHES
    assert "max_rate_radps" in d["nozzle"]  # the caller's data is not changed


def test_one_rad_s_spelling_in_the_package():
    """Every rad/s name in the package is spelt ``_rad_s``; ``radps`` appears only in the
    table of renamed keys and the warnings it drives (config.py)."""
    hits = []
    for f in sorted(PACKAGE.rglob("*.py")):
        for n, line in enumerate(f.read_text(encoding="utf-8").splitlines(), 1):
            if "radps" in line and f.name != "config.py":
                hits.append(f"{f.relative_to(PACKAGE)}:{n}: {line.strip()}")
    cfg_lines = [ln for ln in (PACKAGE / "vehicle" / "config.py").read_text(encoding="utf-8").splitlines()
                 if "radps" in ln]
    assert hits == []
    assert len(cfg_lines) == 3 and all('("nozzle", ' in ln or '("simulation", ' in ln for ln in cfg_lines)
    for f in sorted((PACKAGE / "data").rglob("*.toml")):
        assert "radps" not in f.read_text(encoding="utf-8"), f

"""Property tests: bad input is either accepted or a ``ConfigError`` naming what is wrong,
never another exception; bad command-line arguments give exit status 2 and one line on
stderr (no traceback).

Classes of bad input tried (each property draws one to three at once):

Vehicle file (mutations of the parsed TOML of the built-in vehicle, fed to
``vehicle_from_dict``; the message must name the dotted key, e.g. ``mass.fuel_mass_kg``
or ``dispersions.cd0.sigma3``, or the section, e.g. ``[mass]``):
  * a random key (numeric, ``vehicle.name``, ``aero.table``, a dispersion entry or one
    of its fields) set to a wrong type: str, bool, list, dict, None;
  * a numeric key (or a dispersion's sigma3/half_width) set to NaN, +inf, -inf,
    negative (-1, -1e300), zero (0, 0.0, -0.0) or huge (1e300);
  * a random key deleted; a whole section deleted;
  * an unknown key added to a section or to a dispersion entry; an unknown section;
  * a section replaced by a non-table;
  * ``aero.table`` pointing at a mutated CSV: rows swapped (non-monotone Mach),
    duplicated Mach, a cell set to nan/inf/empty/text/1e400/random text, wrong header
    (permuted, renamed, dropped column), empty or comments-only file, random binary
    bytes, too few rows (0-3), a row with a missing or an extra cell, a non-positive
    CL_alpha/CD0/CoP (zero CL_alpha and CD0 load: a vacuum study), a negative first Mach
    (message must name ``aero.table``).
Whole vehicle file (``load_vehicle`` on the bytes): empty, random binary, random text,
  truncated TOML, a line deleted, a line duplicated, a byte replaced (message must name
  the file, or a section or key of it).
Gains file (``gains_from_dict`` on the JSON of ``save_gains``, PID and UIR): wrong
  types, NaN/inf/negative/zero/huge numbers at any leaf (times, gains, units), deleted
  keys or list elements, unknown keys at any level (message names ``kind``, ``law``,
  ``t_s``, ``units``, ``loops``, ``<loop>.<gain>``); what loads must save and reload
  exactly. Whole JSON files for ``load_gains``, ``GravityTurn.load`` and
  ``MarginRequirements.load``: empty, binary, text, truncated, a JSON array or scalar.
Margin requirements (``MarginRequirements.from_dict``) and verification requirements
  (``VerificationRequirements(**d)``): wrong types, NaN/inf/negative/zero/huge, unit
  mistakes (radians for degrees, ms for s, a ratio for dB), deleted keys, unknown keys
  (margin requirements only: see the xfail below); message names
  ``requirements.<key>`` / ``verification.<key>``.
Dispersion table (``parse_dispersions``): an entry or a field of the wrong type, bad
  numbers for the scale, another distribution or unit, deleted fields, unknown fields,
  unknown parameter names, the table itself not a table.
Pitch program (``GravityTurn.load`` on mutated JSON files): wrong types and bad numbers
  for every field and for elements of the nominal path, deleted fields and elements,
  reversed path lists, unknown fields, a wrong ``kind`` or ``gravity_turn``.
CLI (``launchctl.apps.cli.main``): random wrong values for ``--euler0-deg`` (text, 2 or 4
  numbers, NaN/inf, |theta| >= 90 deg), ``--until`` (text, <= 0, NaN, inf),
  ``--seed`` (text, negative, fractional), ``--disturbances`` (text, unknown kinds,
  ``all`` or ``none`` in a list), ``lvctl linearize --times`` (text, negative, NaN,
  inf, empty lists), ``lvctl design --delay-ms`` (text, NaN, inf, < 0, > 500), unknown
  options and stray positional arguments. Only arguments that fail before any
  simulation are drawn (an oracle filters out the valid ones).

Bugs found (now fixed; their tests stay, at the end of the file): integers beyond the float range,
subnormal rates and steps, parser limits (deep nesting, >4300-digit integers), a NUL
in ``aero.table``, a CSV cell over 128 KiB, a non-object ``requirements`` in a margin
requirements file, unknown verification-requirement keys, ``--output-rate-hz`` NaN and
0, a newline in an unknown option, a gains ``meta`` that loads but cannot be saved, and
a uniform fraction dispersion wider than 1.
"""

from __future__ import annotations

import copy
import json
import math
import shutil
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from launchctl.apps.cli import build_parser, main
from launchctl.design.requirements import MarginRequirements
from launchctl.errors import ConfigError
from launchctl.flight.control import GainSchedule, gains_from_dict, load_gains, save_gains
from launchctl.flight.guidance import GravityTurn, default_program
from launchctl.flight.sim import Disturbances, parse_until
from launchctl.vehicle.config import DEFAULT_VEHICLE, load_vehicle, vehicle_from_dict
from launchctl.vehicle.dispersions import DISTRIBUTIONS, parse_dispersions
from launchctl.verify.verification import VerificationRequirements

SETTINGS = dict(deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                       HealthCheck.filter_too_much])

TOML_BYTES = DEFAULT_VEHICLE.read_bytes()
RAW = tomllib.loads(TOML_BYTES.decode())
BASE = DEFAULT_VEHICLE.parent
CSV_NAME = RAW["aero"]["table"]
CSV_TEXT = (BASE / CSV_NAME).read_text(encoding="utf-8")
SECTIONS = [k for k in RAW if k not in ("vehicle", "dispersions")]
ALL_SECTIONS = ["vehicle", *SECTIONS, "dispersions"]


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


NUMERIC = [(s, k) for s in SECTIONS for k, v in RAW[s].items() if _is_num(v)]
DISP_ENTRIES = [("dispersions", n) for n in RAW["dispersions"]]
DISP_FIELDS = [("dispersions", n, f) for n, spec in RAW["dispersions"].items() for f in spec]
DISP_SCALES = [p for p in DISP_FIELDS if p[2] in ("sigma3", "half_width")]
LEAVES = NUMERIC + [("vehicle", "name"), ("aero", "table")] + DISP_ENTRIES + DISP_FIELDS

NAN, INF = float("nan"), float("inf")
BAD_NUMBERS = st.sampled_from([NAN, INF, -INF, -1.0, -1, -1e300, 0, 0.0, -0.0, 1e300])
NO_NUL_TEXT = st.text(max_size=12).filter(lambda s: "\x00" not in s)
NOT_A_TABLE = st.one_of(NO_NUL_TEXT, st.booleans(), st.lists(st.integers(-3, 3), max_size=3), st.none(),
                        st.integers(-3, 3), st.floats())
WRONG_TYPE = st.one_of(NO_NUL_TEXT, st.booleans(), st.lists(st.integers(-3, 3), max_size=3),
                       st.dictionaries(st.text(max_size=4), st.integers(0, 3), max_size=2), st.none())
NEW_KEY = st.text(min_size=1, max_size=10).filter(lambda s: "\x00" not in s)


# ------------------------------------------------------------------ tree helpers
def _parent(tree: Any, path: tuple) -> Any:
    node = tree
    for k in path[:-1]:
        if isinstance(node, dict) and k in node:
            node = node[k]
        elif isinstance(node, list) and isinstance(k, int) and 0 <= k < len(node):
            node = node[k]
        else:
            return None
    return node


def _has(tree: Any, path: tuple) -> bool:
    p = _parent(tree, path)
    k = path[-1]
    return (isinstance(p, dict) and k in p) or (isinstance(p, list) and isinstance(k, int) and 0 <= k < len(p))


def _apply(tree: Any, mut: tuple) -> bool:
    """Apply ("set"|"del"|"add", path, value); False if the path no longer exists."""
    op, path, value = mut[:3]
    p = _parent(tree, path)
    if op == "add":
        if not isinstance(p, dict) or path[-1] in p:
            return False
        p[path[-1]] = value
        return True
    if not _has(tree, path):
        return False
    if op == "set":
        p[path[-1]] = value
    else:
        del p[path[-1]]
    return True


def _paths(tree: Any, prefix: tuple = ()) -> list[tuple]:
    out = []
    if isinstance(tree, dict):
        for k, v in tree.items():
            out.append(prefix + (k,))
            out += _paths(v, prefix + (k,))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            out.append(prefix + (i,))
            out += _paths(v, prefix + (i,))
    return out


def _dicts(tree: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix] if isinstance(tree, dict) else []
    if isinstance(tree, dict):
        for k, v in tree.items():
            out += _dicts(v, prefix + (k,))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            out += _dicts(v, prefix + (i,))
    return out


def _names_one_of(exc: ConfigError, names: list) -> None:
    """The message names one of ``names`` (each a string or a tuple of alternative spellings)."""
    msg = str(exc)
    assert names, f"a mutation expected to load raised: {msg}"
    alts = [a for n in names for a in ((n,) if isinstance(n, str) else n)]
    assert any(a in msg for a in alts), f"message {msg!r} names none of {names}"


# ================================================================== vehicle
@st.composite
def vehicle_mutation(draw) -> tuple:
    kind = draw(st.sampled_from(["wrong_type", "bad_number", "delete_key", "delete_section",
                                 "unknown_key", "unknown_section", "section_wrong_type"]))
    if kind == "wrong_type":
        path = draw(st.sampled_from(LEAVES))
        return ("set", path, draw(WRONG_TYPE), ".".join(path))
    if kind == "bad_number":
        path = draw(st.sampled_from(NUMERIC + DISP_SCALES))
        return ("set", path, draw(BAD_NUMBERS), ".".join(path))
    if kind == "delete_key":
        path = draw(st.sampled_from(LEAVES))
        return ("del", path, None, None if len(path) == 2 and path[0] == "dispersions" else ".".join(path))
    if kind == "delete_section":
        sec = draw(st.sampled_from(ALL_SECTIONS))
        return ("del", (sec,), None, None if sec == "dispersions" else f"[{sec}]")
    if kind == "unknown_key":
        parent = draw(st.sampled_from([(s,) for s in ALL_SECTIONS] + DISP_ENTRIES))
        key = draw(NEW_KEY)
        return ("add", parent + (key,), draw(st.one_of(st.floats(), WRONG_TYPE)), ".".join(parent + (key,)))
    if kind == "unknown_section":
        name = draw(NEW_KEY.filter(lambda s: s not in RAW))
        return ("add", (name,), draw(st.dictionaries(NEW_KEY, st.integers(), max_size=2)), f"[{name}]")
    sec = draw(st.sampled_from(ALL_SECTIONS))
    return ("set", (sec,), draw(NOT_A_TABLE), f"[{sec}]")


@settings(max_examples=300, **SETTINGS)
@given(muts=st.lists(vehicle_mutation(), min_size=1, max_size=3))
def test_vehicle_dict_mutations(muts):
    raw = copy.deepcopy(RAW)
    applied = [m for m in muts if _apply(raw, m)]
    assume(applied)
    try:
        v = vehicle_from_dict(raw, BASE)
    except ConfigError as exc:
        event("ConfigError")
        _names_one_of(exc, [m[3] for m in applied if m[3]])
        return
    event("loaded")
    final = {path: value for op, path, value, _ in applied if op == "set"}  # the last one wins
    for path, value in final.items():  # what loads is stored as given
        if path in NUMERIC and _has(raw, path):
            assert getattr(getattr(v, path[0]), path[1]) == float(value)
        if path == ("vehicle", "name") and _has(raw, path):
            assert v.name == value
    v.config_hash()


@st.composite
def csv_mutation(draw) -> tuple[bytes, bool]:
    """(file bytes, must_fail)."""
    lines = CSV_TEXT.splitlines()
    comments = [ln for ln in lines if ln.lstrip().startswith("#")]
    header = [ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")][0]
    rows = [ln.split(",") for ln in lines if ln.strip() and not ln.lstrip().startswith("#")][1:]
    cols = header.split(",")
    kind = draw(st.sampled_from(["swap_rows", "dup_mach", "cell", "header", "empty", "binary", "few_rows",
                                 "ncols", "nonpositive", "negative_mach"]))
    must_fail = kind not in ("cell", "binary")
    n = len(rows)
    if kind == "swap_rows":
        i = draw(st.integers(0, n - 2))
        j = draw(st.integers(i + 1, n - 1))
        rows[i], rows[j] = rows[j], rows[i]
    elif kind == "dup_mach":
        i = draw(st.integers(0, n - 2))
        rows[i + 1][0] = rows[i][0]
    elif kind == "cell":
        i, c = draw(st.integers(0, n - 1)), draw(st.integers(0, 4))
        rows[i][c] = draw(st.one_of(st.sampled_from(["nan", "NaN", "inf", "-inf", "", "abc", "1e400", "--1", "0x1p3"]),
                                    st.text(alphabet=st.characters(blacklist_characters=',\n\r"\x00'), max_size=8)))
    elif kind == "header":
        variant = draw(st.sampled_from(["permute", "rename", "drop"]))
        if variant == "permute":
            perm = draw(st.permutations(cols).filter(lambda p: list(p) != cols))
            header = ",".join(perm)
        elif variant == "rename":
            c = draw(st.integers(0, 4))
            cols2 = list(cols)
            cols2[c] = draw(st.text(alphabet="abcXYZ_", min_size=1, max_size=6).filter(lambda s: s != cols[c]))
            header = ",".join(cols2)
        else:
            header = ",".join(cols[:-1])
    elif kind == "empty":
        return draw(st.sampled_from([b"", b"\n\n", b"   \n", "\n".join(comments).encode()])), True
    elif kind == "binary":
        return draw(st.binary(max_size=3000)), False
    elif kind == "few_rows":
        rows = rows[:draw(st.integers(0, 3))]
    elif kind == "ncols":
        i = draw(st.integers(0, n - 1))
        rows[i] = rows[i][:-1] if draw(st.booleans()) else rows[i] + ["1.0"]
    elif kind == "nonpositive":
        i, c = draw(st.integers(0, n - 1)), draw(st.integers(1, 3))
        rows[i][c] = draw(st.sampled_from(["0", "0.0", "-1", "-1e-9"]))
        # zero lift and drag are allowed (a vacuum study); a zero CoP station is not
        must_fail = rows[i][c].startswith("-") or c == 3
    else:
        rows[0][0] = "-0.1"
    text = "\n".join(comments + [header] + [",".join(r) for r in rows]) + "\n"
    return text.encode("utf-8"), must_fail


@pytest.fixture(scope="module")
def csv_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("aero")


@settings(max_examples=150, **SETTINGS)
@given(mut=csv_mutation())
def test_vehicle_with_mutated_aero_csv(mut, csv_dir):
    data, must_fail = mut
    p = csv_dir / "aero.csv"
    p.write_bytes(data)
    raw = copy.deepcopy(RAW)
    raw["aero"]["table"] = str(p)
    try:
        v = vehicle_from_dict(raw, BASE)
    except ConfigError as exc:
        assert "aero.table" in str(exc), str(exc)
        return
    assert not must_fail, "a broken aero table loaded"
    assert np.all(np.diff(v.aero.table.mach) > 0) and np.all(np.isfinite(v.aero.table.cd0))


@st.composite
def vehicle_file_bytes(draw) -> bytes:
    kind = draw(st.sampled_from(["empty", "binary", "text", "truncated", "line_deleted", "line_dup", "byte"]))
    lines = TOML_BYTES.split(b"\n")
    if kind == "empty":
        return b""
    if kind == "binary":
        return draw(st.binary(max_size=2000))
    if kind == "text":
        return draw(st.text(max_size=300)).encode("utf-8", "surrogatepass")
    if kind == "truncated":
        return TOML_BYTES[:draw(st.integers(0, len(TOML_BYTES) - 1))]
    if kind == "line_deleted":
        i = draw(st.integers(0, len(lines) - 1))
        return b"\n".join(lines[:i] + lines[i + 1:])
    if kind == "line_dup":
        i = draw(st.integers(0, len(lines) - 1))
        return b"\n".join(lines[:i + 1] + lines[i:])
    i = draw(st.integers(0, len(TOML_BYTES) - 1))
    return TOML_BYTES[:i] + bytes([draw(st.integers(0, 255))]) + TOML_BYTES[i + 1:]


@pytest.fixture(scope="module")
def vehicle_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("vehicle")
    shutil.copy(BASE / CSV_NAME, d / CSV_NAME)
    return d


def _names_file_or_section(msg: str, path: Path) -> bool:
    return (str(path) in msg or "is not a known section" in msg
            or any(f"[{s}]" in msg or f"{s}." in msg for s in ALL_SECTIONS))


@settings(max_examples=150, **SETTINGS)
@given(data=vehicle_file_bytes())
def test_whole_vehicle_file_garbage(data, vehicle_dir):
    p = vehicle_dir / "vehicle.toml"
    p.write_bytes(data)
    try:
        load_vehicle(p)
    except ConfigError as exc:
        assert _names_file_or_section(str(exc), p), str(exc)


# ================================================================== gains
def _gains_doc(law: str) -> dict:
    import tempfile

    one = [1.0, 0.5, 0.3, 0.02] if law == "pid" else [0.5, 2.0, 0.14, 0.5]
    s = GainSchedule(np.array([0.0, 120.0, 240.0]), np.tile(np.array(one)[None, :, None], (3, 1, 3)), law)
    with tempfile.TemporaryDirectory() as d:
        save_gains(s, Path(d) / "g.json")
        return json.loads((Path(d) / "g.json").read_text())


GAINS_DOCS = {law: _gains_doc(law) for law in ("pid", "uir")}


def _gains_name(path: tuple) -> str | tuple | None:
    head = path[0]
    if head in ("kind", "law", "t_s", "units"):
        return head
    if head == "loops":
        if len(path) == 1:
            return "loops"
        if len(path) == 2:  # the loop itself, or (an empty table) its first missing gain
            return (f"loops.{path[1]}", f"gains.{path[1]}.")
        return f"{path[1]}.{path[2]}"
    return None  # version, meta, unknown top-level keys: accepted


@st.composite
def gains_case(draw) -> tuple[str, list[tuple]]:
    law = draw(st.sampled_from(["pid", "uir"]))
    doc = GAINS_DOCS[law]
    paths = _paths(doc)
    nums = [p for p in paths if _is_num(_parent(doc, p)[p[-1]])]
    muts = []
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["wrong_type", "bad_number", "delete", "unknown_key"]))
        if kind == "wrong_type":
            p = draw(st.sampled_from(paths))
            muts.append(("set", p, draw(WRONG_TYPE), _gains_name(p)))
        elif kind == "bad_number":
            p = draw(st.sampled_from(nums))
            muts.append(("set", p, draw(BAD_NUMBERS), _gains_name(p)))
        elif kind == "delete":
            p = draw(st.sampled_from(paths))
            muts.append(("del", p, None, _gains_name(p)))
        else:
            parent = draw(st.sampled_from(_dicts(doc)))
            p = parent + (draw(NEW_KEY),)
            muts.append(("add", p, draw(WRONG_TYPE), _gains_name(p)))
    return law, muts


@settings(max_examples=300, **SETTINGS)
@given(case=gains_case())
def test_gains_json_mutations(case, tmp_path):
    law, muts = case
    doc = copy.deepcopy(GAINS_DOCS[law])
    applied = []
    for m in muts:
        if _apply(doc, m):
            applied.append(m)
    assume(applied)
    try:
        s = gains_from_dict(doc)
    except ConfigError as exc:
        _names_one_of(exc, [m[3] for m in applied if m[3]])
        return
    assert s.gains.shape == (3, 4, s.t_s.size) and np.all(np.isfinite(s.gains))
    p = tmp_path / "g.json"
    save_gains(GainSchedule(s.t_s, s.gains, s.law), p)
    s2 = load_gains(p)
    assert np.array_equal(s2.gains, s.gains) and np.array_equal(s2.t_s, s.t_s) and s2.law == s.law


@st.composite
def json_file_bytes(draw, good: bytes) -> bytes:
    kind = draw(st.sampled_from(["empty", "binary", "text", "truncated", "array", "scalar"]))
    if kind == "empty":
        return b""
    if kind == "binary":
        return draw(st.binary(max_size=1000))
    if kind == "text":
        return draw(st.text(max_size=200)).encode("utf-8", "surrogatepass")
    if kind == "truncated":
        return good[:draw(st.integers(0, len(good) - 1))]
    if kind == "array":
        return json.dumps(draw(st.lists(st.integers(), max_size=3))).encode()
    return json.dumps(draw(st.one_of(st.integers(), st.text(max_size=5), st.none(), st.booleans()))).encode()


GOOD_JSON = {"gains": json.dumps(GAINS_DOCS["pid"]).encode(),
             "program": json.dumps({"kind": "launchctl.pitch_program", "version": 1,
                                    "gravity_turn": GravityTurn().to_dict()}).encode(),
             "requirements": json.dumps({"requirements": MarginRequirements().to_dict()}).encode()}
LOADERS = {"gains": load_gains, "program": GravityTurn.load, "requirements": MarginRequirements.load}


@settings(max_examples=120, **SETTINGS)
@given(which=st.sampled_from(sorted(LOADERS)), data=st.data())
def test_whole_json_file_garbage(which, data, tmp_path):
    blob = data.draw(json_file_bytes(GOOD_JSON[which]))
    p = tmp_path / f"{which}.json"
    p.write_bytes(blob)
    try:
        LOADERS[which](p)
    except ConfigError as exc:
        msg = str(exc)
        assert str(p) in msg or (which == "requirements" and "requirements." in msg), msg


# ================================================================== requirements
UNIT_MISTAKES = st.sampled_from([0.52, 1.0, 2.0, 100.0, 1000.0, 45.0, 95.0, 3.0, 60.0])


@st.composite
def requirement_muts(draw, keys: list[str], unknown: bool) -> list[tuple]:
    muts = []
    kinds = ["wrong_type", "bad_number", "unit", "delete"] + (["unknown"] if unknown else [])
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(kinds))
        k = draw(st.sampled_from(keys))
        if kind == "wrong_type":
            muts.append(("set", (k,), draw(WRONG_TYPE), k))
        elif kind == "bad_number":
            muts.append(("set", (k,), draw(BAD_NUMBERS), k))
        elif kind == "unit":
            muts.append(("set", (k,), draw(UNIT_MISTAKES), k))
        elif kind == "delete":
            muts.append(("del", (k,), None, None))
        else:
            nk = draw(NEW_KEY.filter(lambda s: s not in keys))
            muts.append(("add", (nk,), 1.0, nk))
    return muts


MARGIN_KEYS = list(MarginRequirements().to_dict())
VERIF_KEYS = list(VerificationRequirements.__dataclass_fields__)


@settings(max_examples=200, **SETTINGS)
@given(muts=requirement_muts(MARGIN_KEYS, unknown=True))
def test_margin_requirements_mutations(muts):
    d = MarginRequirements().to_dict()
    applied = [m for m in muts if _apply(d, m)]
    assume(applied)
    try:
        req = MarginRequirements.from_dict(d)
    except ConfigError as exc:
        _names_one_of(exc, [f"requirements.{m[3]}" for m in applied if m[3]])
        return
    for k, v in d.items():
        assert getattr(req, k) == v


@settings(max_examples=200, **SETTINGS)
@given(muts=requirement_muts(VERIF_KEYS, unknown=False))
def test_verification_requirements_mutations(muts):
    d = {k: getattr(VerificationRequirements(), k) for k in VERIF_KEYS}
    applied = [m for m in muts if _apply(d, m)]
    assume(applied)
    try:
        req = VerificationRequirements(**d)
    except ConfigError as exc:
        _names_one_of(exc, [f"verification.{m[3]}" for m in applied if m[3]])
        return
    for k, v in d.items():
        assert getattr(req, k) == v


# ================================================================== dispersions
UNITS = st.sampled_from(["fraction", "m", "rad", "rad/s", "m/s", "deg", ""])


@st.composite
def dispersion_muts(draw) -> list[tuple]:
    raw = RAW["dispersions"]
    names = list(raw)
    muts = []
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["entry_type", "field_type", "scale", "distribution", "unit", "delete",
                                     "unknown_field", "unknown_name", "table_type"]))
        n = draw(st.sampled_from(names))
        key = f"dispersions.{n}"
        skey = "half_width" if raw[n]["distribution"] == "uniform" else "sigma3"
        if kind == "entry_type":
            muts.append(("set", (n,), draw(NOT_A_TABLE), key))
        elif kind == "field_type":
            muts.append(("set", (n, draw(st.sampled_from(["distribution", skey, "unit"]))), draw(WRONG_TYPE), key))
        elif kind == "scale":
            muts.append(("set", (n, skey), draw(st.one_of(BAD_NUMBERS, st.floats(0.5, 5.0))), key))
        elif kind == "distribution":
            muts.append(("set", (n, "distribution"), draw(st.sampled_from([*DISTRIBUTIONS, "gauss", "Normal"])), key))
        elif kind == "unit":
            muts.append(("set", (n, "unit"), draw(UNITS), key))
        elif kind == "delete":
            muts.append(("del", (n, draw(st.sampled_from(["distribution", skey, "unit"]))), None, key))
        elif kind == "unknown_field":
            f = draw(NEW_KEY.filter(lambda s: s not in ("distribution", "sigma3", "half_width", "unit")))
            muts.append(("add", (n, f), 1.0, key))
        elif kind == "unknown_name":
            nn = draw(NEW_KEY.filter(lambda s: s not in names))
            muts.append(("add", (nn,), dict(raw[n]), f"dispersions.{nn}"))
        else:
            muts.append(("table", (), draw(NOT_A_TABLE), "[dispersions]"))
    return muts


@settings(max_examples=300, **SETTINGS)
@given(muts=dispersion_muts())
def test_dispersion_table_mutations(muts):
    raw: Any = copy.deepcopy(RAW["dispersions"])
    applied = []
    for m in muts:
        if m[0] == "table":
            raw = m[2]
            applied = [m]
            break
        if _apply(raw, m):
            applied.append(m)
    assume(applied)
    try:
        tab = parse_dispersions(raw)
    except ConfigError as exc:
        _names_one_of(exc, [m[3] for m in applied])
        return
    again = parse_dispersions({d.name: d.to_dict() for d in tab})
    assert again == tab
    rng = np.random.default_rng(0)
    for d in tab:
        assert np.all(np.isfinite(d.draw(rng, 3)))


# ================================================================== pitch program
PROGRAM_DOC = {"kind": "launchctl.pitch_program", "version": 1, "gravity_turn": default_program().to_dict()}
GT_FIELDS = list(PROGRAM_DOC["gravity_turn"])
PATH_FIELDS = ["nominal_path_t_s", "nominal_path_angle_rad"]


@st.composite
def program_muts(draw) -> list[tuple]:
    gt = PROGRAM_DOC["gravity_turn"]
    muts = []
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["wrong_type", "bad_number", "delete", "unknown", "elem_type", "elem_bad",
                                     "elem_delete", "reverse", "top"]))
        f = draw(st.sampled_from(GT_FIELDS))
        pf = draw(st.sampled_from(PATH_FIELDS))
        i = draw(st.integers(0, len(gt[pf]) - 1))
        if kind == "wrong_type":
            muts.append(("set", ("gravity_turn", f), draw(WRONG_TYPE), f))
        elif kind == "bad_number":
            muts.append(("set", ("gravity_turn", f), draw(BAD_NUMBERS), f))
        elif kind == "delete":
            muts.append(("del", ("gravity_turn", f), None, f))
        elif kind == "unknown":
            nk = draw(NEW_KEY.filter(lambda s: s not in GT_FIELDS))
            muts.append(("add", ("gravity_turn", nk), 0.0, nk))
        elif kind == "elem_type":
            muts.append(("set", ("gravity_turn", pf, i), draw(WRONG_TYPE), pf))
        elif kind == "elem_bad":
            muts.append(("set", ("gravity_turn", pf, i), draw(BAD_NUMBERS), pf))
        elif kind == "elem_delete":
            muts.append(("del", ("gravity_turn", pf, i), None, pf))
        elif kind == "reverse":
            muts.append(("reverse", ("gravity_turn", pf), None, pf))
        else:
            k = draw(st.sampled_from(["kind", "gravity_turn"]))
            muts.append(("set", (k,), draw(NOT_A_TABLE), "<file>"))
    return muts


@settings(max_examples=200, **SETTINGS)
@given(muts=program_muts())
def test_pitch_program_file_mutations(muts, tmp_path):
    doc = copy.deepcopy(PROGRAM_DOC)
    applied = []
    for m in muts:
        if m[0] == "reverse":
            lst = _parent(doc, m[1] + (0,))
            if isinstance(lst, list) and len(lst) > 1:
                lst.reverse()
                applied.append(m)
        elif _apply(doc, m):
            applied.append(m)
    assume(applied)
    p = tmp_path / "program.json"
    p.write_text(json.dumps(doc), encoding="utf-8")
    try:
        g = GravityTurn.load(p)
    except ConfigError as exc:
        msg = str(exc)
        ok = any((n == "<file>" and str(p) in msg) or (n != "<file>" and n in msg and "guidance" in msg)
                 for _, _, _, n in applied)
        assert ok, f"{msg!r} names none of {[m[3] for m in applied]}"
        return
    g.save(tmp_path / "again.json")
    assert GravityTurn.load(tmp_path / "again.json") == g


# ================================================================== CLI
def _sub_options(cmd: str) -> list[str]:
    ap = build_parser()
    sub = next(a for a in ap._actions if a.__class__.__name__ == "_SubParsersAction")
    return list(sub.choices[cmd]._option_string_actions)


SIM_OPTIONS = _sub_options("simulate")


def _run_cli(capsys, argv: list[str]) -> tuple[Any, str, str]:
    capsys.readouterr()
    try:
        rc = main(argv)
    except SystemExit as e:  # argparse errors exit from inside parse_args
        rc = e.code
    out, err = capsys.readouterr()
    return rc, out, err


def _assert_usage_error(rc: Any, out: str, err: str) -> None:
    assert rc == 2, (rc, out[:200], err)
    assert err.startswith("lvctl") and err.endswith("\n") and err.count("\n") == 1, repr(err)
    assert "Traceback" not in err and out == ""


def _valid_euler(text: str) -> bool:
    parts = text.split(",")
    if len(parts) != 3:
        return False
    try:
        v = [float(p) for p in parts]
    except ValueError:
        return False
    return all(math.isfinite(x) for x in v) and abs(math.radians(v[1])) < math.pi / 2


def _valid_until(text: str) -> bool:
    try:
        parse_until(text)
    except ConfigError:
        return False
    return True


def _valid_seed(text: str) -> bool:
    try:
        return int(text) >= 0
    except ValueError:
        return False


def _valid_disturbances(text: str) -> bool:
    try:
        Disturbances.parse(text)
    except ConfigError:
        return False
    return True


def _valid_times(text: str) -> bool:
    try:
        ts = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        return False
    return bool(ts) and all(math.isfinite(t) and t >= 0 for t in ts)


def _valid_delay(text: str) -> bool:
    try:
        v = float(text)
    except ValueError:
        return False
    return math.isfinite(v) and 0 <= v <= 500


def _joined(elems: st.SearchStrategy, lo: int, hi: int) -> st.SearchStrategy:
    return st.lists(elems, min_size=lo, max_size=hi).map(lambda xs: ",".join(xs))


FLOAT_TEXT = st.one_of(st.floats().map(repr), st.sampled_from(["nan", "inf", "-inf", "1e400", "", " ", "x"]))
CLI_TEXT = st.text(max_size=25).filter(lambda s: "\x00" not in s)
EULER = st.one_of(CLI_TEXT, _joined(FLOAT_TEXT, 0, 5),
                  st.tuples(st.floats(allow_nan=False), st.floats(90.0, 1e308), st.floats(allow_nan=False)).map(
                      lambda v: f"{v[0]!r},{v[1] if v[0] > 0 else -v[1]!r},{v[2]!r}"))
UNTIL = st.one_of(CLI_TEXT, st.floats(max_value=0.0).map(repr), st.sampled_from(["nan", "inf", "-inf", "1e400", "Burnout",
                                                                                  "apogee ", "0", "-0"]))
SEED = st.one_of(CLI_TEXT, st.integers(max_value=-1).map(str), st.floats().map(repr))
DISTURB = st.one_of(CLI_TEXT, _joined(st.sampled_from(["aero", "thrust", "nozzle", "wind", "all", "none", "Aero",
                                                       "gust", "", "noise"]), 1, 4))
TIMES = st.one_of(CLI_TEXT, _joined(FLOAT_TEXT, 0, 4), _joined(st.floats(max_value=-1e-9).map(repr), 1, 3))
DELAY = st.one_of(CLI_TEXT, FLOAT_TEXT, st.floats(max_value=-1e-9).map(repr), st.floats(500.0001, 1e308).map(repr))


@pytest.fixture(scope="module")
def fake_path(tmp_path_factory):
    """A linear path file for the built-in vehicle (zeros: only read, never designed on)."""
    from launchctl.linear.linearize import LinearPath, LinearSlice

    sl = LinearSlice(np.zeros((15, 15)), np.zeros((15, 9)), np.zeros((10, 15)), np.zeros((10, 9)),
                     np.zeros(16), np.zeros(9), {"t_s": 5.0, "mach": 0.03, "dynamic_pressure_Pa": 46.0,
                                                 "airspeed_mps": 10.0, "M_alpha_per_s2": 0.0,
                                                 "thrust_N": 2.0e6, "J_s_kgm2": 1.0e7})
    p = tmp_path_factory.mktemp("cli") / "path.npz"
    LinearPath([sl], meta={"config_hash": load_vehicle().config_hash()}).save(p)
    return p


@settings(max_examples=40, **SETTINGS)
@given(option=st.sampled_from(["--euler0-deg", "--until", "--seed", "--disturbances"]), data=st.data())
def test_cli_simulate_bad_values(option, data, capsys):
    strategy, valid = {"--euler0-deg": (EULER, _valid_euler), "--until": (UNTIL, _valid_until),
                       "--seed": (SEED, _valid_seed), "--disturbances": (DISTURB, _valid_disturbances)}[option]
    value = data.draw(strategy)
    assume(not valid(value))
    _assert_usage_error(*_run_cli(capsys, ["simulate", f"{option}={value}"]))


@settings(max_examples=60, **SETTINGS)
@given(value=TIMES)
def test_cli_linearize_bad_times(value, capsys):
    assume(not _valid_times(value))
    _assert_usage_error(*_run_cli(capsys, ["linearize", f"--times={value}"]))


@settings(max_examples=60, **SETTINGS)
@given(value=DELAY)
def test_cli_design_bad_delay(value, capsys, fake_path, tmp_path):
    assume(not _valid_delay(value))
    out = tmp_path / "never.json"
    argv = ["design", "--controller", "pid", "--out", str(out), "--path", str(fake_path), f"--delay-ms={value}"]
    _assert_usage_error(*_run_cli(capsys, argv))
    assert not out.exists()


OPT_CHARS = st.text(alphabet="abcdefghijklmnopqrstuvwxyzABCXYZ0123456789-_", min_size=1, max_size=12)


@settings(max_examples=80, **SETTINGS)
@given(name=OPT_CHARS, value=st.one_of(st.none(), CLI_TEXT.filter(lambda s: "\n" not in s and "\r" not in s)),
       positional=st.booleans())
def test_cli_unknown_options_and_arguments(name, value, positional, capsys):
    if positional:
        arg = name.lstrip("-") or "x"
    else:
        arg = f"--{name}"
        assume(not any(o.startswith(arg) for o in SIM_OPTIONS))  # argparse accepts unique prefixes
        if value is not None:
            arg = f"{arg}={value}"
    _assert_usage_error(*_run_cli(capsys, ["simulate", arg]))


# ================================================================== bugs found (fixed)
HUGE = 10**400  # an integer beyond the float range: JSON and TOML parse it as a Python int


def _toml_with(key_line: str, new: str) -> str:
    text = TOML_BYTES.decode()
    assert key_line in text
    return text.replace(key_line, new, 1)


def _huge_vehicle(tmp_path: Path) -> None:
    shutil.copy(BASE / CSV_NAME, tmp_path / CSV_NAME)
    (tmp_path / "v.toml").write_text(_toml_with("fuel_mass_kg = 35262.0", "fuel_mass_kg = 1" + "0" * 400))
    load_vehicle(tmp_path / "v.toml")


def _huge_gains(where: str) -> None:
    doc = copy.deepcopy(GAINS_DOCS["pid"])
    if where == "t_s":
        doc["t_s"][2] = HUGE
    else:
        doc["loops"]["x"]["kp"][0] = HUGE
    gains_from_dict(doc)


def _huge_program(tmp_path: Path) -> None:
    doc = copy.deepcopy(PROGRAM_DOC)
    doc["gravity_turn"]["t_kick_s"] = HUGE
    (tmp_path / "p.json").write_text(json.dumps(doc))
    GravityTurn.load(tmp_path / "p.json")


_OVERFLOW = pytest.mark.xfail(strict=True, raises=OverflowError,
                              reason="check_number (config.py) does float(value) on an int beyond the float range "
                                     "and raises OverflowError; gains_from_dict and parse_dispersions call "
                                     "math.isfinite on the int, same OverflowError")


@pytest.mark.parametrize("case", [
    pytest.param(lambda tp: _huge_vehicle(tp), id="vehicle-toml"),
    pytest.param(lambda tp: MarginRequirements.from_dict({"gain_margin_min_dB": HUGE}), id="margin-req"),
    pytest.param(lambda tp: VerificationRequirements(max_lift_N=HUGE), id="verification-req"),
    pytest.param(lambda tp: parse_dispersions({"cd0": {"distribution": "normal", "sigma3": HUGE, "unit": "fraction"}}),
                 id="dispersions"),
    pytest.param(lambda tp: _huge_gains("t_s"), id="gains-t_s"),
    pytest.param(lambda tp: _huge_gains("kp"), id="gains-kp"),
    pytest.param(lambda tp: _huge_program(tp), id="pitch-program"),
])
def test_integer_beyond_float_range_is_a_config_error(case, tmp_path):
    with pytest.raises(ConfigError):
        case(tmp_path)


SUBNORMAL_KEYS = [("simulation", "step_s"), ("simulation", "output_rate_hz"), ("simulation", "controller_rate_hz"),
                  ("disturbances", "sample_rate_hz"), ("sensors", "gyro_rate_hz"), ("sensors", "attitude_rate_hz")]


@pytest.mark.parametrize("key", SUBNORMAL_KEYS, ids=[".".join(k) for k in SUBNORMAL_KEYS])
@pytest.mark.parametrize("value", [1e-320, 5e-324])
def test_subnormal_rate_or_step_is_a_config_error(key, value):
    raw = copy.deepcopy(RAW)
    raw[key[0]][key[1]] = value
    with pytest.raises(ConfigError, match=key[1]):
        vehicle_from_dict(raw, BASE)


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


_PARSER = pytest.mark.xfail(strict=True, raises=(RecursionError, ValueError),
                            reason="load_vehicle catches only UnicodeDecodeError/TOMLDecodeError and io.read_json "
                                   "only UnicodeDecodeError/JSONDecodeError: a deeply nested file escapes as "
                                   "RecursionError, an integer of more than 4300 digits as a plain ValueError "
                                   "(sys.get_int_max_str_digits)")


@pytest.mark.parametrize("case", [
    pytest.param(lambda tp: load_vehicle(_write(tp, "v.toml", "a = " + "[" * 3000 + "]" * 3000)), id="toml-nested"),
    pytest.param(lambda tp: load_vehicle(_write(tp, "v.toml", "a = 1" + "0" * 5000)), id="toml-5000-digits"),
    pytest.param(lambda tp: load_gains(_write(tp, "g.json", "[" * 100000 + "]" * 100000)), id="json-nested"),
    pytest.param(lambda tp: load_gains(_write(tp, "g.json", '{"kind": 1' + "0" * 5000 + "}")), id="json-5000-digits"),
    pytest.param(lambda tp: GravityTurn.load(_write(tp, "p.json", "[" * 100000 + "]" * 100000)), id="program-nested"),
])
def test_parser_limits_are_config_errors(case, tmp_path):
    with pytest.raises(ConfigError):
        case(tmp_path)


def test_aero_table_name_with_nul_is_a_config_error():
    raw = copy.deepcopy(RAW)
    raw["aero"]["table"] = "aero\x00.csv"
    with pytest.raises(ConfigError, match="aero.table"):
        vehicle_from_dict(raw, BASE)


def test_aero_csv_with_huge_cell_is_a_config_error(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text(CSV_TEXT + "1" * 200_000 + ",1,1,1,1\n")
    raw = copy.deepcopy(RAW)
    raw["aero"]["table"] = str(p)
    with pytest.raises(ConfigError, match="aero.table"):
        vehicle_from_dict(raw, BASE)


@pytest.mark.parametrize("inner", ["[]", "5", "null", "true"])
def test_margin_requirements_non_object_is_a_config_error(inner, tmp_path):
    p = _write(tmp_path, "r.json", '{"requirements": ' + inner + "}")
    with pytest.raises(ConfigError):
        MarginRequirements.load(p)


def test_verification_requirements_unknown_key_is_a_config_error():
    with pytest.raises(ConfigError, match="verification.max_alpha_rad"):
        VerificationRequirements.from_dict({"max_alpha_rad": 0.03})


def test_cli_output_rate_nan(capsys):
    _assert_usage_error(*_run_cli(capsys, ["simulate", "--output-rate-hz=nan", "--until=1"]))


def test_cli_output_rate_zero(capsys):
    _assert_usage_error(*_run_cli(capsys, ["simulate", "--output-rate-hz=0", "--until=1"]))


def test_cli_unknown_option_with_newline_is_one_line(capsys):
    _assert_usage_error(*_run_cli(capsys, ["simulate", "--bogus\nsecond line"]))


def test_loaded_gains_can_be_saved_again(tmp_path):
    doc = copy.deepcopy(GAINS_DOCS["pid"])
    doc["meta"] = {"note": float("nan")}
    with pytest.raises(ConfigError, match="gains.meta"):  # fixed: rejected when loaded
        gains_from_dict(doc)


def test_uniform_fraction_wider_than_one_is_rejected():
    try:
        parse_dispersions({"thrust_level": {"distribution": "uniform", "half_width": 1.5, "unit": "fraction"}})
    except ConfigError:
        return
    raise AssertionError("accepted a uniform fraction half-width of 1.5")

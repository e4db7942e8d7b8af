"""One requirements file for every command (issue 15).

A TOML file with up to three tables, each optional and each partial (a key it does not
give keeps its default):

``[margins]``
    the margin requirements of the design and of the margin analyses
    (:class:`launchctl.design.requirements.MarginRequirements`: ``gain_margin_min_dB``,
    ``phase_margin_min_deg``, ``delay_margin_min_s``, ``disk_alpha_min``, ...);
``[verification.nominal]``
    the still-air set of a nonlinear verification flight (``lvctl verify``;
    :class:`launchctl.verify.verification.VerificationRequirements`);
``[verification.dispersed]``
    the set of a dispersed flight in the dispersion table's winds (``lvctl montecarlo
    run``; :meth:`VerificationRequirements.dispersed`).

``lvctl design``, ``margins``, ``verify`` and ``montecarlo run`` take it as
``--requirements FILE``, each using its own table. ``launchctl/data/requirements/requirements.toml``
is the built-in sets written out (a test checks that it equals them); copy it to start.
A margin requirements JSON file (the older form, margins only) is still read.
"""

from __future__ import annotations

import tomllib
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from launchctl.errors import ConfigError

#: The shipped file: the built-in requirement sets.
DEFAULT_REQUIREMENTS = Path(__file__).resolve().parents[1] / "data" / "requirements" / "requirements.toml"


@dataclass(frozen=True)
class RequirementSets:
    """The three requirement sets of a requirements file, and where they came from."""

    margins: Any  # launchctl.design.requirements.MarginRequirements
    nominal: Any  # launchctl.verify.verification.VerificationRequirements (still air)
    dispersed: Any  # launchctl.verify.verification.VerificationRequirements (dispersed winds)
    source: str = "built-in"


def load_requirements(path: str | Path | None) -> RequirementSets:
    """Read a requirements file (None: the built-in sets).

    Parameters
    ----------
    path : str or pathlib.Path or None
        A TOML requirements file, an older ``.json`` margin requirements file (the
        verification sets then built-in), or None.

    Returns
    -------
    RequirementSets
        The margin, nominal and dispersed verification sets, and their source (the path,
        or ``"built-in"``).

    Raises
    ------
    ConfigError
        An unreadable or oversized file, TOML that does not parse, an unknown table or
        key, or a value that breaks its rule; the message names the file and the key.
    """
    from launchctl.design.requirements import MarginRequirements
    from launchctl.verify.verification import VerificationRequirements

    if path is None:
        return RequirementSets(MarginRequirements(), VerificationRequirements(), VerificationRequirements.dispersed())
    p = Path(path)
    if p.suffix.lower() == ".json":  # the older margin requirements file
        try:
            m = MarginRequirements.load(p)
        except ConfigError as exc:
            raise _named(exc, p) from None
        return RequirementSets(m, VerificationRequirements(), VerificationRequirements.dispersed(), str(p))
    from launchctl.io import read_input_bytes

    raw = read_input_bytes(p, "requirements file", 1 << 20)
    try:
        doc = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"requirements file {str(p)!r} is not valid TOML ({exc})") from None
    try:
        return _sets(doc, str(p))
    except ConfigError as exc:
        raise _named(exc, p) from None


def _named(exc: ConfigError, p: Path) -> ConfigError:
    return exc if str(p) in exc.message else ConfigError(f"requirements file {str(p)!r}: {exc.message}")


def _sets(doc: dict[str, Any], source: str) -> RequirementSets:
    from launchctl.design.requirements import MarginRequirements
    from launchctl.verify.verification import VerificationRequirements

    for k in doc:
        if k not in ("margins", "verification"):
            raise ConfigError(f"[{k}] is not a known table (known: [margins], [verification.nominal], "
                              "[verification.dispersed])")
    margins = doc.get("margins", {})
    ver = doc.get("verification", {})
    if not isinstance(margins, dict) or not isinstance(ver, dict):
        raise ConfigError("[margins] and [verification] must be tables")
    for k in ver:
        if k not in ("nominal", "dispersed"):
            raise ConfigError(f"[verification.{k}] is not a known table (known: nominal, dispersed)")
    m = MarginRequirements.from_dict({**asdict(MarginRequirements()), **margins})
    sets = {}
    for name, base in (("nominal", VerificationRequirements()), ("dispersed", VerificationRequirements.dispersed())):
        given = ver.get(name, {})
        if not isinstance(given, dict):
            raise ConfigError(f"[verification.{name}] must be a table")
        try:
            sets[name] = VerificationRequirements.from_dict({**asdict(base), **given})
        except ConfigError as exc:
            raise ConfigError(exc.message.replace("verification.", f"verification.{name}.", 1)) from None
    return RequirementSets(m, sets["nominal"], sets["dispersed"], source)


def requirements_toml(sets: RequirementSets | None = None) -> str:
    """A requirements file holding ``sets`` (default: the built-in ones), every key written.

    Parameters
    ----------
    sets : RequirementSets, optional
        The sets to write (None: :func:`load_requirements` of None).

    Returns
    -------
    str
        TOML text with the ``[margins]``, ``[verification.nominal]`` and
        ``[verification.dispersed]`` tables, every value as a float.
    """
    s = sets or load_requirements(None)

    def table(obj: Any) -> list[str]:
        return [f"{f.name} = {float(getattr(obj, f.name))!r}" for f in fields(obj)]

    return "\n".join([
        "# launchctl requirements file (lvctl design/margins/verify/montecarlo run --requirements FILE).",
        "# Every table and key is optional: a key left out keeps the built-in value written here.",
        "# Units are in the names (dB, deg, s, m, N, Pa); docs/cli.md, \"Requirements\".",
        "", "[margins]                 # the loop that flies, at every slice and break point", *table(s.margins),
        "", "[verification.nominal]    # a verification flight in still air (lvctl verify)", *table(s.nominal),
        "", "[verification.dispersed]  # a dispersed flight in the table's winds (lvctl montecarlo run)",
        *table(s.dispersed), ""])

"""A study folder as a workspace (``--study DIR``), and the vehicle check of every input file.

Every command takes ``--study DIR``. It then reads the folder's files for the inputs it
was not given explicitly, and writes its product where :func:`launchctl.apps.study.run_study`
puts it, so the commands chain without naming a file:

====================  ==========================================  =====================================
file in DIR           read by (when not given explicitly)         written by (``--study DIR``)
====================  ==========================================  =====================================
``vehicle.toml``      every command with ``--vehicle``            ``lvctl study`` (the resolved vehicle)
``requirements.toml`` every command with ``--requirements``       ``lvctl study`` (the sets it checked)
``pitch_program.json`` simulate (gravity turn), linearize, design, ``target``; ``design`` (its guidance
                      margins, verify, bending-filter, montecarlo gains set)
``linear_path.npz``   design, margins, bending-filter             ``linearize``; ``design`` (re-linearized)
``gains_<law>.json``  simulate, target, margins, verify,          ``design``
                      bending-filter, montecarlo run
``design/``                                                       ``design --controller both``
``margins/``                                                      ``margins``
``verification/``                                                 ``verify`` (recordings and JSON)
``montecarlo/``       report, replay (``campaign_<law>.sqlite``)  ``montecarlo run``; ``report``
====================  ==========================================  =====================================

Explicit options override the folder. An output that exists is replaced only with
``--force``, except the program and linear path that ``design`` refines (it reads them
and writes back its own, as ``lvctl study`` does).

Every input file records the configuration hash of the vehicle it was made for
(:meth:`launchctl.vehicle.config.Vehicle.config_hash`); :func:`check_made_for` refuses a file
made for another vehicle in one line naming the file and how to make it again. The
built-in program and gains were made for the built-in vehicle.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from launchctl.errors import ConfigError

VEHICLE_FILE = "vehicle.toml"
REQUIREMENTS_FILE = "requirements.toml"
PROGRAM_FILE = "pitch_program.json"
PATH_FILE = "linear_path.npz"
DESIGN_DIR = "design"
MARGINS_DIR = "margins"
VERIFICATION_DIR = "verification"
MONTECARLO_DIR = "montecarlo"
#: The option that lifts the vehicle check (a file flown or analysed off-design, on purpose).
ALLOW_MISMATCH_FLAG = "--allow-vehicle-mismatch"


def gains_file(law: str) -> str:
    """The gains of ``law`` in a study folder.

    Parameters
    ----------
    law : str
        A registered law's name (e.g. ``"pid"``).

    Returns
    -------
    str
        ``gains_<law>.json``, relative to the folder.
    """
    return f"gains_{law}.json"


def store_file(law: str) -> str:
    """The campaign store of ``law`` in a study folder.

    Parameters
    ----------
    law : str
        A registered law's name.

    Returns
    -------
    str
        ``montecarlo/campaign_<law>.sqlite``, relative to the folder.
    """
    return f"{MONTECARLO_DIR}/campaign_{law}.sqlite"


def mc_report_dir(law: str) -> str:
    """The campaign report folder of ``law`` in a study folder.

    Parameters
    ----------
    law : str
        A registered law's name.

    Returns
    -------
    str
        ``montecarlo/report_<law>``, relative to the folder.
    """
    return f"{MONTECARLO_DIR}/report_{law}"


def bending_filter_file(law: str) -> str:
    """The bending filters of ``law`` in a study folder.

    Parameters
    ----------
    law : str
        A registered law's name.

    Returns
    -------
    str
        ``bending_filter_<law>.json``, relative to the folder.
    """
    return f"bending_filter_{law}.json"


@dataclass
class Sources:
    """Where a command's inputs came from: ``{option dest: "--study DIR"}`` for each one read
    from the study folder (the messages name the file and say it came from the folder)."""

    study: Path | None = None
    from_study: dict[str, str] = field(default_factory=dict)

    def label(self, dest: str, flag: str, value: str | None, default: str) -> str:
        """How a message names an input: ``--gains FILE``, ``DIR/gains_pid.json (from --study
        DIR)`` or ``default`` (a built-in file).

        Parameters
        ----------
        dest : str
            The option's destination name (a key of ``from_study`` when read from the folder).
        flag : str
            The option as typed (e.g. ``--gains``).
        value : str or None
            The file used (None: the built-in one).
        default : str
            How to name the built-in file.

        Returns
        -------
        str
            ``default`` when ``value`` is None, ``"<value> (from --study DIR)"`` when it came
            from the folder, else ``"<flag> <value>"``.
        """
        if value is None:
            return default
        if dest in self.from_study:
            return f"{value} (from --study {self.study})"
        return f"{flag} {value}"


def study_folder(path: str, *, create: bool) -> Path:
    """The folder of ``--study``: an existing folder, or (``create``, for a command that writes
    into it) a new one in an existing folder.

    Parameters
    ----------
    path : str
        The folder given to ``--study``.
    create : bool
        Create the folder when it does not exist (its parent must exist).

    Returns
    -------
    pathlib.Path
        The folder.

    Raises
    ------
    ConfigError
        ``path`` is a file, does not exist (and not ``create``), or its parent does not
        exist.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ConfigError(f"--study {path} is not a folder")
    if not p.exists():
        if not create:
            raise ConfigError(f"--study {path} does not exist: make it with `lvctl study --out {path}`, or start "
                              f"it with `lvctl target --study {path}`")
        if not p.parent.is_dir() and str(p.parent) not in ("", "."):
            raise ConfigError(f"--study {path}: folder {str(p.parent)!r} does not exist")
        p.mkdir()
    return p


def check_made_for(file_hashes: Mapping[str, object], vehicle_hashes: Mapping[str, str], what: str, made: str,
                   regenerate: str, allow: bool) -> str | None:
    """Refuse an input file made for another vehicle.

    The file's ``design_hash`` is compared with the vehicle's
    (:meth:`~launchctl.vehicle.config.Vehicle.design_hash`: the sections a design depends on, so a
    windy or dispersed variant of the vehicle flies its gains); a file of an older
    launchctl that records only ``config_hash`` is compared on the whole configuration.

    Parameters
    ----------
    file_hashes
        ``{"config_hash": ..., "design_hash": ...}`` as the file records them (missing or
        empty: a hand-written file, not checked).
    vehicle_hashes
        This command's vehicle's :meth:`~launchctl.vehicle.config.Vehicle.hashes`.
    what
        How the message names the file (``--gains g.json``, ``the shipped PID gains``).
    made
        The verb: ``designed for``, ``targeted on``, ``linearized for``.
    regenerate
        How to make the file again for this vehicle (a command).
    allow
        ``--allow-vehicle-mismatch``: return a warning line instead of refusing.

    Returns
    -------
    str or None
        The warning line when ``allow`` and the hashes differ, else ``None``.

    Raises
    ------
    ConfigError
        The hashes differ and ``allow`` is false.
    """
    key = next((k for k in ("design_hash", "config_hash") if isinstance(file_hashes.get(k), str) and file_hashes[k]),
               None)
    if key is None or file_hashes[key] == vehicle_hashes[key]:
        return None
    h = file_hashes[key]
    kind = "design configuration" if key == "design_hash" else "configuration"
    msg = f"{what} was {made} vehicle {kind} {h}, not this vehicle's {vehicle_hashes[key]}"
    if allow:
        return f"warning: {msg} (used off-design: {ALLOW_MISMATCH_FLAG})"
    raise ConfigError(f"{msg}: {regenerate}, or pass {ALLOW_MISMATCH_FLAG} to use it off-design")


def check_inputs(checks: Mapping[str, tuple[Mapping[str, object], str, str]], vehicle_hashes: Mapping[str, str],
                 allow: bool) -> list[str]:
    """:func:`check_made_for` of several files: ``{what: (file_hashes, made, regenerate)}``;
    the warnings (``allow``) in order.

    Parameters
    ----------
    checks : mapping of str to (mapping, str, str)
        Per file name (as the message names it): the hashes it records, the verb and how
        to make it again (see :func:`check_made_for`).
    vehicle_hashes : mapping of str to str
        This command's vehicle's hashes.
    allow : bool
        ``--allow-vehicle-mismatch``: warn instead of refusing.

    Returns
    -------
    list of str
        The warning lines, in the order of ``checks`` (empty when all match).

    Raises
    ------
    ConfigError
        A file was made for another vehicle and ``allow`` is false.
    """
    out = []
    for what, (h, made, regen) in checks.items():
        w = check_made_for(h, vehicle_hashes, what, made, regen, allow)
        if w:
            out.append(w)
    return out

"""Numbers and tables as the terminal prints them: three significant figures, units in the headers.

One helper for every table and key/value printout of ``lvctl`` (the ``--json`` outputs keep
full precision; this module only formats text). It imports nothing beyond the standard
library, so that importing it costs nothing at start-up.

The number rule, :func:`sig`:

* a float is rounded to ``digits`` significant figures (3 by default) and keeps them, trailing
  zeros included: ``1.0014`` is ``1.00``, ``0.098374`` is ``0.0984``, ``-2.5`` is ``-2.50``;
* plain notation when the rounded magnitude is in ``[1e-3, 1e6)``, scientific otherwise:
  ``123456.0`` is ``123000``, ``1234567.0`` is ``1.23e+06``, ``0.000123`` is ``1.23e-04`` (in plain
  notation the zeros left of the decimal point of a large number are place holders, not
  significant figures: ``123000`` is 123456 to 3 s.f.);
* zero is ``0`` (``-0.0`` too: the sign of a zero is not information); ``nan``, ``inf``, ``-inf``
  are spelled out; ``None`` is ``n/a``;
* an integer (a count, an index, a seed) is printed whole, never rounded: ``12313`` stays
  ``12313``; a bool is ``True`` or ``False``; a string is printed as it is.

A key/value printout (``lvctl simulate``, ``design``, ``target``), :func:`key_value_text`: the
value by :func:`sig` and the unit the key's suffix names (``max_alpha_deg  1.08 deg``,
:data:`UNIT_SUFFIXES`); the keys of :data:`KEY_RESOLUTION` (altitudes, flight-path angles, checked
against a 1 km and a 0.2 deg burnout tolerance) keep the figures that show a metre and 0.01 deg
(``burnout_altitude_m  120003 m``, not ``120000 m``).

A requirement's value against its limit, :func:`pair`: both at 3 s.f. (the limit without
trailing zeros: a limit is a number as written, ``60``, ``0.001``), with more figures for both
when 3 would show a failing value equal to its limit (``60.0004 deg < 60 deg``, never
``60.0 deg < 60 deg``).

:class:`Table`: columns with a name and a unit, the header ``name [unit]`` (never cut), each
column as wide as its widest cell, numbers right-aligned.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from numbers import Integral, Real
from typing import Any

__all__ = ["KEY_RESOLUTION", "UNIT_SUFFIXES", "Column", "Table", "complex_text", "digits_for", "key_value_text", "pair",
           "sig", "sig_vs", "signed", "unit_of_key", "with_unit"]

#: Plain notation for rounded magnitudes in [PLAIN_MIN, PLAIN_MAX); scientific outside.
PLAIN_MIN = 1e-3
PLAIN_MAX = 1e6
_MAX_DIGITS = 17  # a float has at most 17 significant decimal figures


def _is_number(v: Any) -> bool:
    return isinstance(v, Real) and not isinstance(v, bool)


def sig(value: Any, digits: int = 3, *, trim: bool = False) -> str:
    """``value`` to ``digits`` significant figures (the module's rule; ``trim``: drop the
    trailing zeros of the fraction, for a number as written such as a limit).

    Parameters
    ----------
    value : object
        A number (float rounded, integer whole), a bool, a string (as it is) or None.
    digits : int, default 3
        Significant figures of a float (clipped to 1..17).
    trim : bool, default False
        Drop the trailing zeros of the fraction.

    Returns
    -------
    str
        The text of ``value`` (``"n/a"`` for None; ``nan``, ``inf``, ``-inf`` spelled out).
    """
    if value is None:
        return "n/a"
    if isinstance(value, bool) or isinstance(value, str):
        return str(value)
    if isinstance(value, Integral):
        return str(int(value))
    if not isinstance(value, Real):
        return str(value)
    v = float(value)
    if math.isnan(v):
        return "nan"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if v == 0.0:
        return "0"
    d = max(1, min(int(digits), _MAX_DIGITS))
    mant, exp_text = f"{v:.{d - 1}e}".split("e")
    exp = int(exp_text)  # the exponent after rounding (999.96 -> 1.00e+03)
    if PLAIN_MIN <= abs(float(f"{mant}e{exp}")) < PLAIN_MAX:
        decimals = max(0, d - 1 - exp)
        out = f"{float(f'{mant}e{exp}'):.{decimals}f}"
        if trim and "." in out:
            out = out.rstrip("0").rstrip(".")
        return out
    if trim and "." in mant:
        mant = mant.rstrip("0").rstrip(".")
    return f"{mant}e{exp_text[0]}{abs(exp):02d}"


def _same(a: str, b: str) -> bool:
    try:
        return float(a) == float(b)
    except ValueError:
        return a == b


def pair(value: Any, limit: Any, digits: int = 3) -> tuple[str, str]:
    """``(value, limit)`` as text: ``digits`` significant figures (the limit trimmed, see
    :func:`sig`), more for both until different numbers look different (an integer stays
    whole).

    Parameters
    ----------
    value, limit : object
        The value and its limit (numbers, or anything :func:`sig` prints).
    digits : int, default 3
        Least significant figures of both.

    Returns
    -------
    tuple of str
        ``(value text, limit text)``.
    """
    def fmt(d: int) -> tuple[str, str]:
        return sig(value, d), sig(limit, d, trim=True)

    vs, ls = fmt(digits)
    if not (_is_number(value) and _is_number(limit)):
        return vs, ls
    v, lim = float(value), float(limit)
    d = digits
    while d < _MAX_DIGITS and v != lim and math.isfinite(v) and math.isfinite(lim) and _same(vs, ls):
        d += 1
        vs, ls = fmt(d)
    return vs, ls


def sig_vs(value: Any, other: Any, digits: int = 3) -> str:
    """``value`` to ``digits`` significant figures, more if needed to look different from
    ``other`` (a ratio against 1, a probability against its goal: ``1.0014`` against 1 is
    ``1.001``, not ``1.00``).

    Parameters
    ----------
    value, other : object
        The number printed, and the number it must not look equal to.
    digits : int, default 3
        Least significant figures.

    Returns
    -------
    str
        The text of ``value``.
    """
    return pair(value, other, digits)[0]


def signed(value: Any, digits: int = 3) -> str:
    """:func:`sig` with its sign always written (``+0.150``, ``-25.0``; zero is ``0``).

    Parameters
    ----------
    value : object
        The number (anything else is printed by :func:`sig` without a sign).
    digits : int, default 3
        Significant figures.

    Returns
    -------
    str
        The signed text of ``value``.
    """
    text = sig(value, digits)
    return text if text[:1] in "+-" or not _is_number(value) or float(value) == 0 or text == "nan" else "+" + text


def complex_text(re: float, im: float, digits: int = 3, *, tiny: float = 1e-9) -> str:
    """A complex number (a pole) as ``+0.150+0.112j``, or ``-25.0`` when ``|im| <= tiny``.

    Parameters
    ----------
    re, im : float
        Real and imaginary parts.
    digits : int, default 3
        Significant figures of each part.
    tiny : float, default 1e-9
        Largest ``|im|`` printed as a real number.

    Returns
    -------
    str
        The text of the number, both parts signed.
    """
    re, im = float(re), float(im)
    if abs(im) <= tiny:
        return signed(re, digits)
    return f"{signed(re, digits)}{signed(im, digits)}j"


#: Unit suffixes of key names (``max_alpha_deg``), longest first: the suffix, the unit printed.
UNIT_SUFFIXES: tuple[tuple[str, str], ...] = (
    ("_Pa_deg", "Pa deg"), ("_rad_s", "rad/s"), ("_per_s2", "1/s^2"), ("_per_s", "1/s"), ("_kgm2", "kg m^2"),
    ("_mps", "m/s"), ("_degps", "deg/s"), ("_deg", "deg"), ("_rad", "rad"), ("_km", "km"), ("_kg", "kg"), ("_kN", "kN"),
    ("_Pa", "Pa"), ("_dB", "dB"), ("_Hz", "Hz"), ("_ms", "ms"), ("_pct", "%"), ("_m", "m"), ("_s", "s"),
    ("_N", "N"),
)


def unit_of_key(key: str) -> str:
    """The unit a key's suffix names (``max_lift_N`` -> ``N``, ``max_qalpha_Pa_deg`` ->
    ``Pa deg``, ``burnout_speed_mps`` -> ``m/s``), ``""`` for none.

    Parameters
    ----------
    key : str
        A key name ending in one of :data:`UNIT_SUFFIXES` (or not).

    Returns
    -------
    str
        The unit as printed, ``""`` when the key names none.
    """
    for suffix, unit in UNIT_SUFFIXES:
        if key.endswith(suffix) and len(key) > len(suffix):
            return unit
    return ""


def with_unit(value: Any, unit: str, digits: int = 3) -> str:
    """``sig(value)`` followed by the unit when the value is a number (``1.23 deg``).

    Parameters
    ----------
    value : object
        The value (see :func:`sig`).
    unit : str
        The unit printed after a number; ``""`` for none.
    digits : int, default 3
        Significant figures.

    Returns
    -------
    str
        The text of the value, with its unit.
    """
    text = sig(value, digits)
    return f"{text} {unit}" if unit and _is_number(value) else text


def digits_for(value: Any, resolution: float, digits: int = 3) -> int:
    """The significant figures that show ``value`` to ``resolution`` (at least ``digits``):
    155670 m to the metre is 6.

    Parameters
    ----------
    value : object
        The number (anything not a finite nonzero number gets ``digits``).
    resolution : float
        The smallest step to show, in the unit of ``value``.
    digits : int, default 3
        Least significant figures.

    Returns
    -------
    int
        Significant figures, between ``digits`` and 17.
    """
    try:
        v = abs(float(value))
    except (TypeError, ValueError):
        return digits
    if not (math.isfinite(v) and v > 0 and resolution > 0):
        return digits
    return max(digits, min(_MAX_DIGITS, math.floor(math.log10(v)) - math.floor(math.log10(resolution)) + 1))


#: Keys (by suffix) whose values are checked against a tolerance finer than 3 significant figures
#: show: the burnout altitude (+- 1 km at 120 km and more) and flight-path angle (+- 0.2 deg at 20
#: deg and more); they are printed to the metre and to 0.01 deg.
KEY_RESOLUTION: tuple[tuple[str, float], ...] = (("altitude_m", 1.0), ("flight_path_angle_deg", 0.01))


def key_value_text(key: str, value: Any, digits: int = 3) -> str:
    """A value of a key/value printout: :func:`sig` with the unit the key's suffix names
    (:func:`unit_of_key`), the figures of :data:`KEY_RESOLUTION` for the keys it names; a
    value that is not a number (a string, a list) as it is.

    Parameters
    ----------
    key : str
        The key (its suffix names the unit).
    value : object
        The value printed.
    digits : int, default 3
        Least significant figures.

    Returns
    -------
    str
        The text of the value, with its unit.
    """
    if value is not None and not isinstance(value, Real):
        return str(value)
    for suffix, res in KEY_RESOLUTION:
        if key.endswith(suffix):
            digits = digits_for(value, res, digits)
            break
    return with_unit(value, unit_of_key(key), digits)


@dataclass(frozen=True)
class Column:
    """A column: ``name``, ``unit`` (``""`` for none), the significant figures of its numbers,
    the alignment (``">"`` right, ``"<"`` left, ``None``: right when a cell is a number)."""

    name: str
    unit: str = ""
    digits: int = 3
    align: str | None = None

    @property
    def header(self) -> str:
        return f"{self.name} [{self.unit}]" if self.unit else self.name


class Table:
    """A text table: ``Table([Column("t", "s"), Column("Mach"), ...])``, :meth:`add_row` per
    row (numbers are formatted by :func:`sig` with the column's digits; a string is a cell as
    it is), :meth:`add_line` for a free line under the last row, :meth:`render` the text.

    ``columns`` may also be ``(name, unit)`` tuples or names; ``indent`` starts every line,
    ``gap`` separates the columns.
    """

    def __init__(self, columns: Iterable[Column | tuple[str, str] | str], *, indent: str = "", gap: str = "  ") -> None:
        cols: list[Column] = []
        for c in columns:
            if isinstance(c, Column):
                cols.append(c)
            elif isinstance(c, str):
                cols.append(Column(c))
            else:
                cols.append(Column(*c))
        self.columns = cols
        self.indent = indent
        self.gap = gap
        self._rows: list[tuple[list[Any], list[str]]] = []  # cells, lines under the row
        self._head_lines: list[str] = []

    def add_row(self, cells: Sequence[Any]) -> Table:
        """Add a row.

        Parameters
        ----------
        cells : sequence
            One cell per column: a number (formatted by :func:`sig` with the column's
            digits) or a string (as it is).

        Returns
        -------
        Table
            This table, to chain calls.

        Raises
        ------
        ValueError
            The row does not have one cell per column.
        """
        if len(cells) != len(self.columns):
            raise ValueError(f"a row of {len(self.columns)} columns has {len(cells)} cells")
        self._rows.append((list(cells), []))
        return self

    def add_line(self, text: str) -> Table:
        """A line of text under the last row (under the header before any row), indented to
        the second column.

        Parameters
        ----------
        text : str
            The line.

        Returns
        -------
        Table
            This table, to chain calls.
        """
        (self._rows[-1][1] if self._rows else self._head_lines).append(text)
        return self

    def _text(self, cell: Any, col: Column) -> str:
        return sig(cell, col.digits)

    def render(self) -> str:
        """The table as text.

        Returns
        -------
        str
            The header line, then each row and its free lines, joined by newlines (no final one).
        """
        texts = [[self._text(c, col) for c, col in zip(cells, self.columns, strict=True)] for cells, _ in self._rows]
        widths = [max([len(col.header), *(len(r[j]) for r in texts)]) for j, col in enumerate(self.columns)]
        aligns = []
        for j, col in enumerate(self.columns):
            numeric = any(_is_number(cells[j]) for cells, _ in self._rows)
            aligns.append(col.align or (">" if numeric else "<"))

        def line(cells: Sequence[str]) -> str:
            parts = [f"{c:{a}{w}}" for c, a, w in zip(cells, aligns, widths, strict=True)]
            return (self.indent + self.gap.join(parts)).rstrip()

        under = self.indent + " " * (widths[0] + len(self.gap)) if len(widths) > 1 else self.indent
        out = [line([col.header for col in self.columns])]
        out += [under + t for t in self._head_lines]
        for (_, extra), t in zip(self._rows, texts, strict=True):
            out.append(line(t))
            out += [under + e for e in extra]
        return "\n".join(out)

    def __str__(self) -> str:
        return self.render()

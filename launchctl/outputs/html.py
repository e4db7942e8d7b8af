"""HTML and Markdown helpers of the reports (one implementation: the margin report and the
Monte Carlo report draw their tables and escape user text with these)."""

from __future__ import annotations

import html
from collections.abc import Sequence
from typing import Any

#: The reports' style sheet.
REPORT_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:1.5em auto;
max-width:1500px;padding:0 1em;color:#1d1d1d;line-height:1.4}
h1{font-size:1.6em}h2{border-bottom:2px solid #ccc;padding-bottom:.2em;margin-top:1.8em}
table{border-collapse:collapse;margin:.6em 0;font-size:.86em}
th,td{border:1px solid #bbb;padding:.2em .45em;text-align:right}
th{background:#eee;position:sticky;top:0}
td.l,th.l{text-align:left}
td.ok{background:#d8f0dc}td.fail{background:#f6c9cd;font-weight:bold}
.verdict{padding:.6em 1em;border-radius:6px;margin:.4em 0;font-size:1.08em}
.verdict.ok{background:#d8f0dc;border:1px solid #3c9a4e}
.verdict.fail{background:#f6c9cd;border:1px solid #b3261e}
.small{font-size:.8em;color:#444}
figure{margin:1em 0}figure img{max-width:100%;border:1px solid #ddd}
figcaption{font-size:.85em;color:#333}
.scroll{overflow-x:auto}
dl dt{font-weight:bold;margin-top:.5em}
"""



def escape(s: Any) -> str:
    """``s`` as HTML text (``& < > " '`` as entities).

    Parameters
    ----------
    s : object
        Any value (its ``str``).

    Returns
    -------
    str
        The escaped text.
    """
    return html.escape(str(s))


def cell(val: str, ok: bool | None, *, left: bool = False) -> str:
    """One ``<td>`` with the pass/fail colour of ``ok`` (None: none); ``left``-aligned.

    Parameters
    ----------
    val : str
        The cell's text (escaped here).
    ok : bool or None
        True: the pass colour (class ``ok``); False: the fail colour (``fail``); None: none.
    left : bool, default False
        Left-align the cell (class ``l``).

    Returns
    -------
    str
        The ``<td>`` element.
    """
    cls = [] if ok is None else ["ok" if ok else "fail"]
    if left:
        cls.append("l")
    c = f' class="{" ".join(cls)}"' if cls else ""
    return f"<td{c}>{escape(val)}</td>"


def html_table(hdr: Sequence[str], rows: Sequence[Sequence[tuple[str, bool | None]]], n_left: int = 1) -> str:
    """A scrolling HTML table: header ``hdr``, rows of ``(text, ok)`` cells, the first
    ``n_left`` columns left-aligned.

    Parameters
    ----------
    hdr : sequence of str
        The column headers (escaped here).
    rows : sequence of sequence of (str, bool or None)
        Per row, per column, the text and its pass/fail state (see :func:`cell`).
    n_left : int, default 1
        Number of leading columns aligned left.

    Returns
    -------
    str
        The table in a ``<div class="scroll">``, on one line.
    """
    out = ['<div class="scroll"><table><thead><tr>']
    left = ' class="l"'
    out += [f"<th{left if k < n_left else ''}>{escape(h)}</th>" for k, h in enumerate(hdr)]
    out.append("</tr></thead><tbody>")
    for row in rows:
        out.append("<tr>" + "".join(cell(v, ok, left=k < n_left) for k, (v, ok) in enumerate(row)) + "</tr>")
    out.append("</tbody></table></div>")
    return "".join(out)


#: Characters with a meaning in Markdown text, backslash-escaped by :func:`md_escape`.
MD_SPECIAL = "\\`*_[]|#!~"


def md_escape(text: str) -> str:
    """User text (a vehicle name) for a Markdown document: HTML-significant characters
    (``& < > " '``) as entities, so that a viewer that renders inline HTML shows
    ``<script>`` instead of running it, and Markdown punctuation backslash-escaped; line
    breaks become spaces (one paragraph).

    Parameters
    ----------
    text : str
        The user text (any value: its ``str``).

    Returns
    -------
    str
        The escaped one-line text.
    """
    t = "".join("\\" + ch if ch in MD_SPECIAL else ch for ch in " ".join(str(text).split()))
    return html.escape(t, quote=True)


def md_table(hdr: Sequence[str], rows: Sequence[Sequence[tuple[str, bool | None]]]) -> str:
    """A Markdown table: header ``hdr``, rows of ``(text, ok)`` cells (a failing cell in bold).

    Parameters
    ----------
    hdr : sequence of str
        The column headers.
    rows : sequence of sequence of (str, bool or None)
        Per row, per column, the text and its pass/fail state; a cell with ``ok`` False
        reads ``**text FAIL**``. Only ``|`` is escaped in headers and cells.

    Returns
    -------
    str
        The table's lines joined by newlines (no final one).
    """

    def md_cell(v: str, ok: bool | None) -> str:
        v = v.replace("|", "\\|")
        return f"**{v} FAIL**" if ok is False else v

    lines = ["| " + " | ".join(h.replace("|", "\\|") for h in hdr) + " |",
             "|" + "|".join("---" for _ in hdr) + "|"]
    lines += ["| " + " | ".join(md_cell(v, ok) for v, ok in row) + " |" for row in rows]
    return "\n".join(lines)

"""Self-contained HTML reports.

One file that a chassis engineer can mail to a colleague: inline CSS, every
PNG embedded as a ``data:image/png;base64`` URI, no script, no external
resource.  :func:`html_document` renders a title and a list of sections;
each section is a title and a list of blocks:

- ``str`` or :class:`Paragraph`: a paragraph (text, HTML-escaped);
- :class:`Table`: columns, rows (numbers formatted), optional caption,
  per-column formats and flagged (highlighted) rows;
- :class:`Image`: a PNG file path, PNG bytes or a matplotlib ``Figure``,
  with a caption;
- :class:`Note`: a coloured box (``info``, ``warning``, ``unavailable``,
  ``error``);
- :class:`Preformatted`: monospaced text (a text table, a command line);
- :class:`Raw`: trusted HTML, inserted as is.

A section can also be a plain dict ``{"title": ..., "blocks": [...]}``.

Example (a study command writing its own report)::

    from orchestrator.report.html import Image, Section, Table, html_document, write_html

    rows = [[c["unbalance_g"], c["peak_speed_kmh"], c["peak_frequency_hz"]] for c in cases]
    sec = Section("Run-up", [Table(["unbalance [g]", "peak speed [km/h]", "f [Hz]"], rows),
                             Image("out/runup/campbell.png", "speed-frequency contour")])
    write_html("out/runup/runup.html", html_document("Run-up study", [sec]))

:func:`write_html` writes atomically (temporary file in the target folder,
then ``os.replace``).
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import io
import math
import os
import re
from dataclasses import dataclass, field

__all__ = ["Paragraph", "Table", "Image", "Note", "Preformatted", "Raw", "Section",
           "unavailable", "html_document", "write_html", "png_data_uri", "format_value",
           "CSS"]


# ------------------------------------------------------------------ blocks
@dataclass
class Paragraph:
    text: str


@dataclass
class Table:
    """A table.  ``formats``: per column a format spec (``".2f"``), a callable
    or None (default :func:`format_value`).  ``flags``: per row True to
    highlight it (e.g. an unstable mode)."""

    columns: list
    rows: list
    caption: str = ""
    formats: list = None
    flags: list = None


@dataclass
class Image:
    """A PNG: a file path, PNG bytes or a matplotlib ``Figure``."""

    png: object
    caption: str = ""
    alt: str = ""
    width: str = ""  # CSS width, e.g. "60%"; default: the page width


@dataclass
class Note:
    text: str
    kind: str = "info"  # info | warning | unavailable | error


@dataclass
class Preformatted:
    text: str


@dataclass
class Raw:
    html: str


@dataclass
class Section:
    """A report section.  ``status``: ``"ok"``, ``"unavailable"`` (not run:
    a missing module or option, said in the note) or ``"failed"`` (raised)."""

    title: str
    blocks: list = field(default_factory=list)
    status: str = "ok"
    anchor: str = ""
    subtitle: str = ""


def unavailable(title, reason, failed=False):
    """A section saying why it is not there: ``not available: <reason>``."""
    return Section(title, [Note(f"not available: {reason}",
                                "error" if failed else "unavailable")],
                   status="failed" if failed else "unavailable")


# -------------------------------------------------------------- rendering
CSS = """
body{font-family:-apple-system,"Segoe UI",Helvetica,Arial,sans-serif;color:#1d232a;
 max-width:1180px;margin:0 auto;padding:1.2em 2em 4em;line-height:1.45;background:#fff}
h1{font-size:1.7em;margin:.2em 0 .1em;border-bottom:3px solid #2b5d8a;padding-bottom:.2em}
h2{font-size:1.35em;margin-top:2.2em;border-bottom:1px solid #c8d2dc;padding-bottom:.15em;
 color:#2b5d8a}
h2 .status{font-size:.65em;font-weight:normal;margin-left:.6em;padding:.1em .5em;
 border-radius:3px;vertical-align:middle}
h2 .status.unavailable{background:#fff3cd;color:#7a5b00}
h2 .status.failed{background:#f8d7da;color:#842029}
.subtitle{color:#55616d;margin:.1em 0 1em}
.meta{border-collapse:collapse;font-size:.9em;margin:.6em 0 1.2em}
.meta td{padding:.1em 1.2em .1em 0;vertical-align:top}
.meta td:first-child{color:#55616d;white-space:nowrap}
nav.toc{background:#f4f7fa;border:1px solid #dde4ea;padding:.5em 1.2em;display:inline-block;
 border-radius:4px}
nav.toc ol{margin:.3em 0;padding-left:1.4em}
table.data{border-collapse:collapse;font-size:.86em;margin:.6em 0 1.2em;
 font-variant-numeric:tabular-nums}
table.data caption{caption-side:top;text-align:left;font-weight:600;padding:.3em 0;
 color:#33404c}
table.data th{background:#e8eef3;text-align:left;padding:.25em .6em;
 border-bottom:2px solid #b8c4cf;white-space:nowrap}
table.data td{padding:.2em .6em;border-bottom:1px solid #e3e8ec;white-space:nowrap}
table.data td.num{text-align:right}
table.data tr.flag td{background:#fbe3e4;color:#8a1c24;font-weight:600}
figure{margin:1em 0 1.6em}
figure img{max-width:100%;height:auto;border:1px solid #e3e8ec}
figcaption{font-size:.88em;color:#44505c;margin-top:.3em}
.note{padding:.5em .9em;border-radius:4px;margin:.7em 0;border-left:5px solid}
.note.info{background:#eef5fb;border-color:#2b5d8a}
.note.warning{background:#fff3cd;border-color:#d4a017}
.note.unavailable{background:#fff3cd;border-color:#d4a017}
.note.error{background:#f8d7da;border-color:#c0392b}
pre{background:#f6f8fa;border:1px solid #e3e8ec;padding:.6em .8em;font-size:.8em;
 overflow-x:auto}
footer{margin-top:3em;font-size:.8em;color:#6b7782;border-top:1px solid #dde4ea;
 padding-top:.5em}
@media print{body{max-width:none;padding:0}h2{page-break-after:avoid}
 figure,table.data{page-break-inside:avoid}nav.toc{display:none}}
"""


def format_value(x):
    """Table-cell text of a value: floats to 4 significant digits (NaN and
    None as an en dash), bools as yes/no, sequences joined."""
    if x is None:
        return "\u2013"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if hasattr(x, "item") and getattr(x, "ndim", 1) == 0:  # numpy scalar
        x = x.item()
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if not math.isfinite(x):
            return "\u2013" if math.isnan(x) else ("\u221e" if x > 0 else "-\u221e")
        if x == 0:
            return "0"
        text = f"{x:.4g}"
        if "e" not in text:
            return text
        if 1e3 <= abs(x) < 1e7:  # 29770, not 2.977e+04
            return f"{x:.0f}"
        return f"{x:.3e}"
    if isinstance(x, (list, tuple)):
        return ", ".join(format_value(v) for v in x)
    return str(x)


def _cell(x, fmt):
    if fmt is None:
        return format_value(x)
    if callable(fmt):
        return str(fmt(x))
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return format_value(x)
    try:
        return format(x, fmt)
    except (TypeError, ValueError):
        return format_value(x)


def _is_num(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) or \
        (hasattr(x, "dtype") and getattr(x, "ndim", 1) == 0)


def png_data_uri(png):
    """``data:image/png;base64,...`` of a PNG file path, PNG bytes or a
    matplotlib Figure."""
    if isinstance(png, (bytes, bytearray)):
        data = bytes(png)
    elif hasattr(png, "savefig"):
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        if png.canvas is None or not hasattr(png.canvas, "print_png"):
            FigureCanvasAgg(png)
        buf = io.BytesIO()
        png.savefig(buf, format="png", dpi=100)
        data = buf.getvalue()
    else:
        with open(os.fspath(png), "rb") as f:
            data = f.read()
    if not data.startswith(b"\x89PNG\r\n\x1a\n"):
        raise ValueError(f"{png!r}: not a PNG image")
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def _esc(text):
    return html.escape(str(text), quote=True)


def _render_block(b):
    if isinstance(b, str):
        b = Paragraph(b)
    if isinstance(b, Paragraph):
        return f"<p>{_esc(b.text)}</p>"
    if isinstance(b, Note):
        kind = b.kind if b.kind in ("info", "warning", "unavailable", "error") else "info"
        return f'<div class="note {kind}">{_esc(b.text)}</div>'
    if isinstance(b, Preformatted):
        return f"<pre>{_esc(b.text)}</pre>"
    if isinstance(b, Raw):
        return b.html
    if isinstance(b, Image):
        uri = png_data_uri(b.png)
        style = f' style="width:{_esc(b.width)}"' if b.width else ""
        alt = _esc(b.alt or b.caption or "figure")
        cap = f"<figcaption>{_esc(b.caption)}</figcaption>" if b.caption else ""
        return f'<figure><img src="{uri}" alt="{alt}"{style}>{cap}</figure>'
    if isinstance(b, Table):
        n = len(b.columns)
        fmts = list(b.formats or []) + [None] * n
        out = ['<table class="data">']
        if b.caption:
            out.append(f"<caption>{_esc(b.caption)}</caption>")
        out.append("<thead><tr>" + "".join(f"<th>{_esc(c)}</th>" for c in b.columns)
                   + "</tr></thead><tbody>")
        flags = list(b.flags or [])
        for i, row in enumerate(b.rows):
            cls = ' class="flag"' if i < len(flags) and flags[i] else ""
            cells = []
            for j, x in enumerate(row):
                num = ' class="num"' if _is_num(x) else ""
                cells.append(f"<td{num}>{_esc(_cell(x, fmts[j]))}</td>")
            out.append(f"<tr{cls}>" + "".join(cells) + "</tr>")
        out.append("</tbody></table>")
        return "".join(out)
    if isinstance(b, (list, tuple)):
        return "\n".join(_render_block(x) for x in b)
    raise TypeError(f"unknown report block {type(b).__name__}: allowed str, Paragraph, "
                    "Table, Image, Note, Preformatted, Raw")


def _as_section(s):
    if isinstance(s, Section):
        return s
    if isinstance(s, dict):
        return Section(s["title"], list(s.get("blocks", [])), s.get("status", "ok"),
                       s.get("anchor", ""), s.get("subtitle", ""))
    raise TypeError(f"unknown report section {type(s).__name__}: allowed Section or dict")


def _slug(text, used):
    base = re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "section"
    slug, k = base, 2
    while slug in used:
        slug, k = f"{base}-{k}", k + 1
    used.add(slug)
    return slug


def html_document(title, sections, subtitle="", meta=None, toc=True, footer=None):
    """The complete HTML text of a self-contained report.

    Parameters
    ----------
    title : str
        Document title (``<title>`` and ``<h1>``).
    sections : list of Section or dict
        The sections in order (see the module docstring for the blocks).
    subtitle : str
        A line under the title.
    meta : dict or list of (key, value), optional
        A small key/value table under the title (vehicle, date, settings).
    toc : bool
        A table of contents when there are two sections or more.
    footer : str, optional
        Footer text (default: generator and time stamp).
    """
    secs = [_as_section(s) for s in sections]
    used = set()
    for s in secs:
        s.anchor = _slug(s.anchor or s.title, used)
    parts = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
             '<meta name="viewport" content="width=device-width, initial-scale=1">',
             f"<title>{_esc(title)}</title>", f"<style>{CSS}</style>", "</head>", "<body>",
             f"<h1>{_esc(title)}</h1>"]
    if subtitle:
        parts.append(f'<p class="subtitle">{_esc(subtitle)}</p>')
    if meta:
        items = meta.items() if isinstance(meta, dict) else meta
        parts.append('<table class="meta">' + "".join(
            f"<tr><td>{_esc(k)}</td><td>{_esc(format_value(v))}</td></tr>" for k, v in items)
            + "</table>")
    if toc and len(secs) > 1:
        items = []
        for s in secs:
            mark = {"unavailable": " (not available)", "failed": " (failed)"}.get(s.status, "")
            items.append(f'<li><a href="#{s.anchor}">{_esc(s.title)}</a>{_esc(mark)}</li>')
        parts.append('<nav class="toc"><strong>Contents</strong><ol>' + "".join(items)
                     + "</ol></nav>")
    for s in secs:
        badge = ""
        if s.status in ("unavailable", "failed"):
            word = "not available" if s.status == "unavailable" else "failed"
            badge = f' <span class="status {s.status}">{word}</span>'
        parts.append(f'<section id="{s.anchor}"><h2>{_esc(s.title)}{badge}</h2>')
        if s.subtitle:
            parts.append(f'<p class="subtitle">{_esc(s.subtitle)}</p>')
        parts.extend(_render_block(b) for b in s.blocks)
        parts.append("</section>")
    if footer is None:
        stamp = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
        footer = f"generated by shimmy-cosim on {stamp}"
    parts.append(f"<footer>{_esc(footer)}</footer>")
    parts += ["</body>", "</html>", ""]
    return "\n".join(parts)


def write_html(path, text):
    """Write ``text`` to ``path`` atomically (UTF-8); create the folder.
    Returns the path."""
    from orchestrator.cosim.files import atomic_write_text

    return atomic_write_text(path, text)

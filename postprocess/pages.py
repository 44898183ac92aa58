"""The parts every HTML page of the postprocessor shares (a run's report, a sweep's, a lab
record's): the inline style, the table, the page, an image, and the error of a report that
cannot be made.  Pages are self-contained: inline style, no scripts, nothing fetched."""
from __future__ import annotations

import html
from typing import Iterable, List, Sequence, Tuple

from .schema import PostprocessError

STYLE = """body{font-family:sans-serif;max-width:1100px;margin:1em auto;padding:0 1em;color:#222}
h1{font-size:1.4em}h2{font-size:1.15em;margin-top:1.6em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;font-size:.85em}td,th{border:1px solid #ddd;padding:.2em .5em;text-align:left;
vertical-align:top}th{background:#f3f3f3}td.num{text-align:right;font-family:monospace;white-space:nowrap}
img{max-width:100%;border:1px solid #eee;margin:.4em 0}.note{color:#555;font-size:.9em}
code{background:#f5f5f5;padding:0 .2em}"""


class ReportError(PostprocessError):
    """A report cannot be made (e.g. a folder that is not a sweep)."""


def fmt(v) -> str:
    """A value for the table: numbers with 4 significant digits, None as a dash."""
    if v is None:
        return "—"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, dict):
        return ", ".join(f"{k} = {fmt(x)}" for k, x in v.items())
    if isinstance(v, (list, tuple)):
        return "; ".join(fmt(x) for x in v)
    return str(v)


def table_html(rows: Iterable[Sequence], header: Sequence[str], numeric: Sequence[int] = ()) -> str:
    """An HTML table; cells are escaped; columns in ``numeric`` right-aligned."""
    out = ["<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr>"]
    for r in rows:
        cells = []
        for i, c in enumerate(r):
            cls = ' class="num"' if i in numeric else ""
            cells.append(f"<td{cls}>{html.escape(fmt(c) if not isinstance(c, str) else c)}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    return "\n".join(out + ["</table>"])


def html_page(title: str, sections: List[Tuple[str, str]]) -> str:
    """A whole page: a title and (heading, html body) sections."""
    body = "\n".join(f"<h2>{html.escape(h)}</h2>\n{b}" for h, b in sections)
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{STYLE}</style></head>\n"
            f"<body><h1>{html.escape(title)}</h1>\n{body}\n</body></html>\n")


def img(name: str, alt: str) -> str:
    """An image paragraph (the file by its relative path)."""
    return f'<p><img src="{html.escape(name)}" alt="{html.escape(alt)}"></p>'

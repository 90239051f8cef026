"""``report.html``: a :class:`~posetrack.evaluation.document.Document` as one HTML file.

The file stands alone: the figures are embedded as ``data:image/png;base64,`` URIs, the
style sheet is inline, there is no script and nothing is fetched, so it opens in any
browser, from anywhere (a mail attachment, a CI artefact).  It renders the same blocks
as :func:`~posetrack.evaluation.document.to_markdown` writes into ``report.md``.
"""

from __future__ import annotations

import base64
from collections.abc import Mapping, Sequence
from html import escape

from posetrack.evaluation.document import (
    Block,
    Bullets,
    Code,
    Comment,
    Document,
    Heading,
    Image,
    Inline,
    Link,
    Paragraph,
    Strong,
    Summary,
    Table,
)

__all__ = ["PNG_MAGIC", "to_html"]

#: The first bytes of every PNG file.
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

_STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif;
       max-width: 80rem; margin: 1.5rem auto; padding: 0 1rem; color: #1b1b1b;
       line-height: 1.45; }
h1 { font-size: 1.6rem; border-bottom: 2px solid #ccc; padding-bottom: .3rem; }
h2 { font-size: 1.25rem; margin-top: 2rem; border-bottom: 1px solid #ddd; }
h3 { font-size: 1.05rem; }
code { font-family: ui-monospace, Menlo, Consolas, monospace; font-size: .9em;
       background: #f3f3f3; padding: 0 .2em; border-radius: 3px; overflow-wrap: anywhere; }
.summary { background: #f4f8fc; border-left: 4px solid #2c6fb7; padding: .1rem 1rem;
           margin: 1rem 0; }
div.table { overflow-x: auto; margin: .4rem 0 1rem; }
table { border-collapse: collapse; font-size: .9rem; }
caption { caption-side: top; text-align: left; font-style: italic; padding: .2rem 0; }
th, td { border: 1px solid #ccc; padding: .2rem .5rem; text-align: right; }
th { background: #f0f0f0; }
th:first-child, td:first-child { text-align: left; }
tbody tr:nth-child(even) { background: #fafafa; }
figure { margin: .5rem 0 1.2rem; }
figure img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { font-size: .85rem; color: #555; }
""".strip()


def _inline(spans: Sequence[Inline]) -> str:
    out = []
    for s in spans:
        if isinstance(s, Code):
            out.append(f"<code>{escape(s.text)}</code>")
        elif isinstance(s, Strong):
            out.append(f"<strong>{escape(s.text)}</strong>")
        elif isinstance(s, Link):
            out.append(f'<a href="{escape(s.href)}">{escape(s.text)}</a>')
        else:
            out.append(escape(s))
    return "".join(out)


def _table(t: Table) -> str:
    lines = ['<div class="table"><table>']
    if t.caption:
        lines.append(f"<caption>{escape(t.caption)}</caption>")
    lines.append("<thead><tr>" + "".join(f"<th>{escape(c)}</th>" for c in t.columns) + "</tr>")
    lines.append("</thead><tbody>")
    lines += ["<tr>" + "".join(f"<td>{escape(c)}</td>" for c in r) + "</tr>" for r in t.rows]
    lines.append("</tbody></table></div>")
    return "\n".join(lines)


def _image(b: Image, images: Mapping[str, bytes]) -> str:
    data = images.get(b.path)
    if data is None:
        raise ValueError(f"no PNG bytes for the figure {b.path}")
    if not data.startswith(PNG_MAGIC):
        raise ValueError(f"the figure {b.path} is not a PNG")
    uri = "data:image/png;base64," + base64.b64encode(data).decode("ascii")
    return (
        f'<figure><img src="{uri}" alt="{escape(b.label)}" title="{escape(b.path)}">'
        f"<figcaption>{escape(b.label)} (<code>{escape(b.path)}</code>)</figcaption></figure>"
    )


def _block(b: Block, images: Mapping[str, bytes]) -> str:
    if isinstance(b, Heading):
        lvl = min(max(b.level, 1), 6)
        return f"<h{lvl}>{escape(b.text)}</h{lvl}>"
    if isinstance(b, Paragraph):
        return f"<p>{_inline(b.spans)}</p>"
    if isinstance(b, Summary):
        return '<div class="summary">' + "".join(_block(p, images) for p in b.lines) + "</div>"
    if isinstance(b, Bullets):
        return "<ul>\n" + "\n".join(f"<li>{_inline(i)}</li>" for i in b.items) + "\n</ul>"
    if isinstance(b, Table):
        return _table(b)
    if isinstance(b, Image):
        return _image(b, images)
    assert isinstance(b, Comment)
    return "<!-- " + b.text.replace("--", "- -") + " -->"


def to_html(doc: Document, images: Mapping[str, bytes]) -> str:
    """The document as one self-contained HTML page.

    Parameters
    ----------
    doc : Document
    images : mapping of str -> bytes
        The PNG bytes of every :class:`~posetrack.evaluation.document.Image` of ``doc``,
        by its ``path``; each is embedded as a ``data:image/png;base64,`` URI.

    Raises
    ------
    ValueError
        A figure of the document has no bytes in ``images``, or they are not a PNG.
    """
    body = "\n".join(_block(b, images) for b in doc.blocks)
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{escape(doc.title)}</title>\n<style>\n{_STYLE}\n</style>\n</head>\n<body>\n"
        f"<h1>{escape(doc.title)}</h1>\n{body}\n</body>\n</html>\n"
    )

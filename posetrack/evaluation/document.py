"""A report as structured content, and its Markdown writer.

``report.md`` and ``report.html`` are two renderings of one :class:`Document`
(:func:`posetrack.evaluation.tables.report_document` builds it): a title and a list of
blocks (:class:`Heading`, :class:`Paragraph`, :class:`Summary`, :class:`Bullets`,
:class:`Table`, :class:`Image`, :class:`Comment`), whose text is a sequence of inline pieces (plain
``str``, :class:`Code`, :class:`Strong`, :class:`Link`).  :func:`to_markdown` writes
Markdown; :func:`posetrack.evaluation.html_report.to_html` writes HTML from the same
blocks, so the two files hold the same sections, tables and figures.

A :class:`Table` holds at most :data:`MAX_COLUMNS` columns; :func:`split_columns` cuts a
wider one into parts that each repeat the key columns.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

__all__ = [
    "MAX_COLUMNS",
    "Block",
    "Bullets",
    "Code",
    "Comment",
    "Document",
    "Heading",
    "Image",
    "Inline",
    "Link",
    "Paragraph",
    "Strong",
    "Summary",
    "Table",
    "split_columns",
    "to_markdown",
]

#: The widest table a report shows (wider ones are split by :func:`split_columns`).
MAX_COLUMNS = 8


@dataclass(frozen=True)
class Code:
    """Inline code (a file, a name, a command)."""

    text: str


@dataclass(frozen=True)
class Strong:
    """Bold text (a headline number, a lead-in)."""

    text: str


@dataclass(frozen=True)
class Link:
    """A link to ``href`` (a path relative to the report folder)."""

    text: str
    href: str


Inline = str | Code | Strong | Link


@dataclass(frozen=True)
class Heading:
    """A section heading; ``level`` 1 is the title, 2 a section, 3 a subsection."""

    level: int
    text: str


@dataclass(frozen=True)
class Paragraph:
    """A paragraph of inline pieces."""

    spans: tuple[Inline, ...]


@dataclass(frozen=True)
class Summary:
    """The lines a report opens with, set apart (a box in HTML; paragraphs in Markdown)."""

    lines: tuple[Paragraph, ...]


@dataclass(frozen=True)
class Bullets:
    """A bulleted list; each item a tuple of inline pieces."""

    items: tuple[tuple[Inline, ...], ...]


@dataclass(frozen=True)
class Table:
    """A table of formatted cells (strings), at most :data:`MAX_COLUMNS` columns.

    Attributes
    ----------
    columns : tuple of str
        The header cells.
    rows : tuple of tuple of str
        One tuple of ``len(columns)`` cells per row.
    caption : str, optional
        A line above the table (e.g. which part of a split table it is).
    """

    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    caption: str | None = None

    def __post_init__(self) -> None:
        if len(self.columns) > MAX_COLUMNS:
            raise ValueError(f"a table of {len(self.columns)} columns (at most {MAX_COLUMNS})")
        for r in self.rows:
            if len(r) != len(self.columns):
                raise ValueError(f"a row of {len(r)} cells in a table of {len(self.columns)}")


@dataclass(frozen=True)
class Image:
    """A figure: ``path`` is the PNG's path relative to the report folder."""

    label: str
    path: str


@dataclass(frozen=True)
class Comment:
    """A comment that is not shown (``<!-- ... -->`` in both formats)."""

    text: str


Block = Heading | Paragraph | Summary | Bullets | Table | Image | Comment


@dataclass(frozen=True)
class Document:
    """A title and its blocks, in order."""

    title: str
    blocks: tuple[Block, ...]

    @property
    def images(self) -> tuple[Image, ...]:
        """The figures, in order."""
        return tuple(b for b in self.blocks if isinstance(b, Image))

    @property
    def tables(self) -> tuple[Table, ...]:
        """The tables, in order."""
        return tuple(b for b in self.blocks if isinstance(b, Table))


def split_columns(
    columns: Sequence[str],
    rows: Sequence[Sequence[str]],
    *,
    keys: int,
    caption: str | None = None,
    max_columns: int = MAX_COLUMNS,
) -> list[Table]:
    """A table cut into parts of at most ``max_columns`` columns, each with the key columns.

    Parameters
    ----------
    columns : C str
        The header; its first ``keys`` columns (e.g. the sequence and its frame count)
        lead every part.
    rows : sequences of C str
    keys : int
        How many leading columns every part repeats (``keys < max_columns``).
    caption : str, optional
        The caption of a table that needs no split; a split one says
        ``"<caption> (part i of n)"``.
    max_columns : int

    Examples
    --------
    >>> parts = split_columns(["k", "a", "b", "c"], [["1", "2", "3", "4"]], keys=1,
    ...                       max_columns=3)
    >>> [(p.columns, p.rows) for p in parts]
    [(('k', 'a', 'b'), (('1', '2', '3'),)), (('k', 'c'), (('1', '4'),))]
    """
    if not 0 <= keys < max_columns:
        raise ValueError(f"keys must be in [0, {max_columns}), got {keys}")
    cols = list(columns)
    if len(cols) <= max_columns:
        return [Table(tuple(cols), tuple(tuple(r) for r in rows), caption)]
    step = max_columns - keys
    starts = range(keys, len(cols), step)
    parts = []
    for i, a in enumerate(starts):
        idx = [*range(keys), *range(a, min(a + step, len(cols)))]
        cap = f"part {i + 1} of {len(starts)}"
        parts.append(
            Table(
                tuple(cols[j] for j in idx),
                tuple(tuple(r[j] for j in idx) for r in rows),
                f"{caption} ({cap})" if caption else cap.capitalize(),
            )
        )
    return parts


# ---------------------------------------------------------------------------------------
# Markdown


def _md_inline(spans: Sequence[Inline]) -> str:
    out = []
    for s in spans:
        if isinstance(s, Code):
            out.append(f"`{s.text}`")
        elif isinstance(s, Strong):
            out.append(f"**{s.text}**")
        elif isinstance(s, Link):
            out.append(f"[{s.text}]({s.href})")
        else:
            out.append(s)
    return "".join(out)


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _md_block(b: Block) -> list[str]:
    if isinstance(b, Heading):
        return ["#" * b.level + " " + b.text, ""]
    if isinstance(b, Paragraph):
        return [_md_inline(b.spans), ""]
    if isinstance(b, Summary):
        return [line for p in b.lines for line in _md_block(p)]
    if isinstance(b, Bullets):
        return [*("- " + _md_inline(item) for item in b.items), ""]
    if isinstance(b, Table):
        lines = [f"*{b.caption}*", ""] if b.caption else []
        lines += [
            "| " + " | ".join(_md_cell(c) for c in b.columns) + " |",
            "| " + " | ".join("---" for _ in b.columns) + " |",
            *("| " + " | ".join(_md_cell(c) for c in r) + " |" for r in b.rows),
            "",
        ]
        return lines
    if isinstance(b, Image):
        return [f"![{b.label}]({b.path})", ""]
    return [f"<!-- {b.text} -->", ""]


def to_markdown(doc: Document) -> str:
    """The document as Markdown (GitHub flavour: pipe tables)."""
    lines = ["# " + doc.title, ""]
    for b in doc.blocks:
        lines += _md_block(b)
    return "\n".join(lines).rstrip("\n") + "\n"

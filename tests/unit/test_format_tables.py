"""``datasets/FORMAT.md`` documents the HDF5 layouts the code declares, row for row.

Each of the three HDF5 files (pose database, benchmark sequence, tracking result) has an
attribute table (``attribute | type | meaning``) and a dataset table (``dataset | shape,
dtype | [required |] meaning``) in its section of FORMAT.md; the code declares the same
file as a :class:`~posetrack.io.schema.Layout`.  Every row must name declared fields of
that kind, type, shape and dtype (and presence, where the table has the column), every
declared field must have a row, and the ``kind`` and ``schema_version`` rows must give
the layout's values.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from posetrack.database.store import DATABASE_LAYOUT
from posetrack.io.result import RESULT_LAYOUT
from posetrack.io.schema import Layout
from posetrack.io.sequence import SEQUENCE_LAYOUT

FORMAT_MD = Path(__file__).resolve().parents[2] / "datasets" / "FORMAT.md"
SECTIONS: dict[str, Layout] = {
    "Pose database": DATABASE_LAYOUT,
    "Benchmark sequence": SEQUENCE_LAYOUT,
    "Tracking result": RESULT_LAYOUT,
}
# the first header cell of a table -> the kind of field its rows declare
KINDS = {"attribute": "attribute", "dataset": "dataset"}

Row = dict[str, str]


def _section(title: str) -> str:
    text = FORMAT_MD.read_text(encoding="utf-8")
    m = re.search(rf"^## {re.escape(title)}\b.*?(?=^## |\Z)", text, flags=re.M | re.S)
    assert m is not None, f"FORMAT.md has no section '## {title}'"
    return m.group(0)


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _tables(section: str) -> dict[str, list[Row]]:
    """The section's tables by their first header cell, each row as {header: cell}."""
    tables: dict[str, list[Row]] = {}
    lines = section.splitlines()
    i = 0
    while i < len(lines):
        if lines[i].startswith("|") and i + 1 < len(lines) and lines[i + 1].startswith("| ---"):
            header = _cells(lines[i])
            rows = []
            i += 2
            while i < len(lines) and lines[i].startswith("|"):
                cells = _cells(lines[i])
                assert len(cells) == len(header), f"row of {len(cells)} cells: {lines[i]}"
                rows.append(dict(zip(header, cells, strict=True)))
                i += 1
            assert header[0] not in tables, f"two '{header[0]}' tables in one section"
            tables[header[0]] = rows
        i += 1
    return tables


def _documented(title: str) -> dict[str, tuple[str, Row]]:
    """Every attribute and dataset of a section's tables: name -> (kind, its row)."""
    out: dict[str, tuple[str, Row]] = {}
    for first, rows in _tables(_section(title)).items():
        if first not in KINDS:
            continue
        for row in rows:
            names = re.findall(r"`([^`]+)`", row[first])
            assert names, f"a row without a name: {row}"
            for name in names:
                assert name not in out, f"{name} has two rows"
                out[name] = (KINDS[first], row)
    return out


def _plain(cell: str) -> str:
    return cell.replace("`", "")


@pytest.mark.parametrize("title", SECTIONS)
def test_every_row_is_a_declared_field_of_its_type(title: str) -> None:
    layout = SECTIONS[title]
    declared = {f.name: f for f in layout.fields}
    for name, (kind, row) in _documented(title).items():
        assert name in declared, f"{title}: FORMAT.md documents {name}, the layout does not"
        f = declared[name]
        assert f.kind == kind, f"{title}: {name} is a {f.kind} in the layout"
        cell = row["type"] if kind == "attribute" else row["shape, dtype"]
        assert _plain(cell) == f.table_type(), f"{title}: {name}"
        if "required" in row:
            assert row["required"] == f.table_required(), f"{title}: {name}"


@pytest.mark.parametrize("title", SECTIONS)
def test_every_declared_field_has_a_row(title: str) -> None:
    documented = _documented(title)
    missing = [f.name for f in SECTIONS[title].fields if f.name not in documented]
    assert not missing, f"{title}: FORMAT.md lacks rows for {missing}"


@pytest.mark.parametrize("title", SECTIONS)
def test_kind_and_schema_version_rows_give_the_layouts_values(title: str) -> None:
    layout = SECTIONS[title]
    documented = _documented(title)
    assert documented["kind"][1]["meaning"] == f"`{layout.kind}`"
    assert documented["schema_version"][1]["meaning"] == f"`{layout.schema_version}`"


def test_the_parser_reads_a_table_as_written() -> None:
    section = "## X\n\n| dataset | shape, dtype | meaning |\n| --- | --- | --- |\n"
    section += "| `a`, `b` | (F,) int64 | two |\n\ntext\n"
    assert _tables(section) == {
        "dataset": [{"dataset": "`a`, `b`", "shape, dtype": "(F,) int64", "meaning": "two"}]
    }

"""``report.md`` and ``report.html`` (issue 12): the headline, tables of at most 8 columns
with frame counts, the hashes in an appendix, one self-contained HTML file with the same
tables and figures; on a hand-made report of three modes."""

from __future__ import annotations

import base64
import dataclasses
import json
import re
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from posetrack.evaluation.document import (
    MAX_COLUMNS,
    Document,
    Heading,
    Image,
    Paragraph,
    Table,
    split_columns,
    to_markdown,
)
from posetrack.evaluation.html_report import PNG_MAGIC, to_html
from posetrack.evaluation.metrics import (
    MarkerError,
    Metric,
    TrackedFrames,
    TrackedSequence,
    VoteSequence,
    VoteShare,
    marker_error_stats,
)
from posetrack.evaluation.report import write_report
from posetrack.evaluation.schema import (
    Ablation,
    AblationRow,
    EvaluationReport,
    GroupReport,
    InputRecord,
    Scores,
)
from posetrack.evaluation.tables import PAPER_MEAN_ERROR_MM, fmt, worst_sequence

METRICS: tuple[Metric[Any, Any], ...] = (MarkerError(), TrackedFrames(), VoteShare())
SCALE = {"hybrid": 1.0, "db": 2.0, "local": 3.0}


def _scores(name: str, errors_mm: list[float | None]) -> Scores:
    """A sequence with one marker; ``None``: a frame not tracked (no error)."""
    f = len(errors_mm)
    tracked = np.array([e is not None for e in errors_mm])
    err = 1e-3 * np.array([[0.0 if e is None else e] for e in errors_mm])
    me = dataclasses.replace(marker_error_stats(err, tracked[:, None]), sequence=name)
    n = int(tracked.sum())
    tr = TrackedSequence(
        n_frames=f, n_tracked=n, n_untracked=f - n, n_no_person=0, tracked_share=n / f,
        untracked_frames=tuple(int(k) for k in np.flatnonzero(~tracked)),
    )  # fmt: skip
    db = min(n, 1)
    vote = VoteSequence(
        n_frames=f, n_tracked=n, n_database=db, n_local=n - db,
        database_share=db / n if n else None, local_share=(n - db) / n if n else None,
        database_frames=(0,) if db else (),
    )  # fmt: skip
    return Scores(name, METRICS, (me, tr, vote), short=True)


def _group(mode: str, seqs: tuple[Scores, ...]) -> GroupReport:
    overall = Scores(
        "COMBINED",
        METRICS,
        tuple(m.combine([s.values[i] for s in seqs]) for i, m in enumerate(METRICS)),
    )
    return GroupReport(mode, "full", seqs, overall)


def _report() -> EvaluationReport:
    """Sequences ``a`` (4 frames) and ``b`` (3) in three modes; the last frame of ``a`` is
    not tracked by hybrid and db; local tracks it (75 mm)."""
    groups = {}
    for mode, k in SCALE.items():
        a: list[float | None] = [10 * k, 20 * k, 30 * k, 75.0 if mode == "local" else None]
        groups[mode] = _group(mode, (_scores("a", a), _scores("b", [40 * k, 50 * k, 60 * k])))
    modes = {m: groups[m] for m in ("local", "db", "hybrid")}

    def row(name: str, pick: Any) -> AblationRow:
        return AblationRow(
            name,
            {m: pick(g).mean_error_mm for m, g in modes.items()},
            {m: pick(g).std_mm for m, g in modes.items()},
        )

    ablation = Ablation(
        columns=tuple(modes),
        rows=tuple(row(n, lambda g, n=n: g.sequence(n)) for n in ("a", "b")),
        combined=row("COMBINED", lambda g: g.overall),
        combined_sequences=("a", "b"),
        excluded_sequences=(),
    )
    inputs = tuple(
        InputRecord(
            path=f"res/{s}.{m}.h5",
            sha256=f"{i:02d}" * 32,
            sequence=s,
            sequence_file=f"{s}.h5",
            sequence_sha256="ff" * 32,
            sequence_verified=True,
            mode=m,
            resolution="full",
            provenance={},
        )
        for i, (s, m) in enumerate((s, m) for m in modes for s in ("a", "b"))
    )
    return EvaluationReport(
        primary=groups["hybrid"],
        groups=tuple(groups.values()),
        modes=modes,
        timing={},
        ablation=ablation,
        missing=(),
        warnings=(),
        inputs=inputs,
        provenance={"command": "posetrack evaluate res --out rep"},
        config={},
    )


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any], str]:
    """(report folder, report.json, report.md) of the hand-made report."""
    out = tmp_path_factory.mktemp("rep")
    write_report(_report(), out)
    rep = json.loads((out / "report.json").read_text(encoding="utf-8"))
    return out, rep, (out / "report.md").read_text(encoding="utf-8")


# --- Markdown parsing ------------------------------------------------------------------


def _md_cells(line: str) -> list[str]:
    cells = re.split(r"(?<!\\)\|", line.strip()[1:-1])
    return [c.strip().replace("\\|", "|") for c in cells]


def md_tables(md: str) -> list[tuple[str, list[str], list[list[str]]]]:
    """Every pipe table: (the section heading above it, header, rows)."""
    out = []
    lines = md.splitlines()
    section = ""
    i = 0
    while i < len(lines):
        if lines[i].startswith("## "):
            section = lines[i][3:]
        if lines[i].startswith("|") and i + 1 < len(lines) and lines[i + 1].startswith("| ---"):
            header = _md_cells(lines[i])
            rows = []
            i += 2
            while i < len(lines) and lines[i].startswith("|"):
                rows.append(_md_cells(lines[i]))
                i += 1
            out.append((section, header, rows))
            continue
        i += 1
    return out


def _paragraph(md: str, lead: str) -> str:
    found = [ln for ln in md.splitlines() if ln.startswith(lead)]
    assert len(found) == 1, f"one line starting {lead!r}"
    return found[0]


# --- the headline ----------------------------------------------------------------------


def test_the_report_opens_with_the_three_headline_lines(
    written: tuple[Path, dict[str, Any], str],
) -> None:
    _, _, md = written
    text = [ln for ln in md.splitlines() if ln.strip() and not ln.startswith("<!--")]
    assert text[0] == "# posetrack evaluation"
    assert text[1].startswith("**Average marker error**")
    assert text[2].startswith("**Frames tracked**")
    assert text[3].startswith("**Worst sequence**")


def test_headline_eq7_per_mode_equals_report_json(
    written: tuple[Path, dict[str, Any], str],
) -> None:
    _, rep, md = written
    line = _paragraph(md, "**Average marker error**")
    assert "lower is better" in line and "mm" in line
    got = {
        "hybrid": re.search(r"hybrid \*\*(\d+(?:\.\d+)?)\*\*", line),
        "local": re.search(r"local (\d+(?:\.\d+)?)", line),
        "db": re.search(r"db (\d+(?:\.\d+)?)", line),
    }
    for mode, m in got.items():
        assert m is not None, mode
        want = rep["modes"][mode]["overall"]["mean_error_mm"]
        assert float(m.group(1)) == pytest.approx(want, abs=0.05)
    # hand-computed: hybrid (10+20+30+40+50+60)/6, db twice that, local (255 + 450)/7
    assert rep["modes"]["hybrid"]["overall"]["mean_error_mm"] == pytest.approx(35.0)
    assert rep["modes"]["db"]["overall"]["mean_error_mm"] == pytest.approx(70.0)
    assert float(got["local"].group(1)) == pytest.approx(705 / 7, abs=0.05)  # type: ignore[union-attr]
    # the paper prints no eq. 7 value (Fig. 5 is bars only): said, and where from
    assert all(v is None for v in PAPER_MEAN_ERROR_MM.values())
    assert "Fig. 5" in line and "no paper number" in line
    # the order: the method first, then its ablations
    assert line.index("hybrid") < line.index("local") < line.index("db")


def test_headline_tracked_share_per_mode_equals_report_json(
    written: tuple[Path, dict[str, Any], str],
) -> None:
    _, rep, md = written
    line = _paragraph(md, "**Frames tracked**")
    for mode in ("hybrid", "local", "db"):
        m = re.search(rf"{mode} ([\d.]+) % \((\d+) of (\d+)\)", line)
        assert m is not None, mode
        ov = rep["modes"][mode]["overall"]
        assert float(m.group(1)) == pytest.approx(100 * ov["tracked_share"], abs=0.05)
        assert (int(m.group(2)), int(m.group(3))) == (ov["n_tracked"], ov["n_frames"])
    assert "hybrid 85.7 % (6 of 7)" in line and "local 100.0 % (7 of 7)" in line


def test_headline_worst_sequence_equals_report_json(
    written: tuple[Path, dict[str, Any], str],
) -> None:
    _, rep, md = written
    line = _paragraph(md, "**Worst sequence**")
    m = re.search(r"`(\w+)` \(mode (\w+), (\w+) resolution\): ([\d.]+) mm \(eq\. 7\) over (\d+)",
                  line)  # fmt: skip
    assert m is not None, line
    name, mode, resn, mean, frames = m.groups()
    worst = max(rep["sequences"], key=lambda n: rep["sequences"][n]["mean_error_mm"])
    assert (name, mode, resn) == (worst, rep["primary"]["mode"], rep["primary"]["resolution"])
    assert name == "b" and float(mean) == pytest.approx(50.0)
    assert int(frames) == rep["sequences"]["b"]["n_frames"] == 3
    assert "figures/error_b.png" in line


def test_a_wholly_untracked_sequence_is_the_worst() -> None:
    g = _group("hybrid", (_scores("a", [500.0, 600.0]), _scores("lost", [None, None, None])))
    w = worst_sequence(g)
    assert w is not None and w.name == "lost"
    g = _group("hybrid", (_scores("a", [500.0, 600.0]), _scores("c", [700.0])))
    w = worst_sequence(g)
    assert w is not None and w.name == "c"


# --- tables, frame counts, appendix ----------------------------------------------------


def test_no_table_is_wider_than_eight_columns(written: tuple[Path, dict[str, Any], str]) -> None:
    _, _, md = written
    tables = md_tables(md)
    assert len(tables) >= 8  # per sequence (split), ablation, timing, per joint, appendix
    for section, header, rows in tables:
        assert len(header) <= MAX_COLUMNS, (section, header)
        assert all(len(r) == len(header) for r in rows), (section, header)
    # the per-sequence table of a mode is split: every part keeps sequence and n_frames,
    # and together the parts hold every column of per_sequence.csv
    parts = [(h, r) for s, h, r in md_tables(md) if s == "Per sequence"]
    assert len(parts) == 3 * 3  # three modes, three parts each
    csv = (written[0] / "per_sequence.csv").read_text().splitlines()[1].split(",")
    shown = {c for h, _ in parts[:3] for c in h}
    assert shown == set(csv) - {"mode", "resolution"}
    assert all(h[:2] == ["sequence", "n_frames"] for h, _ in parts)


def test_every_per_sequence_row_shows_its_frame_count(
    written: tuple[Path, dict[str, Any], str],
) -> None:
    _, rep, md = written
    frames = {n: rep["sequences"][n]["n_frames"] for n in rep["sequences"]}
    frames["COMBINED"] = rep["overall"]["n_frames"]
    assert frames == {"a": 4, "b": 3, "COMBINED": 7}
    checked = 0
    for section, header, rows in md_tables(md):
        if section.startswith("Per sequence") or section.startswith("Ablation"):
            assert header[:2] == ["sequence", "n_frames"], section
            for r in rows:
                assert r[1] == str(frames[r[0]]), (section, r)
                checked += 1
        elif section.startswith("Per joint"):  # joints are rows: frames head each column
            assert rows[0][0] == "n_frames"
            assert rows[0][1:] == [str(frames[n]) for n in header[1:]]
            checked += 1
    assert checked == 9 * 3 + 3 + 3


def test_the_hashes_are_in_the_appendix_at_the_end(
    written: tuple[Path, dict[str, Any], str],
) -> None:
    _, rep, md = written
    head, _, appendix = md.partition("## Appendix")
    assert appendix, "no appendix"
    assert "\n## " not in appendix  # the last section
    hashes = [i["sha256"] for i in rep["inputs"]]
    assert len(hashes) == 6 and len(set(hashes)) == 6
    for h in hashes:
        assert h in appendix and h not in head
    assert not re.search(r"\b[0-9a-f]{64}\b", head)
    (_, header, rows), *_ = [t for t in md_tables(md) if t[0].startswith("Appendix")]
    assert header == ["result", "mode", "resolution", "sequence", "SHA-256"]
    assert [r[4] for r in rows] == hashes
    assert len(md) < 2 * len(head)  # the hashes are no longer 40 % of the file


# --- report.html -----------------------------------------------------------------------


class _Html(HTMLParser):
    """Tables (rows of cell texts), images (src, alt) and every tag of a page."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tables: list[list[list[str]]] = []
        self.images: list[dict[str, str | None]] = []
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self._cell: list[str] | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        self.tags.append((tag, a))
        if tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self.tables[-1].append([])
        elif tag in ("td", "th"):
            self._cell = []
        elif tag == "img":
            self.images.append(a)

    def handle_endtag(self, tag: str) -> None:
        if tag in ("td", "th") and self._cell is not None:
            self.tables[-1][-1].append("".join(self._cell).strip())
            self._cell = None

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)


def _parse_html(path: Path) -> _Html:
    p = _Html()
    p.feed(path.read_text(encoding="utf-8"))
    p.close()
    return p


def test_report_html_embeds_every_figure_as_a_png(
    written: tuple[Path, dict[str, Any], str],
) -> None:
    out, _, md = written
    page = _parse_html(out / "report.html")
    figures = re.findall(r"^!\[([^\]]*)\]\(([^)]+)\)$", md, flags=re.M)
    assert [p for _, p in figures] == ["figures/error_a.png", "figures/error_b.png",
                                       "figures/ablation.png"]  # fmt: skip
    assert len(page.images) == len(figures)
    prefix = "data:image/png;base64,"
    for (label, rel), img in zip(figures, page.images, strict=True):
        src = img["src"] or ""
        assert src.startswith(prefix), src[:40]
        data = base64.b64decode(src[len(prefix) :], validate=True)
        assert data[:8] == PNG_MAGIC
        assert data == (out / rel).read_bytes()
        assert img["alt"] == label


def test_report_html_has_every_table_of_report_md(
    written: tuple[Path, dict[str, Any], str],
) -> None:
    out, _, md = written
    page = _parse_html(out / "report.html")
    want = [[header, *rows] for _, header, rows in md_tables(md)]
    assert page.tables == want


def test_report_html_stands_alone(written: tuple[Path, dict[str, Any], str]) -> None:
    out, _, _ = written
    page = _parse_html(out / "report.html")
    names = [t for t, _ in page.tags]
    assert names[0] == "html" and "script" not in names and "link" not in names
    for tag, attrs in page.tags:
        for key in ("src", "href"):
            v = attrs.get(key)
            assert v is None or not re.match(r"(https?:)?//", v), (tag, key, v)
    text = (out / "report.html").read_text(encoding="utf-8")
    assert "http://" not in text and "https://" not in text and "@import" not in text
    # the headline lines are there too
    assert "<strong>Average marker error</strong>" in text
    assert "<strong>Worst sequence</strong>" in text


# --- the writers on their own ----------------------------------------------------------


def test_split_columns_keeps_the_key_columns_in_every_part() -> None:
    cols = ["sequence", "n_frames", *(f"c{i}" for i in range(13))]
    rows = [["a", "4", *(str(i) for i in range(13))]]
    parts = split_columns(cols, rows, keys=2, caption="x")
    assert [len(p.columns) for p in parts] == [8, 8, 3]
    assert [p.caption for p in parts] == ["x (part 1 of 3)", "x (part 2 of 3)", "x (part 3 of 3)"]
    assert all(p.columns[:2] == ("sequence", "n_frames") and p.rows[0][:2] == ("a", "4")
               for p in parts)  # fmt: skip
    assert [c for p in parts for c in p.columns[2:]] == cols[2:]
    assert [c for p in parts for c in p.rows[0][2:]] == rows[0][2:]
    (one,) = split_columns(cols[:8], [rows[0][:8]], keys=2, caption="x")
    assert one.caption == "x" and len(one.columns) == 8
    with pytest.raises(ValueError, match="at most 8"):
        Table(tuple(cols), ())


def test_both_writers_escape_what_their_format_needs() -> None:
    doc = Document(
        "t <1>",
        (
            Heading(2, "a & b"),
            Paragraph(("x < y | z",)),
            Table(("k|1", "v"), (("<b>", "2 | 3"),)),
            Image("fig", "figures/f.png"),
        ),
    )
    md = to_markdown(doc)
    assert "| k\\|1 | v |" in md and "| <b> | 2 \\| 3 |" in md
    assert md_tables(md)[0][1:] == (["k|1", "v"], [["<b>", "2 | 3"]])
    page = to_html(doc, {"figures/f.png": PNG_MAGIC + b"rest"})
    assert "<h2>a &amp; b</h2>" in page and "<td>&lt;b&gt;</td>" in page
    assert "x &lt; y | z" in page
    with pytest.raises(ValueError, match="no PNG bytes"):
        to_html(doc, {})
    with pytest.raises(ValueError, match="not a PNG"):
        to_html(doc, {"figures/f.png": b"GIF89a"})
    assert fmt(None) == "–"

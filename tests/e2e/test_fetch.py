"""``posetrack datasets fetch cmu`` against a local HTTP server on 127.0.0.1 (no network), and
its progress: each file's bytes and the files overall."""

from __future__ import annotations

import io
import itertools
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest
from click.testing import CliRunner, Result
from posetrack_cli.datasets import FetchProgress
from posetrack_cli.main import cli

from posetrack.datasets_fetch import CMU_FILES, OVERALL_STAGE, FetchError, cmu_plan, fetch_cmu
from posetrack.mocap.amc import read_amc
from posetrack.mocap.asf import read_asf


@dataclass
class ServerState:
    """Files served under /subjects/..., and failure injection."""

    files: dict[str, bytes] = field(default_factory=dict)
    ranges: bool = True
    # path -> number of requests still to be cut half-way (full Content-Length announced)
    drops: dict[str, int] = field(default_factory=dict)
    requests: list[tuple[str, str | None]] = field(default_factory=list)


def _handler(state: ServerState) -> type[BaseHTTPRequestHandler]:
    class Handler(BaseHTTPRequestHandler):
        def log_message(self, format: str, *args: object) -> None:
            pass

        def do_GET(self) -> None:
            rng = self.headers.get("Range")
            state.requests.append((self.path, rng))
            body = state.files.get(self.path)
            if body is None:
                self.send_error(404, "Not Found")
                return
            start = 0
            if rng and state.ranges and rng.startswith("bytes=") and rng.endswith("-"):
                start = int(rng[6:-1])
            part = body[start:]
            self.send_response(206 if start else 200)
            if start:
                self.send_header("Content-Range", f"bytes {start}-{len(body) - 1}/{len(body)}")
            self.send_header("Content-Length", str(len(part)))
            self.send_header("Connection", "close")
            self.end_headers()
            if state.drops.get(self.path, 0) > 0:
                state.drops[self.path] -= 1
                self.wfile.write(part[: len(part) // 2])
                self.wfile.flush()
                self.close_connection = True
                return
            self.wfile.write(part)

    return Handler


@pytest.fixture()
def server(monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[ServerState, str]]:
    for var in ("http_proxy", "HTTP_PROXY", "https_proxy", "HTTPS_PROXY", "all_proxy", "ALL_PROXY"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("no_proxy", "127.0.0.1")
    state = ServerState()
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), _handler(state))
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield state, f"http://127.0.0.1:{httpd.server_address[1]}/subjects"
    finally:
        httpd.shutdown()
        httpd.server_close()
        thread.join(5)


def _serve_subjects(state: ServerState, test_data: Path, subjects: list[str]) -> None:
    asf = (test_data / "mocap" / "chain.asf").read_bytes()
    amc = (test_data / "mocap" / "chain.amc").read_bytes()
    for _, subj, trials in CMU_FILES:
        if subj not in subjects:
            continue
        state.files[f"/subjects/{subj}/{subj}.asf"] = asf
        for t in trials:
            state.files[f"/subjects/{subj}/{subj}_{t}.amc"] = amc


def _fetch(runner: CliRunner, to: Path, url: str, *extra: str) -> Result:
    """``posetrack datasets fetch cmu`` against the test server, without retry waits."""
    args = ["datasets", "fetch", "cmu", "--to", str(to), "--base-url", url, *extra]
    return runner.invoke(cli, [*args, "--retry-wait", "0", "-q"])


def _leftovers(root: Path) -> list[Path]:
    return [p for p in root.rglob("*") if p.is_file() and p.name.startswith(".")]


def test_plan_matches_the_shared_layout() -> None:
    plan = cmu_plan("D", base_url="http://x/subjects")
    labels = [i.label for i in plan]
    assert labels[:2] == ["train/01/01.asf", "train/01/01_01.amc"]
    assert "heldout/141/141_04.amc" in labels
    assert len([x for x in labels if x.endswith(".amc")]) == 17
    assert len([x for x in labels if x.endswith(".asf")]) == 11
    item = next(i for i in plan if i.label == "train/49/49_19.amc")
    assert item.url == "http://x/subjects/49/49_19.amc"
    assert item.dest == Path("D/cmu-mocap/train/49/49_19.amc")
    with pytest.raises(FetchError, match="unknown CMU subject"):
        cmu_plan("D", subjects=["02"])
    assert [i.label for i in cmu_plan("D", subjects=["7"])] == [
        "train/07/07.asf",
        "train/07/07_05.amc",
    ]


def test_fetch_all_then_skip(
    server: tuple[ServerState, str], test_data: Path, tmp_path: Path, runner: CliRunner
) -> None:
    state, url = server
    _serve_subjects(state, test_data, [s for _, s, _ in CMU_FILES])
    r = _fetch(runner, tmp_path, url)
    assert r.exit_code == 0, r.output
    assert "28 files downloaded" in r.output
    root = tmp_path / "cmu-mocap"
    skel = read_asf(root / "heldout" / "141" / "141.asf")
    assert read_amc(root / "heldout" / "141" / "141_04.amc", skel).n_frames == 2
    assert (root / "train" / "83" / "83_30.amc").is_file()
    assert not _leftovers(root)
    n = len(state.requests)
    r = _fetch(runner, tmp_path, url)
    assert r.exit_code == 0, r.output
    assert "0 files downloaded" in r.output and "28 already present" in r.output
    assert len(state.requests) == n  # nothing asked for again


def test_subjects_and_progress(
    server: tuple[ServerState, str], test_data: Path, tmp_path: Path
) -> None:
    state, url = server
    _serve_subjects(state, test_data, ["07", "16"])
    calls: list[tuple[str, int, int]] = []
    rep = fetch_cmu(
        tmp_path,
        base_url=url,
        subjects=["07", "16"],
        progress=lambda s, d, t: calls.append((s, d, t)),
    )
    assert len(rep.downloaded) == 4
    size = len((test_data / "mocap" / "chain.asf").read_bytes())
    assert ("train/07/07.asf", size, size) in calls
    # a damaged file in place is fetched again
    (tmp_path / "cmu-mocap" / "train" / "07" / "07_05.amc").write_text("garbage\n")
    rep = fetch_cmu(tmp_path, base_url=url, subjects=["07"])
    assert [p.name for p in rep.downloaded] == ["07_05.amc"]


@pytest.mark.parametrize("ranges", [True, False])
def test_dropped_connection_is_resumed_or_restarted(
    server: tuple[ServerState, str],
    test_data: Path,
    tmp_path: Path,
    runner: CliRunner,
    ranges: bool,
) -> None:
    state, url = server
    state.ranges = ranges
    _serve_subjects(state, test_data, ["09"])
    state.drops["/subjects/09/09_06.amc"] = 2
    r = _fetch(runner, tmp_path, url, "--subjects", "09")
    assert r.exit_code == 0, r.output
    dest = tmp_path / "cmu-mocap" / "train" / "09" / "09_06.amc"
    assert dest.read_bytes() == (test_data / "mocap" / "chain.amc").read_bytes()
    asked = [rng for p, rng in state.requests if p.endswith("09_06.amc")]
    assert len(asked) == 3
    assert asked[0] is None and asked[1] is not None and asked[1].startswith("bytes=")
    assert not _leftovers(tmp_path)


def test_persistent_drop_fails_cleanly(
    server: tuple[ServerState, str], test_data: Path, tmp_path: Path, runner: CliRunner
) -> None:
    state, url = server
    _serve_subjects(state, test_data, ["09"])
    state.ranges = False
    state.drops["/subjects/09/09_06.amc"] = 100
    r = _fetch(runner, tmp_path, url, "--subjects", "09", "--retries", "2")
    assert r.exit_code == 2
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1, r.output
    assert "09_06.amc" in lines[0] and "3 attempts" in lines[0]
    folder = tmp_path / "cmu-mocap" / "train" / "09"
    assert sorted(p.name for p in folder.iterdir()) == ["09.asf"]


def test_file_that_does_not_parse(
    server: tuple[ServerState, str], test_data: Path, tmp_path: Path, runner: CliRunner
) -> None:
    state, url = server
    _serve_subjects(state, test_data, ["35"])
    state.files["/subjects/35/35_01.amc"] = b":FULLY-SPECIFIED\n:DEGREES\n1\nroot 0 0 x 0 0 0\n"
    r = _fetch(runner, tmp_path, url, "--subjects", "35")
    assert r.exit_code == 2
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "35_01.amc" in lines[0] and "does not parse" in lines[0], r.output
    folder = tmp_path / "cmu-mocap" / "train" / "35"
    assert sorted(p.name for p in folder.iterdir()) == ["35.asf"]


def test_missing_file_on_server(server: tuple[ServerState, str], tmp_path: Path) -> None:
    _, url = server
    with pytest.raises(FetchError, match=r"01\.asf.*HTTP 404"):
        fetch_cmu(tmp_path, base_url=url, subjects=["01"], backoff_s=0.0)
    assert not any(p.is_file() for p in tmp_path.rglob("*"))


# --------------------------------------------------------------------------- progress


def test_progress_counts_each_files_bytes_and_the_files_overall(
    server: tuple[ServerState, str],
    test_data: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from posetrack import datasets_fetch

    state, url = server
    _serve_subjects(state, test_data, ["07", "16"])
    monkeypatch.setattr(datasets_fetch, "_CHUNK", 100)  # several reports per file
    calls: list[tuple[str, int, int]] = []
    rep = fetch_cmu(
        tmp_path, base_url=url, subjects=["07", "16"], progress=lambda *c: calls.append(c)
    )
    sizes = {
        "train/07/07.asf": 749,
        "train/07/07_05.amc": 114,
        "heldout/16/16.asf": 749,
        "heldout/16/16_15.amc": 114,
    }
    assert sizes["train/07/07.asf"] == len((test_data / "mocap" / "chain.asf").read_bytes())
    assert sizes["train/07/07_05.amc"] == len((test_data / "mocap" / "chain.amc").read_bytes())
    per_file: dict[str, list[tuple[int, int]]] = {}
    for stage, done, total in calls:
        if stage != OVERALL_STAGE:
            per_file.setdefault(stage, []).append((done, total))
    assert list(per_file) == list(sizes)  # in the order of the plan
    for label, reports in per_file.items():
        size = sizes[label]
        done = [d for d, _ in reports]
        steps = [b - a for a, b in itertools.pairwise([0, *done])]
        # from 0, in chunks of at most 100 bytes that add up to the file's size
        assert done[0] == 0 and all(0 < s <= 100 for s in steps[1:]), (label, done)
        assert sum(steps) == size and done[-1] == size
        assert len(reports) == 1 + -(-size // 100)  # 749 bytes: 0, then 8 chunks
        assert {t for _, t in reports} == {size}
    assert sum(sizes.values()) == rep.bytes_downloaded == 1726
    overall = [(d, t) for s, d, t in calls if s == OVERALL_STAGE]
    assert overall == [(0, 4), (1, 4), (2, 4), (3, 4), (4, 4)]
    # each file's last byte is reported before the overall count moves past it
    first_done = calls.index(("train/07/07.asf", 749, 749))
    assert calls.index((OVERALL_STAGE, 1, 4)) > first_done

    # a second run skips every file: the overall count alone reaches the total
    calls.clear()
    rep = fetch_cmu(
        tmp_path, base_url=url, subjects=["07", "16"], progress=lambda *c: calls.append(c)
    )
    assert len(rep.skipped) == 4
    assert calls == [(OVERALL_STAGE, k, 4) for k in range(5)]


def test_progress_restarts_a_files_count_when_its_transfer_restarts(
    server: tuple[ServerState, str], test_data: Path, tmp_path: Path
) -> None:
    state, url = server
    state.ranges = False  # the server cannot resume: the transfer starts again
    _serve_subjects(state, test_data, ["09"])
    state.drops["/subjects/09/09_06.amc"] = 1
    calls: list[tuple[str, int, int]] = []
    fetch_cmu(
        tmp_path,
        base_url=url,
        subjects=["09"],
        backoff_s=0.0,
        progress=lambda *c: calls.append(c),
    )
    amc = [(d, t) for s, d, t in calls if s == "train/09/09_06.amc"]
    # half of the 114 bytes (the cut), then from 0 again to the whole file
    assert amc == [(0, 114), (57, 114), (0, 114), (114, 114)]


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_fetch_progress_draws_the_overall_and_the_files_bar() -> None:
    term = _Terminal()
    bar = FetchProgress(file=term)
    bar(OVERALL_STAGE, 0, 28)
    assert bar.line() == "[----------]  0/28 files"
    bar("heldout/141/141_04.amc", 0, 2000)
    bar("heldout/141/141_04.amc", 500, 2000)
    long = bar.line()
    assert long == "[----------]  0/28 files | heldout/141/141_04.amc [##--------]  25% of 2.0 kB"
    assert len(long) < 80  # the longest label fits an 80-column terminal
    bar(OVERALL_STAGE, 14, 28)
    assert bar.line() == "[#####-----] 14/28 files"
    bar("train/01/01_01.amc", 1500, 0)  # the server said no length: no bar
    unknown = bar.line()
    assert unknown == "[#####-----] 14/28 files | train/01/01_01.amc 1.5 kB"
    bar(OVERALL_STAGE, 28, 28)
    bar.close()
    drawn = term.getvalue()
    assert drawn.count("\r") == 6
    # a shorter line blanks out the rest of the longer one before it; close ends the line
    short = "[#####-----] 14/28 files"
    assert f"\r{short}{' ' * (len(long) - len(short))}\r" in drawn
    last = "[##########] 28/28 files"
    assert drawn.endswith(f"\r{last}{' ' * (len(unknown) - len(last))}\n")


def test_fetch_progress_in_a_log_is_one_line_per_file_downloaded() -> None:
    log = io.StringIO()
    with FetchProgress(file=log) as bar:
        bar(OVERALL_STAGE, 0, 3)
        bar(OVERALL_STAGE, 1, 3)  # present already: no line
        bar("train/01/01_01.amc", 0, 27100)
        bar("train/01/01_01.amc", 27100, 27100)
        bar(OVERALL_STAGE, 2, 3)
        bar("train/07/07.asf", 749, 749)
        bar(OVERALL_STAGE, 3, 3)
    assert log.getvalue() == "[2/3] train/01/01_01.amc 27.1 kB\n[3/3] train/07/07.asf 749 B\n"
    quiet = io.StringIO()
    off = FetchProgress(enabled=False, file=quiet)
    off(OVERALL_STAGE, 0, 1)
    off("x", 1, 1)
    off.close()
    assert quiet.getvalue() == ""


def test_cli_fetch_shows_progress_on_stderr(
    server: tuple[ServerState, str], test_data: Path, tmp_path: Path, runner: CliRunner
) -> None:
    state, url = server
    _serve_subjects(state, test_data, ["07"])
    args = ["datasets", "fetch", "cmu", "--to", str(tmp_path), "--base-url", url]
    r = runner.invoke(cli, [*args, "--subjects", "07", "--retry-wait", "0"])
    assert r.exit_code == 0, r.output
    assert r.stderr.splitlines() == [
        "[1/2] train/07/07.asf 749 B",
        "[2/2] train/07/07_05.amc 114 B",
    ]
    assert r.stdout.strip().endswith("2 files downloaded (863 bytes), 0 already present")

"""Download the CMU motion-capture files the standard suite and a default database need.

The files come from the CMU Graphics Lab site (``http://mocap.cs.cmu.edu/subjects``:
``SS/SS.asf`` and ``SS/SS_TT.amc``) and are laid out as the shared data folder is::

    DIR/cmu-mocap/train/SS/SS.asf, SS_TT.amc ...
    DIR/cmu-mocap/heldout/SS/...

The list (:data:`CMU_FILES`) is the ``train/`` and ``heldout/`` part of
``datasets/cmu-mocap/README.md`` of the shared data folder.

Strategy
--------
Each file is downloaded into a temporary file beside its destination
(:func:`posetrack.io.atomic.atomic_path`), checked by parsing it (an ASF with
:func:`posetrack.mocap.asf.read_asf`, an AMC with :func:`posetrack.mocap.amc.read_amc`
against its subject's ASF, which is fetched first), and only then renamed onto its
final name: a final name never holds a partial or invalid file.  A broken transfer
(connection error, or fewer bytes than the ``Content-Length`` announced) is resumed
with an HTTP ``Range`` request when the server answers ``206 Partial Content``, else
restarted; at most ``retries`` further attempts are made per file.  A file already
present and valid is skipped; one present but invalid is downloaded again.

Progress is reported at two levels through the ``progress(stage, done, total)``
callback (:mod:`posetrack.progress`): per file, as the stage ``part/SS/name`` with the
bytes received of the bytes announced (restarting from 0 when a transfer restarts), and
overall, as the stage :data:`OVERALL_STAGE` with the files done (downloaded or found
present) of the files of the plan.

The module imports no numeric library when it loads (the command line reads its
defaults): the mocap readers that check a file are imported when a file is checked.
"""

from __future__ import annotations

import http.client
import time
import urllib.error
import urllib.request
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from posetrack.errors import FetchError, MocapFormatError
from posetrack.io.atomic import atomic_path
from posetrack.progress import Progress, report

__all__ = [
    "CMU_BASE_URL",
    "CMU_FILES",
    "OVERALL_STAGE",
    "FetchError",
    "FetchItem",
    "FetchReport",
    "cmu_plan",
    "fetch_cmu",
]

#: Where the CMU site keeps the subjects' files.
CMU_BASE_URL = "http://mocap.cs.cmu.edu/subjects"

#: ``(part, subject, trials)`` of every subject fetched, in the shared folder's layout.
CMU_FILES: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("train", "01", ("01",)),
    ("train", "07", ("05",)),
    ("train", "09", ("06",)),
    ("train", "35", ("01",)),
    ("train", "49", ("18", "19", "20")),
    ("train", "83", ("26", "27", "29", "30")),
    ("train", "131", ("04",)),
    ("train", "135", ("06",)),
    ("heldout", "11", ("01",)),
    ("heldout", "16", ("15",)),
    ("heldout", "141", ("01", "04")),
)

#: The progress stage of the whole fetch: ``progress(OVERALL_STAGE, files_done, n_files)``.
OVERALL_STAGE = "cmu files"

_CHUNK = 64 * 1024


@dataclass(frozen=True)
class FetchItem:
    """One file to fetch.

    Attributes
    ----------
    label : str
        ``part/SS/name`` (e.g. ``train/01/01_01.amc``), for messages.
    url : str
    dest : Path
        Final path, ``DIR/cmu-mocap/part/SS/name``.
    asf : Path or None
        For an AMC, the destination of its subject's ASF; ``None`` for an ASF.
    """

    label: str
    url: str
    dest: Path
    asf: Path | None


@dataclass(frozen=True)
class FetchReport:
    """What :func:`fetch_cmu` did.

    Attributes
    ----------
    root : Path
        ``DIR/cmu-mocap``.
    downloaded : tuple of Path
        Files downloaded (and validated) by this call.
    skipped : tuple of Path
        Files already present and valid.
    bytes_downloaded : int
    """

    root: Path
    downloaded: tuple[Path, ...]
    skipped: tuple[Path, ...]
    bytes_downloaded: int


def cmu_plan(
    to: str | Path,
    *,
    base_url: str = CMU_BASE_URL,
    subjects: Sequence[str] | None = None,
) -> list[FetchItem]:
    """The files to fetch, each subject's ASF before its AMCs.

    Parameters
    ----------
    to : str or Path
        The data folder; files go to ``to/cmu-mocap/...``.
    base_url : str
        URL of the folder that holds ``SS/SS.asf`` and ``SS/SS_TT.amc``.
    subjects : sequence of str, optional
        Only these subjects (``"1"`` and ``"01"`` are the same); default all of
        :data:`CMU_FILES`.

    Raises
    ------
    FetchError
        A subject not in :data:`CMU_FILES`.
    """
    known = {s for _, s, _ in CMU_FILES}
    wanted: set[str] | None = None
    if subjects is not None:
        wanted = set()
        for s in subjects:
            norm = s.strip().lstrip("0").rjust(2, "0") if s.strip() else ""
            if norm not in known:
                order = ", ".join(sk for _, sk, _ in CMU_FILES)
                raise FetchError(f"unknown CMU subject {s!r} (known: {order})")
            wanted.add(norm)
    root = Path(to) / "cmu-mocap"
    base = base_url.rstrip("/")
    out: list[FetchItem] = []
    for part, subj, trials in CMU_FILES:
        if wanted is not None and subj not in wanted:
            continue
        folder = root / part / subj
        asf = folder / f"{subj}.asf"
        out.append(FetchItem(f"{part}/{subj}/{asf.name}", f"{base}/{subj}/{asf.name}", asf, None))
        for t in trials:
            name = f"{subj}_{t}.amc"
            out.append(
                FetchItem(f"{part}/{subj}/{name}", f"{base}/{subj}/{name}", folder / name, asf)
            )
    return out


def _check(path: Path, item: FetchItem) -> str | None:
    """``None`` if ``path`` parses as the item's kind of file, else the reason."""
    from posetrack.mocap.amc import read_amc
    from posetrack.mocap.asf import read_asf

    try:
        skel = read_asf(path if item.asf is None else item.asf)
        if item.asf is not None:
            read_amc(path, skel)
    except MocapFormatError as exc:
        return exc.reason if exc.line is None else f"line {exc.line}: {exc.reason}"
    return None


def _content_range_start(value: str | None) -> int | None:
    # "bytes 100-199/200" -> 100
    if not value or not value.startswith("bytes "):
        return None
    try:
        return int(value[6:].split("-", 1)[0])
    except ValueError:
        return None


def _transfer(
    item: FetchItem,
    tmp: Path,
    *,
    timeout_s: float,
    progress: Progress | None,
) -> tuple[bool, int]:
    """One attempt: append to (or restart) ``tmp``.  Returns (complete, bytes received)."""
    have = tmp.stat().st_size if tmp.exists() else 0
    req = urllib.request.Request(item.url, headers={"User-Agent": "posetrack-fetch"})
    if have:
        req.add_header("Range", f"bytes={have}-")
    got = 0
    with urllib.request.urlopen(req, timeout=timeout_s) as resp:
        status = int(resp.status)
        if status == 206 and _content_range_start(resp.headers.get("Content-Range")) != have:
            tmp.unlink(missing_ok=True)  # a range we did not ask for: start again
            return False, 0
        mode, start = ("ab", have) if status == 206 else ("wb", 0)
        length = resp.headers.get("Content-Length")
        total = start + int(length) if length is not None and length.isdigit() else None
        done = start
        report(progress, item.label, done, total or 0)
        with tmp.open(mode) as f:
            while True:
                block = resp.read(_CHUNK)
                if not block:
                    break
                f.write(block)
                got += len(block)
                done += len(block)
                report(progress, item.label, done, total or 0)
    return (total is None or done >= total), got


def _download(
    item: FetchItem,
    *,
    retries: int,
    timeout_s: float,
    backoff_s: float,
    progress: Progress | None,
) -> int:
    """Download, validate and rename one file; the number of bytes received."""
    received = 0
    with atomic_path(item.dest, suffix=".part") as tmp:
        tmp.unlink()  # atomic_path makes an empty file; start from nothing
        last = "no attempt made"
        ok = False
        attempts = 0
        for attempt in range(retries + 1):
            attempts = attempt + 1
            if attempt and backoff_s > 0:
                time.sleep(backoff_s * attempt)
            try:
                complete, got = _transfer(item, tmp, timeout_s=timeout_s, progress=progress)
                received += got
            except urllib.error.HTTPError as exc:
                last = f"HTTP {exc.code} {exc.reason}"
                if 400 <= exc.code < 500 and exc.code not in (408, 416, 429):
                    break  # not found, forbidden, ...: retrying will not help
                if exc.code == 416:  # our Range was refused: start again
                    tmp.unlink(missing_ok=True)
                continue
            except (urllib.error.URLError, http.client.HTTPException, OSError) as exc:
                reason = getattr(exc, "reason", None) or exc
                last = f"connection failed ({reason})"
                continue
            if complete:
                ok = True
                break
            last = "connection closed before the end of the file"
        if not ok:
            tries = "1 attempt" if attempts == 1 else f"{attempts} attempts"
            raise FetchError(f"{item.dest}: download of {item.url} failed ({tries}): {last}")
        bad = _check(tmp, item)
        if bad is not None:
            raise FetchError(
                f"{item.dest}: the file downloaded from {item.url} does not parse: {bad}"
            )
    return received


def fetch_cmu(
    to: str | Path,
    *,
    base_url: str = CMU_BASE_URL,
    subjects: Sequence[str] | None = None,
    retries: int = 3,
    timeout_s: float = 60.0,
    backoff_s: float = 1.0,
    progress: Progress | None = None,
) -> FetchReport:
    """Download, check and lay out the CMU files (module docstring).

    Parameters
    ----------
    to : str or Path
        The data folder (files go to ``to/cmu-mocap/{train,heldout}/SS/``).
    base_url : str
        URL of the CMU ``subjects`` folder (a mirror, or a local test server).
    subjects : sequence of str, optional
        Only these subjects; default all of :data:`CMU_FILES`.
    retries : int
        Further attempts per file after a broken or failed transfer.
    timeout_s : float
        Socket timeout of each request, seconds.
    backoff_s : float
        Wait before retry ``k`` is ``k * backoff_s`` seconds.
    progress : callable, optional
        ``progress(label, bytes_done, bytes_total)`` while a file downloads (``label``
        is ``part/SS/name``; ``bytes_total`` 0 when the server does not say; from 0
        again when a transfer restarts), and ``progress(OVERALL_STAGE, files_done,
        n_files)`` before the first file and after each one, downloaded or skipped.

    Returns
    -------
    FetchReport

    Raises
    ------
    FetchError
        One line naming the file: the download failed after the retries, or the file
        does not parse.  Nothing is left under its final name; files fetched before it
        stay.
    """
    if retries < 0:
        raise ValueError(f"retries must be >= 0, got {retries}")
    plan = cmu_plan(to, base_url=base_url, subjects=subjects)
    downloaded: list[Path] = []
    skipped: list[Path] = []
    n_bytes = 0
    report(progress, OVERALL_STAGE, 0, len(plan))
    for k, item in enumerate(plan):
        if item.dest.is_file() and _check(item.dest, item) is None:
            skipped.append(item.dest)
        else:
            n_bytes += _download(
                item, retries=retries, timeout_s=timeout_s, backoff_s=backoff_s, progress=progress
            )
            downloaded.append(item.dest)
        report(progress, OVERALL_STAGE, k + 1, len(plan))
    return FetchReport(Path(to) / "cmu-mocap", tuple(downloaded), tuple(skipped), n_bytes)

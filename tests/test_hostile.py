"""Every hostile input ends in underact's own error, within a time bound, without a traceback (issue 11, item 6).

The corpus lives in tests/data/hostile/ (written by its make_corpus.py; expected.json names a
fragment each message must contain). Each case runs the command its file name selects,
in this process, under an alarm.
"""

from __future__ import annotations

import json
import resource
import signal
from collections.abc import Iterator
from pathlib import Path
from types import FrameType

import pytest

from helpers import ROOT
from underact.verify.cli import main

HOSTILE = ROOT / "tests" / "data" / "hostile"
EXPECTED: dict[str, str] = json.loads((HOSTILE / "expected.json").read_text(encoding="utf-8"))
BOUND_S = 30  # per case; the slowest takes about 4 s on a loaded 2-core machine
PEAK_RSS_BYTES = 6 * 2**30  # of the worker process after its cases


def argv_for(path: Path, tmp: Path) -> list[str]:
    """The command line a case's surface selects (see make_corpus.py)."""
    surface = path.name.split("--")[0]
    if surface in ("model", "urdf"):
        return ["derive", str(path)]
    if surface == "scenario":
        return ["simulate", str(path), "--out", str(tmp / "sim")]
    if surface == "campaign":
        return ["campaign", str(path), "--out", str(tmp / "campaign")]
    if surface == "coriolis":
        return ["verify", "acrobot", "--coriolis", str(path), "--only", "skew_symmetry"]
    if surface == "bounds":
        return ["verify", "acrobot", "--bounds", str(path), "--only", "uncertainty_bounds", "--samples", "200"]
    if surface == "cli":
        (tmp / "file.txt").write_text("x")
        (tmp / "dangling.toml").symlink_to(tmp / "gone")
        return [a.replace("{tmp}", str(tmp)) for a in json.loads(path.read_text())]
    raise AssertionError(f"unknown surface in {path.name}")


class Hang(Exception):
    pass


@pytest.fixture
def alarm() -> Iterator[None]:
    def on_alarm(signum: int, frame: FrameType | None) -> None:
        raise Hang(f"no answer within {BOUND_S} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(BOUND_S)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def test_corpus_is_large_and_every_case_has_an_expectation() -> None:
    files = sorted(p.name for p in HOSTILE.glob("*--*"))
    assert len(files) >= 150 and files == sorted(EXPECTED)
    surfaces = {f.split("--")[0] for f in files}
    assert surfaces == {"model", "urdf", "scenario", "campaign", "coriolis", "bounds", "cli"}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_hostile_input_ends_in_underacts_error(
    name: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    alarm: None,
) -> None:
    monkeypatch.setenv("UNDERACT_CACHE_DIR", str(ROOT / "build" / "test-cache"))
    monkeypatch.chdir(tmp_path)
    marker = Path("/tmp/underact-pwned")
    try:
        code = main(argv_for(HOSTILE / name, tmp_path))
    except SystemExit as stop:  # argparse's own exit on a bad option value
        code = stop.code if isinstance(stop.code, int) else 2
    err = capsys.readouterr().err
    assert code == 2, f"exit {code}: {err[-1500:]}"
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.startswith("underact: error:")]
    assert len(lines) == 1, err[-1500:]
    assert EXPECTED[name].lower() in lines[0].lower(), lines[0]
    assert not marker.exists()
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 < PEAK_RSS_BYTES

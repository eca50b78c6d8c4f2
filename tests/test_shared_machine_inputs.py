"""Inputs and outputs on shared machines (issue 27): names that would escape or break C, cache entries that are not
files, outputs that change under the writer or cannot be renamed, files made with the user's umask, constants
that would take sympy minutes."""

from __future__ import annotations

import os
import stat
import subprocess
import threading
import time
from pathlib import Path

import pytest

import underact as ua
from helpers import ROOT, derived
from underact.derive import cache, outdir
from underact.derive.codegen.generate import generate
from underact.derive.errors import ModelError, OutputRefused
from underact.verify.cli import main

CORPUS = ROOT / "tests" / "data" / "corpus"


def _model_file(tmp_path: Path, old: str, new: str) -> Path:
    path = tmp_path / "model.toml"
    text = (CORPUS / "acrobot.toml").read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize("name", ["arm__v2", "arm_", "arm-"])
def test_a_model_name_casadi_would_refuse_is_an_input_error_with_the_fix(name: str, tmp_path: Path) -> None:
    text = (CORPUS / "acrobot.toml").read_text()
    first = next(line for line in text.splitlines() if line.startswith("name = "))
    path = _model_file(tmp_path, first, f'name = "{name}"')
    with pytest.raises(ModelError, match="double or trailing underscore") as err:
        ua.load(str(path))
    assert "arm_v2" in str(err.value) or "'arm'" in str(err.value)


def test_a_urdf_robot_name_with_double_underscores_becomes_a_c_prefix(tmp_path: Path) -> None:
    urdf = (ROOT / "tests" / "data" / "robots" / "public" / "Acrobot.urdf").read_text()
    assert '<robot name="Acrobot"' in urdf
    path = tmp_path / "arm.urdf"
    path.write_text(urdf.replace('<robot name="Acrobot"', '<robot name="arm__v2_"'))
    model = ua.load(str(path), passive=["shoulder"])
    assert model.name == "arm_v2"


@pytest.mark.parametrize("name", ["x/../../../../p", "../up", "a b", ".hidden", "a..b", "/abs"])
def test_a_scenario_name_that_would_leave_the_working_folder_is_refused(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    scenario = tmp_path / "s.toml"
    scenario.write_text(f'name = "{name}"\nmodel = "acrobot"\n[controller]\ntype = "lqr"\n[campaign]\nsamples = 2\n')
    monkeypatch.chdir(tmp_path)
    before = sorted(p.name for p in tmp_path.parent.iterdir())
    assert main(["campaign", str(scenario)]) == 2
    message = capsys.readouterr().err
    assert "becomes part of a file or folder name" in message and "(fix: e.g." in message, message
    assert sorted(p.name for p in tmp_path.parent.iterdir()) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


@pytest.fixture
def cache_entry(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The path the acrobot's cache entry has, in a fresh cache folder."""
    monkeypatch.setenv("UNDERACT_CACHE_DIR", str(tmp_path / "cache"))
    from underact.derive.models import get
    from underact.derive.resolve import resolve

    path = cache.entry_path(resolve(get("acrobot")))
    path.parent.mkdir(parents=True)
    return path


def _derive_within(seconds: float) -> tuple[bool, float]:
    from underact.derive.lagrange import derive_model
    from underact.derive.models import get

    t0 = time.monotonic()
    _, hit = cache.cached_derive(get("acrobot"), derive_model)
    return hit, time.monotonic() - t0


@pytest.mark.parametrize("kind", ["symlink to /dev/zero", "fifo", "folder", "huge"])
def test_a_cache_entry_that_is_not_a_small_regular_file_is_derived_again(cache_entry: Path, kind: str) -> None:
    """A link to /dev/zero (read forever), a FIFO (blocks), a folder, a sparse file over the bound: none is read;
    the model is derived again in the usual time."""
    if kind == "symlink to /dev/zero":
        cache_entry.symlink_to("/dev/zero")
    elif kind == "fifo":
        os.mkfifo(cache_entry)
    elif kind == "folder":
        cache_entry.mkdir()
    else:
        with cache_entry.open("wb") as f:
            f.truncate(cache.MAX_ENTRY_BYTES + 1)
    result: dict[str, tuple[bool, float]] = {}
    worker = threading.Thread(target=lambda: result.setdefault("r", _derive_within(60)), daemon=True)
    worker.start()
    worker.join(timeout=120)
    assert "r" in result, f"a cache entry that is a {kind} hung the derivation"
    hit, seconds = result["r"]
    assert not hit and seconds < 60


def test_read_regular_refuses_what_is_not_a_regular_file(tmp_path: Path) -> None:
    good = tmp_path / "ok.json"
    good.write_bytes(b"x" * 100)
    assert cache.read_regular(good, 100) == b"x" * 100
    with pytest.raises(OSError, match="larger than"):
        cache.read_regular(good, 99)
    link = tmp_path / "link"
    link.symlink_to(good)
    with pytest.raises(OSError):
        cache.read_regular(link, 1000)  # not followed, even to a regular file


def test_a_file_added_to_the_output_while_generate_runs_is_kept(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Between the check and the swap another program writes into --out: the swap is undone, the file stays, the
    refusal names it."""
    out = tmp_path / "out"
    model = derived("acrobot")
    generate(model, out)
    real_swap = outdir.swap_in

    def late_writer(tmp: Path, target: Path, *, force: bool = False) -> None:
        (target / "notes.txt").write_text("mine")  # arrives while the new output is complete but not yet in place
        real_swap(tmp, target, force=force)

    monkeypatch.setattr(outdir, "swap_in", late_writer)
    with pytest.raises(OutputRefused, match=r"gained files while the output was being written \(notes\.txt\)"):
        generate(model, out)
    assert (out / "notes.txt").read_text() == "mine" and (out / "manifest.json").is_file()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out.")]  # no temporary folder left


def _mount_tmpfs(where: Path) -> bool:
    where.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "tmpfs", str(where)], capture_output=True, check=False)
    return done.returncode == 0


def _write_into_mount_point(out: Path) -> None:
    model = derived("acrobot")
    first = generate(model, out)
    (out / "acrobot_old_extra.c").write_text("/* from an earlier output */")
    manifest = (out / "manifest.json").read_text()
    (out / "manifest.json").write_text(manifest.replace('"files": {', '"files": {\n    "acrobot_old_extra.c": "x",', 1))
    second = generate(model, out)
    assert sorted(p.name for p in out.iterdir()) == sorted(second.files)  # the stale file went, nothing else
    assert first.files == second.files
    assert not [p for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")]


def test_a_mount_point_is_written_in_place(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A container volume cannot be renamed: its files are replaced one by one (each atomically), files the
    previous output listed and this one does not are removed, nothing is left beside it. Here the mount is
    simulated (os.path.ismount says so) where the machine does not let the test mount a tmpfs."""
    out = tmp_path / "vol"
    if _mount_tmpfs(out):
        try:
            _write_into_mount_point(out)
        finally:
            subprocess.run(["umount", str(out)], check=False)
        return
    real = os.path.ismount
    monkeypatch.setattr(os.path, "ismount", lambda p: Path(p) == out or real(p))
    out.rmdir()
    _write_into_mount_point(out)


def test_outputs_are_made_with_the_users_umask(tmp_path: Path) -> None:
    previous = os.umask(0o027)
    try:
        out = tmp_path / "g"
        generate(derived("acrobot"), out)
        cache.write_atomic(tmp_path / "a.json", b"{}")
    finally:
        os.umask(previous)
    assert stat.S_IMODE(out.stat().st_mode) == 0o750
    assert stat.S_IMODE((out / "manifest.json").stat().st_mode) == 0o640
    assert stat.S_IMODE((tmp_path / "a.json").stat().st_mode) == 0o640


@pytest.mark.parametrize(
    ("mass", "message"),
    [
        ("m1*exp(exp(exp(100)))", "not a finite double"),
        ("exp(exp(exp(100*m1)))", "not a finite real number"),
        ("m1*exp(800)", "not a finite double"),
    ],
)
def test_an_overflowing_constant_is_refused_in_well_under_a_second(
    mass: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _model_file(tmp_path, 'mass = "m1"', f'mass = "{mass}"')
    t0 = time.monotonic()
    assert main(["derive", str(path)]) == 2
    assert time.monotonic() - t0 < 1.0
    assert message in capsys.readouterr().err

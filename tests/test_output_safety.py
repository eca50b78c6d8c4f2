"""``generate --out`` never deletes what the project did not write (regression tests of issue 11, item 1)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import derived, run
from underact.derive import outdir
from underact.derive.codegen.generate import generate
from underact.derive.errors import OutputRefused


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_foreign_folder_is_refused_and_kept(tmp_path: Path) -> None:
    out = tmp_path / "mine"
    (out / "sub").mkdir(parents=True)
    (out / "thesis.tex").write_text("years of work")
    (out / "sub" / "data.csv").write_text("1,2,3")
    before = _tree(out)
    with pytest.raises(OutputRefused, match=r"not a previous output.*thesis\.tex.*--force"):
        generate(derived("acrobot"), out)
    assert _tree(out) == before
    assert [p.name for p in tmp_path.iterdir()] == ["mine"]  # no temporary left behind


def test_foreign_file_added_to_a_previous_output_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "acrobot"
    generate(derived("acrobot"), out)
    (out / "my_notes.txt").write_text("keep me")
    (out / "libacrobot.a").write_bytes(b"!<arch>\n")  # a build product of the generated Makefile: ours
    with pytest.raises(OutputRefused, match=r"my_notes\.txt"):
        generate(derived("acrobot"), out)
    assert (out / "my_notes.txt").read_text() == "keep me"


@pytest.mark.slow
def test_previous_output_is_replaced_and_force_replaces_a_foreign_folder(tmp_path: Path) -> None:
    out = tmp_path / "acrobot"
    generate(derived("acrobot"), out)
    (out / "acrobot_params.h").write_text("stale")
    (out / ".precision-float").write_text("")
    generate(derived("acrobot"), out)  # a previous output plus build products: replaced without --force
    assert "do not edit" in (out / "acrobot_params.h").read_text()
    assert not (out / ".precision-float").exists()
    (out / "extra.txt").write_text("x")
    generate(derived("acrobot"), out, force=True)
    assert not (out / "extra.txt").exists()


def test_a_file_at_out_is_refused_untouched(tmp_path: Path) -> None:
    out = tmp_path / "report.pdf"
    out.write_bytes(b"%PDF-1.7 precious")
    with pytest.raises(OutputRefused, match="is a file"):
        generate(derived("acrobot"), out, force=True)
    assert out.read_bytes() == b"%PDF-1.7 precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.pdf"]


def test_symlink_is_followed_and_kept(tmp_path: Path) -> None:
    target = tmp_path / "real"
    target.mkdir()
    link = tmp_path / "link"
    link.symlink_to(target)
    generate(derived("acrobot"), link)
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert (target / "acrobot_dynamics.c").exists()
    generate(derived("acrobot"), link)  # again through the link: the target is updated
    assert link.is_symlink() and (target / "manifest.json").exists()


def test_dangling_symlink_is_refused(tmp_path: Path) -> None:
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "nowhere")
    with pytest.raises(OutputRefused, match="does not exist"):
        generate(derived("acrobot"), link)


def test_leftovers_of_a_killed_run_are_cleaned_and_an_interrupted_swap_is_undone(tmp_path: Path) -> None:
    out = tmp_path / "acrobot"
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True, check=True
    )
    pid = dead.stdout.strip()  # a process that has exited
    partial = tmp_path / ".acrobot.partial-x1"
    partial.mkdir()
    (partial / outdir.OWNER).write_text(pid)
    old = tmp_path / ".acrobot.old-x2"
    (old / "folder").mkdir(parents=True)
    (old / outdir.OWNER).write_text(pid)
    (old / "folder" / "kept.txt").write_text("the folder a kill -9 left between the two renames")
    live = tmp_path / ".acrobot.partial-x3"
    live.mkdir()
    (live / outdir.OWNER).write_text(str(os.getpid()))  # a run still going: left alone
    outdir.clean_leftovers(outdir.resolve_target(out))
    assert not partial.exists() and not old.exists() and live.exists()
    assert (out / "kept.txt").read_text().startswith("the folder")


@pytest.mark.slow
def test_cli_refuses_dot_and_prints_no_traceback(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("x")
    r = run("generate", "acrobot", "--out", ".", cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and "notes.txt" in r.stderr and "--force" in r.stderr
    assert (tmp_path / "notes.txt").read_text() == "x"


@pytest.mark.slow
def test_cli_generate_into_previous_output_twice(tmp_path: Path) -> None:
    r1 = run("generate", "acrobot", "--out", str(tmp_path / "g"))
    r2 = run("generate", "acrobot", "--out", str(tmp_path / "g"))
    assert r1.returncode == 0 and r2.returncode == 0, r2.stderr
    assert json.loads((tmp_path / "g" / "manifest.json").read_text())["written_by"] == "underact generate"

"""The docs site: it builds with ``mkdocs build --strict``, and every block of its tutorials runs as written.

A tutorial is read in order: a block with ``title="FILE"`` is that file's text, a ``console`` block's lines
``$ …`` are commands, a ``python`` block is a script run where it stands. They become one bash script run in
an empty folder (``set -euo pipefail``: the first command that fails fails the test), so shell variables
carry from block to block as they would in the reader's terminal.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from helpers import ROOT

DOCS = ROOT / "docs"
TUTORIALS = sorted((DOCS / "tutorials").glob("*.md"))
FENCE = re.compile(r'^```(?P<lang>[\w-]*)(?: title="(?P<title>[^"]+)")?\n(?P<body>.*?)^```$', re.M | re.S)


@dataclass(frozen=True)
class Block:
    lang: str
    title: str | None
    body: str


def blocks(page: Path) -> list[Block]:
    return [Block(m["lang"], m["title"], m["body"]) for m in FENCE.finditer(page.read_text(encoding="utf-8"))]


def commands(page: Path) -> list[str]:
    return [ln[2:] for b in blocks(page) if b.lang == "console" for ln in b.body.splitlines() if ln.startswith("$ ")]


def script(page: Path) -> str:
    """The page as one bash script: files written, commands and Python blocks run, in the page's order."""
    out = ["set -euo pipefail"]
    for k, b in enumerate(blocks(page)):
        if b.title:
            out.append(f"cat > {shlex.quote(b.title)} <<'UNDERACT_DOC_EOF'\n{b.body}UNDERACT_DOC_EOF")
        elif b.lang == "console":
            out += [ln[2:] for ln in b.body.splitlines() if ln.startswith("$ ")]
        elif b.lang == "python":
            out.append(f"cat > _block{k}.py <<'UNDERACT_DOC_EOF'\n{b.body}UNDERACT_DOC_EOF")
            out.append(f"{shlex.quote(sys.executable)} _block{k}.py")
    return "\n".join(out) + "\n"


def test_every_tutorial_has_commands_and_each_is_a_valid_command_line() -> None:
    """Fast: each ``$ underact …`` line of a tutorial parses (a renamed flag breaks the page here first)."""
    from underact.verify.cli import build_parser

    parser = build_parser()
    assert len(TUTORIALS) >= 4, TUTORIALS
    for page in TUTORIALS:
        lines = commands(page)
        assert lines, page.name
        for line in lines:
            if not line.startswith("underact "):
                continue
            words = shlex.split(re.sub(r'"\$(\w+)"', r"\1", line))  # a shell variable stands for one word
            parser.parse_args(words[1:])  # exits 2 on a bad command line, failing the test


@pytest.mark.slow
@pytest.mark.parametrize("page", TUTORIALS, ids=[p.stem for p in TUTORIALS])
def test_the_tutorial_runs_as_written(page: Path, tmp_path: Path) -> None:
    if any("underact firmware" in c for c in commands(page)) and (
        shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None
    ):
        pytest.skip("the tutorial runs the firmware command: no Cortex-M toolchain or QEMU here")
    work = tmp_path / "work"
    work.mkdir()
    (work / "run.sh").write_text(script(page))
    bindir = Path(sys.executable).parent  # the `underact` of this interpreter's install
    env = {"PATH": f"{bindir}:/usr/local/bin:/usr/bin:/bin", "HOME": str(tmp_path), "UNDERACT_CACHE_DIR": str(tmp_path)}
    r = subprocess.run(["bash", "run.sh"], cwd=work, env=env, capture_output=True, text=True, timeout=900, check=False)
    assert r.returncode == 0, f"{page.name}: exit {r.returncode}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    for b in blocks(page):
        if b.title:
            assert (work / b.title).read_text() == b.body, b.title


@pytest.mark.slow
def test_the_site_builds_strictly(tmp_path: Path) -> None:
    """``mkdocs build --strict``: no broken link, no page outside the navigation, the API reference found."""
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    site = tmp_path / "site"
    r = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
        env={**__import__("os").environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert r.returncode == 0, r.stderr[-4000:]
    cli = (site / "reference" / "cli" / "index.html").read_text()
    assert "underact firmware" in cli and "examples:" in cli
    api = (site / "reference" / "api" / "index.html").read_text()
    for name in ("load", "verify", "generate", "validate", "campaign", "firmware"):
        assert f"underact.{name}" in api, name
    errata = (site / "explanation" / "errata" / "index.html").read_text()
    assert "ξ-law" in errata or "erratum" in errata.lower()

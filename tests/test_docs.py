"""The docs site: it builds with ``mkdocs build --strict``, and every block of its tutorials runs as written.

A tutorial is read in order: a block with ``title="FILE"`` is that file's text, a ``console`` block's lines
``$ …`` are commands, a ``python`` block is a script run where it stands. They become one bash script run in
an empty folder (``set -euo pipefail``: the first command that fails fails the test), so shell variables
carry from block to block as they would in the reader's terminal.
"""

from __future__ import annotations

import json
import os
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


def nav_order() -> list[Path]:
    """The tutorials in the site's navigation order (mkdocs.yml): a reader follows them in one folder."""
    text = (ROOT / "mkdocs.yml").read_text()
    order = re.findall(r"tutorials/([\w-]+)\.md", text)
    assert sorted(order) == sorted(p.stem for p in TUTORIALS), (order, TUTORIALS)
    return [DOCS / "tutorials" / f"{stem}.md" for stem in order]


@pytest.mark.slow
def test_the_tutorials_run_as_written_in_one_folder(tmp_path: Path) -> None:
    pages = nav_order()
    if any("underact firmware" in c for p in pages for c in commands(p)) and (
        shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None
    ):
        pytest.skip("the tutorials run the firmware command: no Cortex-M toolchain or QEMU here")
    work = tmp_path / "work"
    work.mkdir()
    bindir = Path(sys.executable).parent  # the `underact` of this interpreter's install
    path = f"{bindir}:{os.environ.get('PATH', '/usr/bin:/bin')}"
    env = {**os.environ, "PATH": path, "UNDERACT_CACHE_DIR": str(tmp_path)}
    for page in pages:
        (work / f"{page.stem}.sh").write_text(script(page))
        r = subprocess.run(
            ["bash", f"{page.stem}.sh"], cwd=work, env=env, capture_output=True, text=True, timeout=900, check=False
        )
        assert r.returncode == 0, f"{page.name}: exit {r.returncode}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
        for b in blocks(page):
            if b.title:
                assert (work / b.title).read_text() == b.body, (page.name, b.title)
    # what they wrote has the documented format (docs/reference/files.md renders these classes' schemas)
    from pydantic import TypeAdapter

    from underact.derive.codegen.manifest import Manifest
    from underact.verify.campaign.loop import SampleOutcome
    from underact.verify.compiled.firmware import FirmwareReport
    from underact.verify.design import DesignFile

    reports = sorted(work.glob("*/report.json"))
    assert reports, sorted(p.name for p in work.iterdir())
    for report in reports:
        TypeAdapter(FirmwareReport).validate_python(json.loads(report.read_text()))
    manifests = sorted(work.glob("**/manifest.json"))
    assert manifests
    for manifest in manifests:
        TypeAdapter(Manifest).validate_json(manifest.read_bytes())
    TypeAdapter(DesignFile).validate_json((work / "cart_design" / "design.json").read_bytes())
    samples = json.loads((work / "cart_campaign" / "campaign.json").read_text())["samples"]
    assert samples and all(TypeAdapter(SampleOutcome).validate_python(x) for x in samples)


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
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert r.returncode == 0, r.stderr[-4000:]
    cli = (site / "reference" / "cli" / "index.html").read_text()
    assert "underact firmware" in cli and "examples:" in cli
    api = (site / "reference" / "api" / "index.html").read_text()
    for name in ("load", "verify", "generate", "validate", "campaign", "firmware"):
        assert f"underact.{name}" in api, name
    errata = (site / "explanation" / "errata" / "index.html").read_text()
    assert "ξ-law" in errata or "erratum" in errata.lower()


def test_the_readme_is_a_short_guide_whose_links_resolve() -> None:
    """README ≤ 200 lines; its Quick start is the two commands CI and a newcomer run; every relative link names a
    file of the repository; the errata the docstrings cite are there."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 200
    quick = re.search(r"## Quick start\n\n```\n(.*?)```", text, re.S)
    assert quick and quick.group(1).splitlines() == [
        "pip install . && underact build",
        'pip install ".[test]" && python -m pytest',
    ]
    links = re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text)
    local = [link for link in links if "://" not in link]
    assert local and all((ROOT / link).exists() for link in local), [x for x in local if not (ROOT / x).exists()]
    assert all(f"| {k} |" in text for k in range(1, 13)), "the 12 paper errata"

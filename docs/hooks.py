"""MkDocs hooks of the docs site (mkdocs.yml): pages whose text comes from the code, never typed by hand.

- ``<!-- underact:cli -->`` becomes every command's ``--help``, rendered from the parser itself;
- ``<!-- underact:scenarios -->`` becomes the table of built-in scenarios (``underact scenarios``);
- ``<!-- underact:readme SECTION -->`` becomes that ``## SECTION`` of the README (the paper's errata live there,
  where the docstrings cite them);
- ``<!-- underact:schema MODULE:CLASS -->`` becomes the JSON Schema of that pydantic model or dataclass (the
  class that reads or writes the file);
- ``<!-- underact:results campaigns -->`` and ``<!-- underact:results dynamics -->`` become the Results pages'
  tables, rendered from the records ``underact results`` wrote in ``docs/results`` (:mod:`underact.verify.results`).

The API reference (mkdocstrings) reads the package's source: ``underact`` is ``verify/_top`` with ``derive``,
``verify`` and ``codegen_templates`` beside it only once installed, so :func:`on_startup` lays the same tree out
under ``build/docs-src`` (links, nothing copied) for griffe to read.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
SOURCE = ROOT / "build" / "docs-src"


def _lay_out_source() -> None:
    """build/docs-src/underact: __init__.py and the three subpackages, as symbolic links into the repository."""
    pkg = SOURCE / "underact"
    pkg.mkdir(parents=True, exist_ok=True)
    links = {"__init__.py": ROOT / "verify" / "_top" / "__init__.py"}
    links.update({name: ROOT / name for name in ("derive", "verify", "codegen_templates")})
    for name, target in links.items():
        link = pkg / name
        if link.is_symlink() and link.resolve() == target.resolve():
            continue
        if link.is_symlink():
            link.unlink()
        link.symlink_to(target)


_lay_out_source()  # at import: mkdocstrings reads its paths before any event runs


def on_startup(**_: Any) -> None:
    _lay_out_source()


def _cli_reference() -> str:
    from underact.verify.cli import build_parser

    parser = build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    helps = {a.dest: a.help for a in subparsers._choices_actions}
    out = ["```text", parser.format_help().rstrip(), "```", ""]
    for name, sub in subparsers.choices.items():
        out += [f"## `underact {name}`", "", helps.get(name) or "", ""]
        out += ["```text", sub.format_help().rstrip(), "```", ""]
    return "\n".join(out)


def _scenarios() -> str:
    from underact.verify.closedloop.scenario import scenario_infos

    rows = ["| scenario | kind | model | controller | what it runs | command |", "|" + " --- |" * 6]
    for info in scenario_infos():
        cells = (info.name, info.kind.value, info.model, info.controller, info.description, f"`{info.command()}`")
        rows.append("| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |")
    return "\n".join(rows)


def _readme_section(title: str) -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    match = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", text, flags=re.M | re.S)
    if match is None:
        raise ValueError(f"README.md has no section '## {title}' (docs hook <!-- underact:readme {title} -->)")
    return match.group(1).strip()


def _schema(target: str) -> str:
    import importlib
    import json

    from pydantic import TypeAdapter

    module, _, name = target.partition(":")
    cls = getattr(importlib.import_module(module), name)
    return "```json\n" + json.dumps(TypeAdapter(cls).json_schema(), indent=1, ensure_ascii=False) + "\n```"


RESULTS = ROOT / "docs" / "results"


def _results(what: str) -> str:
    from underact.verify import results

    render = {
        "campaigns": results.campaigns_markdown,
        "dynamics": results.dynamics_markdown,
        "derive": results.derive_markdown,
    }
    if what not in render:
        raise ValueError(f"<!-- underact:results {what} -->: no such results table ({', '.join(render)})")
    return render[what](RESULTS)


def on_page_markdown(markdown: str, **_: Any) -> str:
    markdown = re.sub(r"<!-- underact:results (\S+) -->", lambda m: _results(m.group(1)), markdown)
    markdown = re.sub(r"<!-- underact:schema (\S+) -->", lambda m: _schema(m.group(1)), markdown)
    markdown = markdown.replace("<!-- underact:cli -->", _cli_reference()) if "underact:cli" in markdown else markdown
    if "<!-- underact:scenarios -->" in markdown:
        markdown = markdown.replace("<!-- underact:scenarios -->", _scenarios())
    return re.sub(r"<!-- underact:readme (.+?) -->", lambda m: _readme_section(m.group(1)), markdown)

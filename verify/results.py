"""The results pages' data: records that the commands write and the docs site renders, never typed by hand.

``underact results campaigns --out docs/results`` runs every built-in campaign scenario at its own samples
and seed (the acceptance seeds: no design or tuning stage ranked on them) and writes one
:class:`CampaignRecord` per scenario, ``campaigns/<scenario>.json``; ``underact results dynamics --out
docs/results`` runs ``underact bench dynamics`` and writes its rows as a :class:`DynamicsRecord`,
``dynamics.json``; ``underact results derive`` runs ``underact bench derive`` (:class:`DeriveRecord`,
``derive.json``). Each record carries a :class:`Stamp`: when it was measured, with which version and source,
on what machine. ``docs/hooks.py`` renders the Results pages from these files alone
(:func:`campaigns_markdown`, :func:`dynamics_markdown`, :func:`derive_markdown`), escaping the text they hold; a
file that does not parse as its record stops the
build.

A record file is written atomically, and only over a file that is itself a record (``writer`` is
:data:`WRITER`): anything else at that path is refused, never replaced.
"""

from __future__ import annotations

import datetime
import html
import json
import os
import platform
import subprocess
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Final, Literal, TypeVar

from pydantic import TypeAdapter, ValidationError

from underact.derive.cache import write_atomic
from underact.derive.errors import ModelError, OutputRefused
from underact.derive.outdir import json_written_by
from underact.derive.version import __version__
from underact.verify.bench import DeriveRow
from underact.verify.outputs import CampaignTotals

if TYPE_CHECKING:
    from underact.verify.bench import DeriveBench
    from underact.verify.campaign.run import CampaignResult
    from underact.verify.dynamics_bench import DynamicsBench

WRITER: Final = "underact results"
RECORD_BYTES = 5_000_000  # a record is a few kB; anything larger at that path is not one
ROOT = Path(__file__).resolve().parent.parent  # the source tree (a git checkout when developing)

R = TypeVar("R")


@dataclass(frozen=True)
class Stamp:
    """When and where a result was measured: the date (UTC, ISO 8601), underact's version, the source's git
    commit (``installed`` outside a checkout; ``+changes`` when the checkout had uncommitted changes), Python, the
    platform, the CPU model and its number of cores."""

    date: str
    underact: str
    source: str
    python: str
    platform: str
    cpu: str
    cores: int


def _git(*args: str) -> str | None:
    try:
        done = subprocess.run(
            ["git", "-C", str(ROOT), *args], capture_output=True, text=True, timeout=10, check=True
        )  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip()


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).replace(microsecond=0).isoformat()


def stamp() -> Stamp:
    """This run's :class:`Stamp`."""
    commit = _git("rev-parse", "HEAD") if (ROOT / ".git").exists() else None
    if commit:
        dirty = _git("status", "--porcelain", "--untracked-files=no")
        source = commit + ("+changes" if dirty else "")
    else:
        source = "installed"
    return Stamp(
        date=_now(),
        underact=__version__,
        source=source,
        python=platform.python_version(),
        platform=f"{platform.system()} {platform.release()} {platform.machine()}",
        cpu=_cpu(),
        cores=os.cpu_count() or 1,
    )


@dataclass(frozen=True)
class CampaignRecord:
    """One campaign's figures (``campaigns/<scenario>.json``): the scenario, what it runs and on which rig, the
    criterion, its seed, and its totals as ``campaign.json`` has them (:class:`~underact.verify.outputs.
    CampaignTotals`: samples, successes, the rate with its 95 % Wilson interval, settle-time percentiles [s], …)."""

    writer: Literal["underact results"]
    stamp: Stamp
    scenario: str
    description: str
    model: str
    controller: str
    criterion: str
    conditions: dict[str, str]
    seed: int
    totals: CampaignTotals


def campaign_record(result: CampaignResult, description: str = "", when: Stamp | None = None) -> CampaignRecord:
    """The record of a finished campaign."""
    from underact.verify.campaign.report import conditions, criterion

    return CampaignRecord(
        writer=WRITER,
        stamp=when or stamp(),
        scenario=result.setup.name,
        description=description,
        model=result.setup.model.name,
        controller=result.setup.law.name,
        criterion=criterion(result),
        conditions=dict(conditions(result)),
        seed=result.setup.config.seed,
        totals=result.totals(),
    )


@dataclass(frozen=True)
class DynamicsRecord:
    """``underact bench dynamics``'s rows (``dynamics.json``): CPU ns per call of the generated FD, ID and H beside
    Pinocchio's (traced in CasADi and emitted as C with ``against = "pinocchio-casadi"``, and its header-only
    templates), measured side by side in one run; ``iters`` calls per measurement."""

    writer: Literal["underact results"]
    stamp: Stamp
    against: str
    iters: int
    pinocchio: str
    casadi: str
    rows: list[dict[str, object]]


def dynamics_record(bench: DynamicsBench, when: Stamp | None = None) -> DynamicsRecord:
    """The record of a finished dynamics benchmark."""
    return DynamicsRecord(
        writer=WRITER,
        stamp=when or stamp(),
        against=bench.against.value,
        iters=bench.iters,
        pinocchio=bench.pinocchio,
        casadi=bench.casadi,
        rows=[r.as_dict() for r in bench.rows],
    )


@dataclass(frozen=True)
class DeriveRecord:
    """``underact bench derive``'s rows (``derive.json``, each a :class:`~underact.verify.bench.DeriveRow`):
    derivation time against sympy.physics.mechanics, measured side by side in one run; ``cap`` [s] per mechanics
    run."""

    writer: Literal["underact results"]
    stamp: Stamp
    sympy: str
    cap: float
    rows: list[DeriveRow]


def derive_record(bench: DeriveBench, when: Stamp | None = None) -> DeriveRecord:
    """The record of a finished derivation benchmark."""
    return DeriveRecord(writer=WRITER, stamp=when or stamp(), sympy=bench.sympy, cap=bench.cap, rows=bench.rows)


def check_replaceable(path: Path) -> None:
    """Refuse ``path`` unless it is absent or a record (a symbolic link is refused too: it points elsewhere)."""
    if path.is_symlink() or (path.exists() and not (path.is_file() and json_written_by(path, WRITER, RECORD_BYTES))):
        raise OutputRefused(
            f"{path} exists and was not written by {WRITER}: not replaced",
            hint="give --out a folder of records (docs/results), or move that file away",
        )


def write_record(path: Path, record: CampaignRecord | DynamicsRecord | DeriveRecord) -> Path:
    """Write ``record`` as JSON at ``path`` atomically; a file there that is not a record is refused."""
    check_replaceable(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, (json.dumps(asdict(record), indent=1, ensure_ascii=False) + "\n").encode())
    return path


def read_record(path: Path, kind: type[R]) -> R:
    """The record in ``path``, checked against ``kind``'s schema (a clear error naming the file otherwise)."""
    try:
        if path.stat().st_size > RECORD_BYTES:
            raise ModelError(f"{path}: {path.stat().st_size} bytes, no record is that large", field="file")
        return TypeAdapter(kind).validate_json(path.read_bytes())
    except OSError as err:
        raise ModelError(f"{path}: {err.strerror}", field="file", hint="run underact results to write it") from err
    except ValidationError as err:
        first = err.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "(the file)"
        raise ModelError(
            f"{path}: not a {kind.__name__}: {where}: {first['msg']}",
            field=where,
            hint="write it with underact results, never by hand",
        ) from err


CAMPAIGNS = "campaigns"  # the folder of campaign records inside --out
DYNAMICS = "dynamics.json"
DERIVE = "derive.json"


def campaign_scenarios() -> list[str]:
    """The built-in scenarios that are campaigns, in ``underact scenarios``' order."""
    from underact.verify.closedloop.scenario import ScenarioKind, scenario_infos

    return [i.name for i in scenario_infos() if i.kind is ScenarioKind.CAMPAIGN]


def run_campaign_records(
    out: Path,
    names: Sequence[str] | None = None,
    samples: int | None = None,
    scheduler: str | None = None,
    say: Callable[[str], None] = print,
) -> list[Path]:
    """Run each of ``names`` (default: every built-in campaign scenario) at its own seed, and its samples unless
    ``samples``, on one Dask cluster; write ``out/campaigns/<scenario>.json`` for each as it finishes.

    A name that is not a built-in campaign is an input error before anything runs."""
    from underact.verify.campaign.loop import build_library
    from underact.verify.campaign.run import campaign_client, run_campaign
    from underact.verify.campaign.spec import campaign_setup
    from underact.verify.closedloop.scenario import scenario_infos

    known = campaign_scenarios()
    chosen = list(names) if names else known
    for name in chosen:
        if name not in known:
            import difflib

            near = difflib.get_close_matches(name, known, n=1)
            raise ModelError(
                f"{name!r} is not a built-in campaign scenario",
                field="--only",
                hint=(f"did you mean {near[0]!r}? " if near else "") + "the campaigns: " + ", ".join(known),
            )
    descriptions = {i.name: i.description for i in scenario_infos()}
    folder = out / CAMPAIGNS
    for name in chosen:  # refused before any campaign runs, not after the first hour
        check_replaceable(folder / f"{name}.json")
    written: list[Path] = []
    when = stamp()  # the source as the run starts (the records it writes must not make it look changed)
    with campaign_client(scheduler, True, 30.0) as client:
        for name in chosen:
            setup = campaign_setup(name, samples)
            result = run_campaign(setup, blob=build_library(setup), client=client)
            record = campaign_record(result, descriptions.get(name, ""), replace(when, date=_now()))
            written.append(write_record(folder / f"{name}.json", record))
            t = record.totals
            low, high = t["success_rate_wilson95"]
            say(
                f"{name}: {t['successes']}/{t['samples']} = {100 * t['success_rate']:.1f} % "
                f"(95 % Wilson {100 * low:.1f}–{100 * high:.1f}), seed {record.seed}, {t['seconds']:.1f} s"
            )
    return written


def _percent(x: float) -> str:
    return f"{100 * x:.1f} %"


def _cell(text: object) -> str:
    """A record's text as Markdown shows it literally: HTML escaped, table bars escaped, one line."""
    return html.escape(str(text), quote=False).replace("|", "\\|").replace("\n", " ")


def _stamp_line(s: Stamp) -> str:
    return (
        f"measured {s.date[:10]} ({s.date}), underact {s.underact}, source `{s.source[:12]}"
        f"{'+changes' if s.source.endswith('+changes') else ''}`, Python {s.python}, {s.platform}, {s.cpu}, "
        f"{s.cores} cores"
    )


def campaigns_markdown(folder: Path) -> str:
    """The Results page's campaign table and each campaign's conditions, from ``folder/campaigns/*.json``."""
    paths = sorted((folder / CAMPAIGNS).glob("*.json"))
    if not paths:
        raise ModelError(
            f"{folder / CAMPAIGNS} holds no campaign records", field="folder", hint="run underact results campaigns"
        )
    records = [read_record(p, CampaignRecord) for p in paths]
    out = [
        "| scenario | model | controller | success (95 % Wilson) | settle p5 / p50 / p95 | samples, seed | measured |",
        "|" + " --- |" * 3 + " --: | --- | --- | --- |",
    ]
    for r in records:
        t = r.totals
        low, high = t["success_rate_wilson95"]
        p = t["settle_time_percentiles_s"]
        settle = " / ".join(f"{p[k]:.2f}" for k in ("p5", "p50", "p95")) + " s" if p else "none settled"
        cells = (
            f"[`{_cell(r.scenario)}`](#{_cell(r.scenario)})",
            _cell(r.model),
            _cell(r.controller),
            f"**{_percent(t['success_rate'])}** ({100 * low:.1f}–{100 * high:.1f})",
            settle,
            f"{t['samples']}, seed {r.seed}",
            r.stamp.date[:10],
        )
        out.append("| " + " | ".join(cells) + " |")
    out.append("")
    for r in records:
        t = r.totals
        out += [f"### {_cell(r.scenario)}", "", _cell(r.description), "", f"- success: {_cell(r.criterion)}"]
        out += [f"- {_cell(label)}: {_cell(text)}" for label, text in r.conditions.items()]
        out += [
            f"- {t['successes']} of {t['samples']} succeeded, {t['diverged']} diverged; peak |u| "
            f"{t['peak_u_max']:.3g}, saturated {_percent(t['saturation_fraction_mean'])} of the time on average",
            f"- {t['seconds']:.1f} s on {t['workers']} Dask workers; {_stamp_line(r.stamp)}",
            "",
        ]
    return "\n".join(out)


def dynamics_markdown(folder: Path) -> str:
    """The Results page's kernel table, from ``folder/dynamics.json``: ns per call and the ratios."""
    r = read_record(folder / DYNAMICS, DynamicsRecord)
    traced = r.against == "pinocchio-casadi"
    titles, align = ["model", "n"], ["---", "--:"]
    for ours, algorithm in (("FD", "ABA"), ("ID", "RNEA"), ("H", "CRBA")):
        titles += [f"{ours} ns"] + ([f"{algorithm} → CasADi ns", "×"] if traced else []) + [f"{algorithm} ns", "×"]
        align += ["--:"] * (5 if traced else 3)
    titles.append("FD by")
    align.append("---")
    out = [
        f"Pinocchio {r.pinocchio}, CasADi {r.casadi}; {r.iters} calls per measurement; {_stamp_line(r.stamp)}.",
        "× is the baseline's ns over underact's, both measured in this run.",
        "",
        "| " + " | ".join(titles) + " |",
        "| " + " | ".join(align) + " |",
    ]
    for row in r.rows:
        peer = row.get("traced_ns") if traced else None
        cells = [_cell(row["model"]), str(row["n"])]
        for key, ours, header_only in (("fd", "fd_ns", "aba_ns"), ("id", "id_ns", "rnea_ns"), ("h", "h_ns", "crba_ns")):
            mine = float(row[ours])  # type: ignore[arg-type]
            cells.append(f"{mine:.1f}")
            if traced:
                theirs = float(peer[key]) if isinstance(peer, dict) else float("nan")
                cells += [f"{theirs:.1f}", f"{theirs / mine:.2f}"]
            base = float(row[header_only])  # type: ignore[arg-type]
            cells += [f"{base:.1f}", f"{base / mine:.1f}"]
        cells.append(_cell(row["fd_method"]))
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


def derive_markdown(folder: Path) -> str:
    """The Results page's derivation table, from ``folder/derive.json``: seconds, sizes and the ratios."""
    r = read_record(folder / DERIVE, DeriveRecord)

    def seconds(x: float | None) -> str:
        return f"{x:.2f}" if x is not None else f"> {r.cap:g}"

    def ratio(x: float | None, ours: float) -> str:
        return f"{x / ours:.1f}" if x is not None else f"> {r.cap / ours:.0f}"

    out = [
        f"sympy {r.sympy}; each mechanics run capped at {r.cap:g} s; {_stamp_line(r.stamp)}.",
        "× is the mechanics method's seconds over underact's, both measured in this run.",
        "",
        "| N | underact s | ops(H, C, G) | LagrangesMethod s | KanesMethod s | ops(M, f) Kane | × Lagrange | × Kane |",
        "| --: | --: | --: | --: | --: | --: | --: | --: |",
    ]
    for row in r.rows:
        cells = (
            str(row.links),
            f"{row.underact_seconds:.2f}",
            f"{row.ops:,}".replace(",", " "),
            seconds(row.lagrange_seconds),
            seconds(row.kane_seconds),
            f"{row.kane_ops:,}".replace(",", " ") if row.kane_ops is not None else "–",
            ratio(row.lagrange_seconds, row.underact_seconds),
            ratio(row.kane_seconds, row.underact_seconds),
        )
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)

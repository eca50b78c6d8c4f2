"""The Results pages' records (verify/results.py): written by ``underact results``, one per built-in campaign at
its own samples and seed, consistent, rendered as the pages and the README's table show them."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import ROOT
from underact.derive.errors import ModelError, OutputRefused
from underact.verify.campaign.run import wilson
from underact.verify.closedloop.scenario import load_scenario
from underact.verify.closedloop.schema import validate_scenario
from underact.verify.results import (
    CAMPAIGNS,
    DERIVE,
    DYNAMICS,
    CampaignRecord,
    DeriveRecord,
    DynamicsRecord,
    campaign_scenarios,
    campaigns_markdown,
    check_replaceable,
    derive_markdown,
    dynamics_markdown,
    read_record,
    run_campaign_records,
)

RESULTS = ROOT / "docs" / "results"
COMMIT = re.compile(r"^[0-9a-f]{40}$")


def _records() -> dict[str, CampaignRecord]:
    return {p.stem: read_record(p, CampaignRecord) for p in sorted((RESULTS / CAMPAIGNS).glob("*.json"))}


def test_every_built_in_campaign_has_a_record_of_its_own_samples_and_seed() -> None:
    """A record per built-in campaign and none else; each ran the scenario's own samples on its own seed (a quick
    ``--samples`` look is no result), from committed source, and its figures agree with each other."""
    records = _records()
    assert sorted(records) == sorted(campaign_scenarios()), "run `underact results campaigns --out docs/results`"
    for name, r in records.items():
        table, t = validate_scenario(*load_scenario(name)).campaign, r.totals  # the file's own numbers
        assert table is not None, name
        assert (r.scenario, t["samples"], r.seed) == (name, table.samples, table.seed), name
        assert COMMIT.match(r.stamp.source), f"{name}: measured on {r.stamp.source!r}, not on a commit"
        assert math.isclose(t["success_rate"], t["successes"] / t["samples"], rel_tol=0, abs_tol=1e-12), name
        low, high = wilson(t["successes"], t["samples"])
        assert t["success_rate_wilson95"] == pytest.approx([low, high], abs=1e-12), name
        assert 0 <= t["diverged"] <= t["samples"] - t["successes"], name
        if t["settle_time_percentiles_s"] is not None:
            p = t["settle_time_percentiles_s"]
            assert 0 <= p["p5"] <= p["p50"] <= p["p95"], name


def test_the_records_were_measured_on_this_history() -> None:
    """Each record's commit is an ancestor of the checkout's HEAD (so its figures belong to this code's past)."""
    if not (ROOT / ".git").exists() or shutil.which("git") is None:
        pytest.skip("not a git checkout")
    commits = {r.stamp.source for r in _records().values()}
    commits.add(read_record(RESULTS / DYNAMICS, DynamicsRecord).stamp.source)
    commits.add(read_record(RESULTS / DERIVE, DeriveRecord).stamp.source)
    for commit in commits:
        done = subprocess.run(
            ["git", "-C", str(ROOT), "merge-base", "--is-ancestor", commit, "HEAD"], capture_output=True, check=False
        )
        assert done.returncode == 0, f"{commit} is not an ancestor of HEAD"


def test_the_campaigns_page_renders_each_record() -> None:
    text = campaigns_markdown(RESULTS)
    for name, r in _records().items():
        row = next(line for line in text.splitlines() if line.startswith(f"| [`{name}`]"))
        t = r.totals
        low, high = t["success_rate_wilson95"]
        assert f"**{100 * t['success_rate']:.1f} %** ({100 * low:.1f}–{100 * high:.1f})" in row, row
        assert f"{t['samples']}, seed {r.seed}" in row and r.stamp.date[:10] in row, row
        assert f"### {name}" in text and r.criterion.replace("|", "\\|") in text


def test_the_benchmarks_page_renders_the_ratios_of_the_record() -> None:
    record = read_record(RESULTS / DYNAMICS, DynamicsRecord)
    assert record.against == "pinocchio-casadi" and record.rows
    lines = [line for line in dynamics_markdown(RESULTS).splitlines() if line.startswith("| ")][2:]
    assert len(lines) == len(record.rows)
    for line, row in zip(lines, record.rows):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[0] == row["model"]
        traced = row["traced_ns"]
        assert isinstance(traced, dict)
        kernels = (("fd", "fd_ns", "aba_ns"), ("id", "id_ns", "rnea_ns"), ("h", "h_ns", "crba_ns"))
        for k, (key, ours, header) in enumerate(kernels):
            mine = float(row[ours])  # type: ignore[arg-type]
            at = 2 + 5 * k
            assert float(cells[at]) == pytest.approx(mine, abs=0.051)
            assert float(cells[at + 2]) == pytest.approx(float(traced[key]) / mine, abs=0.0051)
            assert float(cells[at + 4]) == pytest.approx(float(row[header]) / mine, abs=0.051)  # type: ignore[arg-type]


def test_the_readme_results_table_is_the_records() -> None:
    """Every row of the README's results table names a scenario with a record and states its success rate."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Results at a glance", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| ") and "`" in line]
    records = _records()
    assert len(rows) >= 5
    for line in rows:
        name = re.search(r"`([a-z0-9.-]+-campaign)`", line)
        assert name is not None and name.group(1) in records, line
        rate = records[name.group(1)].totals["success_rate"]
        assert f"{100 * rate:.1f} %" in line, (line, rate)


@pytest.mark.slow
def test_the_command_writes_a_record_and_never_replaces_a_foreign_file(tmp_path: Path) -> None:
    out = tmp_path / "results"
    cmd = [sys.executable, "-m", "underact.verify.cli", "results", "campaigns", "--only", "furuta-asmc-campaign",
           "--samples", "8", "--out", str(out)]  # fmt: skip
    for _ in range(2):  # the second run replaces its own record
        done = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=600)
        assert done.returncode == 0, done.stderr
        r = read_record(out / CAMPAIGNS / "furuta-asmc-campaign.json", CampaignRecord)
        assert (r.totals["samples"], r.seed) == (8, 2) and r.totals["successes"] == round(8 * r.totals["success_rate"])
    foreign = out / CAMPAIGNS / "furuta-avsc-campaign.json"
    foreign.write_text('{"mine": true}\n')
    other = [*cmd[:6], "furuta-avsc-campaign", *cmd[7:]]
    done = subprocess.run(other, capture_output=True, text=True, check=False, timeout=600)
    assert done.returncode != 0 and "not written by underact results" in done.stderr, done.stderr
    assert "Traceback" not in done.stderr and foreign.read_text() == '{"mine": true}\n'


def test_bad_requests_and_bad_records_are_named(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="did you mean 'furuta-asmc-campaign'"):
        run_campaign_records(tmp_path, ["furuta-asmc-campaing"])
    link = tmp_path / "link.json"
    link.symlink_to(tmp_path / "elsewhere.json")
    with pytest.raises(OutputRefused):
        check_replaceable(link)
    good = json.loads(next((RESULTS / CAMPAIGNS).glob("*.json")).read_text())
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({**good, "seed": "many"}))
    with pytest.raises(ModelError, match=r"bad\.json: not a CampaignRecord: seed"):
        read_record(bad, CampaignRecord)
    with pytest.raises(ModelError, match="holds no campaign records"):
        campaigns_markdown(tmp_path)
    (tmp_path / CAMPAIGNS).mkdir()  # a record's text is shown, never interpreted as HTML or table syntax
    (tmp_path / CAMPAIGNS / "x.json").write_text(json.dumps({**good, "description": "<script>a|b</script>"}))
    text = campaigns_markdown(tmp_path)
    assert "&lt;script&gt;a\\|b&lt;/script&gt;" in text and "<script>" not in text


def test_the_readme_kernel_ratios_are_the_record() -> None:
    """The README's one line on the kernels states the record's range of FD, ID and H ratios against the peer."""
    record = read_record(RESULTS / DYNAMICS, DynamicsRecord)
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    for key, ours in (("FD", "fd_ns"), ("ID", "id_ns"), ("H", "h_ns")):
        ratios = [float(r["traced_ns"][key.lower()]) / float(r[ours]) for r in record.rows]  # type: ignore[index,arg-type]
        assert f"{key} {min(ratios):.2f}–{max(ratios):.2f}×" in text, (key, min(ratios), max(ratios))


def test_the_derivation_page_renders_the_record() -> None:
    record = read_record(RESULTS / DERIVE, DeriveRecord)
    assert [r.links for r in record.rows] == list(range(2, 11))
    lines = [line for line in derive_markdown(RESULTS).splitlines() if line.startswith("| ")][2:]
    assert len(lines) == len(record.rows)
    for line, row in zip(lines, record.rows):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[:2] == [str(row.links), f"{row.underact_seconds:.2f}"]
        for at, theirs in ((6, row.lagrange_seconds), (7, row.kane_seconds)):
            ours = row.underact_seconds
            expected = f"{theirs / ours:.1f}" if theirs is not None else f"> {record.cap / ours:.0f}"
            assert cells[at] == expected, (line, at)


def test_results_dynamics_refuses_what_it_cannot_measure_before_compiling(tmp_path: Path) -> None:
    """Options of a --model follow it; a tree (Panda with its fingers free) and a foreign dynamics.json are refused
    before anything is compiled, with the fix."""
    panda = ROOT / "tests" / "data" / "robots" / "public" / "panda.urdf"
    base = [sys.executable, "-m", "underact.verify.cli", "results", "dynamics", "--out", str(tmp_path)]
    cases = [
        ([*base, "--passive", "j"], "--passive belongs to the --model FILE just before it"),
        ([*base, "--model", str(panda), "--passive", "panda_joint4"], "--lock the joints of the others"),
    ]
    for cmd, said in cases:
        done = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=120)
        assert done.returncode == 2 and said in done.stderr and "Traceback" not in done.stderr, done.stderr
    (tmp_path / DYNAMICS).write_text("my notes\n")
    done = subprocess.run(base, capture_output=True, text=True, check=False, timeout=120)
    assert done.returncode != 0 and "not written by underact results" in done.stderr, done.stderr
    assert (tmp_path / DYNAMICS).read_text() == "my notes\n"


def test_a_bench_model_says_fully_actuated_only_when_told() -> None:
    """``--passive none`` (an empty tuple) is a fully actuated URDF; no ``--passive`` at all is refused with the fix."""
    from underact.derive.resolve import resolve
    from underact.verify.dynamics_bench import BenchModel

    acrobot = str(ROOT / "tests" / "data" / "robots" / "public" / "Acrobot.urdf")
    res = resolve(BenchModel(acrobot, ()).spec())
    assert len(res.coordinates) == 2 and len(res.actuated) == 2, res.actuated
    assert len(resolve(BenchModel(acrobot, ("shoulder",)).spec()).actuated) == 1
    with pytest.raises(ModelError, match="--passive"):
        BenchModel(acrobot).spec()

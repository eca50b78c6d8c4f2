"""A campaign's outputs: campaign.json, three plots and one static HTML page that gathers them."""

from __future__ import annotations

import html
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from underact.derive.cache import write_atomic, write_atomic_chunks
from underact.derive.outdir import results_folder
from underact.verify.campaign.loop import SampleTrace, errors
from underact.verify.campaign.run import CampaignResult, percentiles_text

FAILED_ROWS = 200  # failed samples listed in report.html (all are in campaign.json)
PLOTTED = 20_000  # samples drawn in the success-by-parameter plot at most (an even subset beyond)


def summary(result: CampaignResult) -> dict[str, Any]:
    """campaign.json without its per-sample list: what the campaign was and its totals."""
    setup = result.setup
    return {
        "campaign": setup.name,
        "source": setup.source,
        "model": setup.model.name,
        "controller": setup.law.name,
        "design": "the controller keeps its nominal design; the plant, sensors and timing are perturbed",
        "table": setup.table.model_dump(mode="json"),
        "totals": result.totals(),
        "replay": f"underact simulate {setup.source if setup.source.endswith('.toml') else setup.name} --sample K",
    }


def as_dict(result: CampaignResult) -> dict[str, Any]:
    """campaign.json as one dict (every sample in it: for small campaigns; :func:`write_report` streams)."""
    return {**summary(result), "samples": [o.as_dict() for o in result.outcomes]}


def _json_chunks(head: dict[str, Any], result: CampaignResult) -> Iterator[bytes]:
    """campaign.json made sample by sample (bounded memory for 10⁶ samples): the ``head`` keys, then ``samples``,
    one per line."""
    text = json.dumps(head, indent=1)
    yield (text[: text.rfind("}")].rstrip() + ',\n "samples": [\n').encode()
    for k, o in enumerate(result.outcomes):
        yield (("  " if k == 0 else ",\n  ") + json.dumps(o.as_dict())).encode()
    yield b"\n ]\n}\n"


def _plots(result: CampaignResult, worst: SampleTrace, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    config = result.setup.config
    files = []
    varied = [i for i, r in enumerate(config.relative) if r > 0]
    if varied:
        cols = min(3, len(varied))
        rows = -(-len(varied) // cols)
        fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 2.6 * rows), squeeze=False)
        columns = result.outcomes
        shown = columns.indices()
        shown = shown[:: max(1, -(-shown.size // PLOTTED))]
        ok = columns.success[shown]
        for ax, i in zip(axes.flat, varied):
            name = config.parameter_names[i]
            rel = columns.parameters[shown, i] / config.parameters[i] - 1
            ax.scatter(rel[ok], np.ones(ok.sum()), s=8, c="tab:green", label="success")
            ax.scatter(rel[~ok], np.zeros((~ok).sum()), s=8, c="tab:red", label="failure")
            ax.set_yticks([0, 1], ["fail", "ok"])
            ax.set_xlabel(f"{name}: relative change")
        for ax in list(axes.flat)[len(varied) :]:
            ax.axis("off")
        fig.suptitle(f"{result.setup.name}: success over the perturbed parameters")
        fig.tight_layout()
        fig.savefig(out / "success_by_parameter.png", dpi=90)
        plt.close(fig)
        files.append("success_by_parameter.png")
    settle = [float(v) for v in result.outcomes.settle[~np.isnan(result.outcomes.settle)]]
    fig, ax = plt.subplots(figsize=(6, 3))
    ax.hist(settle or [0.0], bins=30, color="tab:blue")
    ax.set_xlabel("settle time [s]")
    ax.set_ylabel("samples")
    ax.set_title(f"settle time of the {len(settle)} successful samples")
    fig.tight_layout()
    fig.savefig(out / "settle_time.png", dpi=90)
    plt.close(fig)
    files.append("settle_time.png")
    e = errors(config, worst.x)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for i, name in enumerate(config.state_names[: config.n]):
        if np.isfinite(config.band[i]):
            line = ax.plot(
                worst.t,
                np.maximum(e[:, i], 1e-6),
                label=f"|{name} − target|" + (" (wrapped)" if config.wrap[i] else ""),
            )
            ax.axhline(config.band[i], ls="--", color=line[0].get_color(), lw=0.8)
    ax.axvline(config.within, color="k", lw=0.8, ls=":", label="within")
    w = result.worst()
    ax.set_title(f"worst sample {w.index}: {'success' if w.success else 'FAILURE'}")
    ax.set_yscale("log")
    ax.set_ylim(bottom=1e-6)
    ax.set_xlabel("t [s]")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "worst_sample.png", dpi=90)
    plt.close(fig)
    files.append("worst_sample.png")
    return files


def _margins_html(data: dict[str, Any]) -> str:
    """The robustness margins' table (empty without them)."""
    margins = data.get("margins")
    if not margins:
        return ""
    esc = html.escape
    rows = "".join(
        f"<tr><td>{esc(m['quantity'])}</td><td>{m['rig_value']:.4g}</td><td>{esc(m['text'])}</td></tr>"
        for m in margins["quantities"]
    )
    head = f"<h2>robustness margins</h2><p>{esc(margins['method'])}</p>"
    if not rows:
        return head
    return (
        f'{head}<table border="1"><tr><th>quantity</th><th>rig</th><th>largest range at ≥ {margins["target"]:.0%}'
        f"</th></tr>{rows}</table>"
    )


def _html(data: dict[str, Any], images: list[str], result: CampaignResult) -> str:
    t = data["totals"]
    low, high = t["success_rate_wilson95"]
    esc = html.escape
    columns = result.outcomes
    failed = columns.indices()[~columns.success[columns.indices()]]
    rows = "".join(
        f"<tr><td>{o.index}</td><td>no</td><td>{'never' if o.settle_time is None else f'{o.settle_time:.3f}'}</td>"
        f"<td>{o.peak_u:.3g}</td><td>{esc(json.dumps(o.parameters)[:300])}</td></tr>"
        for o in (columns.outcome(int(k)) for k in failed[:FAILED_ROWS])
    )
    if failed.size > FAILED_ROWS:
        rows += f'<tr><td colspan="5">… and {failed.size - FAILED_ROWS} more failed samples (campaign.json)</td></tr>'

    imgs = "".join(f'<p><img src="{esc(name)}" alt="{esc(name)}"></p>' for name in images)
    return (
        '<!DOCTYPE html>\n<html><head><meta charset="utf-8">'
        f"<title>campaign {esc(data['campaign'])}</title></head><body>"
        f"<h1>campaign {esc(data['campaign'])}</h1>"
        f"<p>model {esc(data['model'])}, controller {esc(data['controller'])} ({esc(data['design'])}).</p>"
        f"<p><b>success {t['successes']} / {t['samples']} = {100 * t['success_rate']:.1f} %</b> "
        f"(95 % Wilson interval {100 * low:.1f}–{100 * high:.1f} %); diverged {t['diverged']}; "
        f"settle-time percentiles {esc(percentiles_text(t['settle_time_percentiles_s']))}; "
        f"{t['seconds']:.1f} s on {t['workers']} workers ({esc(t['scheduler'])}).</p>"
        f"{imgs}{_margins_html(data)}<h2>failed samples</h2><p>replay one: <code>{esc(data['replay'])}</code></p>"
        '<table border="1"><tr><th>sample</th><th>success</th><th>settle [s]</th><th>peak |u|</th>'
        f"<th>parameters</th></tr>{rows}</table></body></html>\n"
    )


def write_report(
    result: CampaignResult, out: Path, worst: SampleTrace, margins: dict[str, Any] | None = None
) -> list[Path]:
    """campaign.json, the plots and report.html in ``out`` (a results folder); margins: the robustness
    margins (:func:`underact.verify.campaign.margins.margins_data`), in both when given."""
    out = results_folder(out)
    data = summary(result)
    if margins is not None:
        data["margins"] = margins
    write_atomic_chunks(out / "campaign.json", _json_chunks(data, result))
    images = _plots(result, worst, out)
    write_atomic(out / "report.html", _html(data, images, result).encode())
    return [out / "campaign.json", out / "report.html", *(out / i for i in images)]


def write_replay(
    result_name: str, config_names: list[str], trace: SampleTrace, out: Path, summary: dict[str, Any]
) -> list[Path]:
    """A replayed sample: trajectory.csv (t, the state, u) and sample.json in ``out``."""
    import csv
    import io

    out = results_folder(out)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    m = trace.u.shape[1] if trace.u.ndim == 2 else 1
    w.writerow(["t", *config_names, *(["u"] if m == 1 else [f"u{i + 1}" for i in range(m)])])
    for k in range(trace.t.size):
        u = trace.u[k] if k < len(trace.u) else np.full(m, np.nan)
        w.writerow([f"{v:.10g}" for v in (trace.t[k], *trace.x[k], *u)])
    write_atomic(out / "trajectory.csv", buf.getvalue().encode())
    write_atomic(out / "sample.json", (json.dumps({"campaign": result_name, **summary}, indent=1) + "\n").encode())
    return [out / "trajectory.csv", out / "sample.json"]

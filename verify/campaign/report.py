"""A campaign's outputs: campaign.json, three plots and one static HTML page that gathers them."""

from __future__ import annotations

import html
import json
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from underact.derive.cache import write_atomic, write_atomic_chunks
from underact.derive.outdir import results_folder
from underact.verify.campaign.loop import LibraryBlob, SampleOutcome, SampleTrace, c_sample, errors
from underact.verify.campaign.run import CampaignResult, percentiles_text
from underact.verify.campaign.spec import CampaignSetup, draw

if TYPE_CHECKING:
    from underact.verify.outputs import CampaignSummary

FAILED_ROWS = 200  # failed samples listed in report.html (all are in campaign.json)
PLOTTED = 20_000  # samples drawn in the success-by-parameter plot at most (an even subset beyond)


def summary(result: CampaignResult) -> CampaignSummary:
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


def _json_chunks(head: CampaignSummary, result: CampaignResult) -> Iterator[bytes]:
    """campaign.json made sample by sample (bounded memory for 10⁶ samples): the ``head`` keys, then ``samples``,
    one per line."""
    text = json.dumps(head, indent=1)
    yield (text[: text.rfind("}")].rstrip() + ',\n "samples": [\n').encode()
    for k, o in enumerate(result.outcomes):
        yield (("  " if k == 0 else ",\n  ") + json.dumps(o.as_dict())).encode()
    yield b"\n ]\n}\n"


SHOWN_FAILURES = 3  # failed samples besides the worst plotted in report.html, each with q(t), u(t) and mode


def sample_traces(
    blob: LibraryBlob, result: CampaignResult, count: int = SHOWN_FAILURES
) -> list[tuple[int, SampleTrace]]:
    """The worst sample (:meth:`CampaignResult.worst`) and up to ``count`` other failed samples (the lowest
    indices), run again through the compiled loop with the controller's state recorded: what the report plots."""
    config, nc = result.setup.config, len(result.setup.law.state_names)
    worst = result.worst().index
    o = result.outcomes
    where = o.indices()
    others = [int(k) for k in where[~o.success[where]] if int(k) != worst][:count]
    return [(k, c_sample(blob, config, draw(config, k), states=nc)) for k in (worst, *others)]


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _pairs_plot(result: CampaignResult, out: Path) -> str | None:
    """success_by_parameter.png: each pair of perturbed parameters (relative change), successes and failures
    (drawn last, on top); a single perturbed parameter as a strip. None when nothing is perturbed."""
    config = result.setup.config
    varied = [i for i, r in enumerate(config.relative) if r > 0][:4]
    if not varied:
        return None
    plt = _plt()
    o = result.outcomes
    shown = o.indices()
    shown = shown[:: max(1, -(-shown.size // PLOTTED))]
    ok = o.success[shown]
    rel = {i: o.parameters[shown, i] / config.parameters[i] - 1 for i in varied}
    pairs: list[tuple[int, int | None]] = [(a, b) for k, a in enumerate(varied) for b in varied[k + 1 :]]
    pairs = pairs or [(varied[0], None)]
    cols = min(3, len(pairs))
    rows = -(-len(pairs) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.6 * rows), squeeze=False)
    for ax, (a, b) in zip(axes.flat, pairs):
        y = rel[b] if b is not None else np.where(ok, 1.0, 0.0)
        ax.scatter(rel[a][ok], y[ok], s=6, c="tab:green", alpha=0.5, label=f"success ({int(ok.sum())})")
        ax.scatter(rel[a][~ok], y[~ok], s=18, c="tab:red", marker="x", label=f"failure ({int((~ok).sum())})")
        ax.set_xlabel(f"{config.parameter_names[a]}: relative change")
        if b is not None:
            ax.set_ylabel(f"{config.parameter_names[b]}: relative change")
        else:
            ax.set_yticks([0, 1], ["fail", "ok"])
        ax.legend(fontsize=7, loc="upper right")
    for ax in list(axes.flat)[len(pairs) :]:
        ax.axis("off")
    fig.suptitle(f"{result.setup.name}: success over pairs of perturbed parameters")
    fig.tight_layout()
    fig.savefig(out / "success_by_parameter.png", dpi=90)
    plt.close(fig)
    return "success_by_parameter.png"


def _settle_plot(result: CampaignResult, out: Path) -> str:
    """settle_time.png: the successful samples' settle times, the deadline (``within``) and p5 / p50 / p95."""
    plt = _plt()
    config = result.setup.config
    settle = result.outcomes.settle[~np.isnan(result.outcomes.settle)]
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.hist(settle if settle.size else [0.0], bins=40, color="tab:blue", alpha=0.8)
    ax.axvline(config.within, color="k", lw=1.5, label=f"deadline {config.within:g} s")
    if settle.size:
        for q, style in ((5, ":"), (50, "--"), (95, "-.")):
            v = float(np.percentile(settle, q))
            ax.axvline(v, color="tab:orange", ls=style, lw=1.2, label=f"p{q} {v:.3g} s")
    ax.set_xlabel("settle time [s]: inside every band from then on")
    ax.set_ylabel("samples")
    ax.set_title(f"settle time of the {settle.size} samples that settled")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "settle_time.png", dpi=90)
    plt.close(fig)
    return "settle_time.png"


def sample_plot(setup: CampaignSetup, o: SampleOutcome, trace: SampleTrace, out: Path, name: str) -> str:
    """One sample (``out/name``, a PNG): |q − target| per judged coordinate [rad or m] with its band, the hold
    window, u(t) with the limit, and the controller's mode (a hybrid law's state) when it has one."""
    plt = _plt()
    config, law = setup.config, setup.law
    index = o.index
    modes = "mode" in law.state_names and trace.c is not None and trace.c.size > 0
    fig, axes = plt.subplots(3 if modes else 2, 1, figsize=(8, 6.4 if modes else 5), sharex=True)
    ax = axes[0]
    e = errors(config, trace.x)
    for i, coord in enumerate(config.state_names[: config.n]):
        if np.isfinite(config.band[i]):
            line = ax.plot(trace.t, np.maximum(e[:, i], 1e-6), lw=1, label=f"|{coord} − target|")
            ax.axhline(config.band[i], ls="--", color=line[0].get_color(), lw=0.8)
    start = o.settle_time if o.settle_time is not None else config.within
    ax.axvspan(start, start + config.hold, color="tab:green" if o.success else "tab:red", alpha=0.12,
               label=f"hold window {config.hold:g} s")  # fmt: skip
    ax.axvline(config.within, color="k", lw=0.8, ls=":", label=f"deadline {config.within:g} s")
    ax.set_yscale("log")
    ax.set_ylim(bottom=1e-6)
    ax.set_ylabel("error [rad or m]")
    ax.legend(fontsize=7, loc="lower left")
    verdict = "success" if o.success else ("DIVERGED" if o.diverged else "FAILURE")
    ax.set_title(f"sample {index}: {verdict}")
    ax = axes[1]
    t_u = trace.t[: len(trace.u)]
    for j in range(trace.u.shape[1] if trace.u.ndim == 2 else 1):
        ax.step(t_u, trace.u[:, j] if trace.u.ndim == 2 else trace.u, where="post", lw=0.8, label=f"u{j + 1}")
    if config.u_limit > 0:
        for sign in (1, -1):
            ax.axhline(sign * config.u_limit, color="k", lw=0.6, ls="--")
    ax.set_ylabel("u [N·m or N]")
    ax.legend(fontsize=7, loc="upper right")
    if modes:
        assert trace.c is not None
        ax = axes[2]
        ax.step(t_u[: len(trace.c)], trace.c[:, law.state_names.index("mode")], where="post", color="tab:purple")
        ax.set_ylabel("controller mode")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(out / name, dpi=90)
    plt.close(fig)
    return name


def _plots(result: CampaignResult, traces: Sequence[tuple[int, SampleTrace]], out: Path) -> list[str]:
    files = [f for f in (_pairs_plot(result, out), _settle_plot(result, out)) if f]
    for k, (index, trace) in enumerate(traces):
        name = "worst_sample.png" if k == 0 else f"sample_{index}.png"
        files.append(sample_plot(result.setup, result.outcomes.outcome(index), trace, out, name))
    return files


def _margins_html(data: CampaignSummary) -> str:
    """The robustness margins' table (empty without them)."""
    margins = data.get("margins")
    if not margins:
        return ""
    esc = html.escape
    rows = "".join(
        f"<tr><td>{esc(m['quantity'])}</td><td>{m['rig_value']:.4g}</td><td>{esc(m['text'])}</td></tr>"
        for m in margins["quantities"]
    )
    head = f"<h2>Robustness margins</h2><p>{esc(margins['method'])}</p>"
    if not rows:
        return head
    return (
        f"{head}<table><tr><th>quantity</th><th>rig</th><th>largest range at ≥ {margins['target']:.0%}"
        f"</th></tr>{rows}</table>"
    )


def _ranges(entries: Mapping[str, Any], unit: str = "") -> str:
    """{name: ±fraction or [lo, hi]} as 'm2 ±20 %, θ2 ∈ [2.94, 3.34]'."""
    out = []
    for name, v in entries.items():
        if isinstance(v, (list, tuple)):
            out.append(f"{name} ∈ [{v[0]:.4g}, {v[1]:.4g}]{unit}")
        else:
            out.append(f"{name} ±{100 * float(v):.3g} %")
    return ", ".join(out) or "none"


def conditions(result: CampaignResult) -> list[tuple[str, str]]:
    """What the campaign varied and how it ran, as (label, text) rows: the report's first table."""
    t = result.setup.table.model_dump(mode="json")
    config = result.setup.config
    sensor = t.get("sensor") or {}
    plant = t.get("plant") or {}
    rows = [
        ("parameters", _ranges(t.get("parameters") or {})),
        ("initial state", _ranges(t.get("initial_state") or {}) + "; the others at the scenario's start"),
        (
            "sample rate",
            f"{t['sample_rate_hz']:g} Hz, {t['delay_steps']} sample(s) of delay, {t['substeps']} RK4 "
            "substeps of the plant per sample",
        ),
        (
            "sensor",
            ", ".join(
                [f"quantization {k} {v:.3g}" for k, v in (sensor.get("quantization") or {}).items()]
                + [f"noise {k} σ {v:.3g}" for k, v in (sensor.get("noise_std") or {}).items()]
                + (
                    [f"velocities filtered at {sensor['velocity_filter_hz']:g} Hz"]
                    if sensor.get("velocity_filter_hz")
                    else []
                )
            )
            or "exact",
        ),
        ("torque limit", f"{config.u_limit:g} N·m or N" if config.u_limit > 0 else "none"),
        ("plant", json.dumps(plant) if any(plant.values()) else "the model's own (no extra friction, no motor)"),
        ("samples", f"{result.totals()['samples']} (seed {config.seed})"),
    ]
    return rows


def criterion(result: CampaignResult) -> str:
    """The success criterion in words."""
    config = result.setup.config
    bands = ", ".join(
        f"|{name} − {target:.4g}| ≤ {band:g}"
        for name, target, band in zip(config.state_names[: config.n], config.target, config.band)
        if np.isfinite(band)
    )
    return (
        f"a sample succeeds when {bands} (angles wrapped) holds from some time ≤ {config.within:g} s on, for "
        f"{config.hold:g} s without leaving; its settle time is when it last entered the bands"
    )


_STYLE = (
    "body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}"
    "h1{font-size:1.6em}h2{font-size:1.2em;margin-top:1.6em;border-bottom:1px solid #ddd}"
    "table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:.25em .6em;text-align:left;"
    "vertical-align:top;font-size:.92em}th{background:#f4f4f4}.big{font-size:1.4em;font-weight:600}"
    ".ok{color:#176f2c}.bad{color:#b00020}code{background:#f4f4f4;padding:0 .3em}img{max-width:100%}"
)


def _params_text(parameters: Mapping[str, float], varied: Sequence[str]) -> str:
    return ", ".join(f"{k} = {parameters[k]:.4g}" for k in varied if k in parameters) or "nominal"


def _html(data: CampaignSummary, images: list[str], result: CampaignResult, traces: Sequence[int]) -> str:
    esc = html.escape
    t = data["totals"]
    low, high = t["success_rate_wilson95"]
    config = result.setup.config
    varied = [config.parameter_names[i] for i, r in enumerate(config.relative) if r > 0]
    columns = result.outcomes
    failed = columns.indices()[~columns.success[columns.indices()]]
    rows = []
    for o in (columns.outcome(int(k)) for k in failed[:FAILED_ROWS]):
        settle = "never" if o.settle_time is None else f"{o.settle_time:.3f}"
        rows.append(
            f"<tr><td>{o.index}</td><td>{'diverged' if o.diverged else 'failed'}</td><td>{settle}</td>"
            f"<td>{max(o.final_error, default=0.0):.3g}</td><td>{o.peak_u:.3g}</td>"
            f"<td>{esc(_params_text(o.parameters, varied))}</td>"
            f"<td><code>{esc(data['replay'].replace('--sample K', f'--sample {o.index}'))}</code></td></tr>"
        )
    if failed.size > FAILED_ROWS:
        rows.append(
            f'<tr><td colspan="7">… and {failed.size - FAILED_ROWS} more failed samples (campaign.json)</td></tr>'
        )
    failures = (
        "<table><tr><th>sample</th><th>outcome</th><th>settle [s]</th><th>final error</th><th>peak |u|</th>"
        f"<th>perturbed parameters</th><th>replay</th></tr>{''.join(rows)}</table>"
        if rows
        else "<p>none: every sample succeeded.</p>"
    )
    cond = "".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>" for k, v in conditions(result))
    img = {name: f'<p><img src="{esc(name)}" alt="{esc(name)}"></p>' for name in images}
    samples = "".join(img.get(f"sample_{k}.png", "") for k in traces[1:])
    worst_def = (
        "the failed sample furthest from its bands at the end (a diverged one first)"
        if failed.size
        else "no sample failed: the slowest to settle"
    )
    cls = "ok" if t["success_rate"] >= 0.99 else "bad"
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>campaign {esc(data['campaign'])}</title><style>{_STYLE}</style></head><body>"
        f"<h1>Campaign {esc(data['campaign'])}</h1>"
        f"<p>model <b>{esc(data['model'])}</b>, controller <b>{esc(data['controller'])}</b>: {esc(data['design'])}."
        "</p>"
        f'<p class="big {cls}">success {t["successes"]} / {t["samples"]} = {100 * t["success_rate"]:.1f} %</p>'
        f"<p>95 % Wilson interval {100 * low:.1f}–{100 * high:.1f} %; diverged {t['diverged']}; settle-time "
        f"percentiles {esc(percentiles_text(t['settle_time_percentiles_s']))}; peak |u| {t['peak_u_max']:.3g}; "
        f"{t['seconds']:.1f} s on {t['workers']} workers ({esc(t['scheduler'])}).</p>"
        f"<h2>Success criterion</h2><p>{esc(criterion(result))}.</p>"
        f"<h2>Conditions</h2><table>{cond}</table>"
        f"<h2>Settle time</h2>{img.get('settle_time.png', '')}"
        f"<h2>Success over the perturbed parameters</h2>{img.get('success_by_parameter.png', '<p>none perturbed</p>')}"
        f"<h2>The worst sample</h2><p>The worst sample is {esc(worst_def)}: sample {traces[0] if traces else '—'}."
        f"</p>{img.get('worst_sample.png', '')}"
        + (f"<h2>Other failed samples</h2>{samples}" if samples else "")
        + f"{_margins_html(data)}<h2>Failed samples</h2>{failures}"
        f"<p>Every sample (its draw, verdict, settle time, peak |u|) is in <code>campaign.json</code>; replay "
        f"one with <code>{esc(data['replay'])}</code>.</p></body></html>\n"
    )


def write_report(
    result: CampaignResult,
    out: Path,
    traces: Sequence[tuple[int, SampleTrace]],
    margins: dict[str, Any] | None = None,
) -> list[Path]:
    """campaign.json, the plots and report.html in ``out`` (a results folder). traces: (index, trace) of the worst
    sample first, then any other samples to plot (:func:`sample_traces`); margins: the robustness margins
    (:func:`underact.verify.campaign.margins.margins_data`), in both when given."""
    out = results_folder(out)
    data = summary(result)
    if margins is not None:
        data["margins"] = margins
    write_atomic_chunks(out / "campaign.json", _json_chunks(data, result))
    images = _plots(result, traces, out)
    write_atomic(out / "report.html", _html(data, images, result, [k for k, _ in traces]).encode())
    return [out / "campaign.json", out / "report.html", *(out / i for i in images)]


def write_replay(setup: CampaignSetup, trace: SampleTrace, out: Path, verdict: SampleOutcome) -> list[Path]:
    """A replayed sample in ``out``: trajectory.csv (t, the state, u, the controller's states: a hybrid's
    ``mode`` among them), sample.json (its verdict) and sample.png (:func:`sample_plot`)."""
    import csv
    import io

    out = results_folder(out)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    m = trace.u.shape[1] if trace.u.ndim == 2 else 1
    states = setup.law.state_names if trace.c is not None else []
    w.writerow(["t", *setup.config.state_names, *(["u"] if m == 1 else [f"u{i + 1}" for i in range(m)]), *states])
    for k in range(trace.t.size):
        u = trace.u[k] if k < len(trace.u) else np.full(m, np.nan)
        c = trace.c[k] if trace.c is not None and k < len(trace.c) else np.full(len(states), np.nan)
        w.writerow([f"{v:.10g}" for v in (trace.t[k], *trace.x[k], *u, *c)])
    write_atomic(out / "trajectory.csv", buf.getvalue().encode())
    record = {"campaign": setup.name, **verdict.as_dict()}
    write_atomic(out / "sample.json", (json.dumps(record, indent=1) + "\n").encode())
    sample_plot(setup, verdict, trace, out, "sample.png")
    return [out / "trajectory.csv", out / "sample.json", out / "sample.png"]

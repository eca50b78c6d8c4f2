"""``underact campaign``: a Monte Carlo campaign of the generated C closed loop on Dask."""

from __future__ import annotations

import argparse
import json
import shlex
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from underact.derive.cliargs import examples, integer, real
from underact.derive.errors import CampaignStopped, ModelError
from underact.verify.campaign.address import CONNECT_TIMEOUT
from underact.verify.commands.common import SCHEDULER_HELP, SubParsers, default_out, out_help, scheduler_argument

if TYPE_CHECKING:
    from underact.derive.controllers.law import ControllerLaw

CHECKPOINT = "samples.jsonl"  # in --out: every finished sample, written as it arrives (what --resume reads)


def register(sub: SubParsers) -> None:
    """Add ``underact campaign`` and its options to the command line."""
    p = sub.add_parser(
        "campaign",
        epilog=examples(
            "underact campaign furuta-hybrid-campaign --samples 200 --out furuta_campaign",
            "underact campaign my_rig.toml --samples 1000 --scheduler tcp://127.0.0.1:8786",
            "underact campaign furuta-hybrid-campaign --margins --margin-samples 200",
        ),
        help="judge a controller over a Monte Carlo campaign of the generated C closed loop (Dask)",
        description=(
            "Run a scenario's [campaign]: every sample perturbs the plant's parameters, the initial state, the sensor "
            "(noise, quantization, filtered velocities) and the timing (sample rate, delay) and runs the generated "
            "controller and plant in C. Samples run on a Dask LocalCluster (one worker per core) or on --scheduler. "
            "Writes campaign.json (per sample and totals: success rate with a 95 % Wilson interval), plots and "
            "report.html."
        ),
    )
    p.add_argument("scenario", metavar="SCENARIO", help="built-in scenario name or scenario .toml with a [campaign]")
    p.add_argument("--samples", type=integer(1, 1_000_000), help="override the campaign's number of samples")
    p.add_argument("--out", metavar="DIR", help=out_help("campaign-<scenario>"))
    p.add_argument("--scheduler", metavar="ADDRESS", type=scheduler_argument, help=SCHEDULER_HELP)
    p.add_argument(
        "--connect-timeout",
        type=real(0.1, 3600.0),
        default=CONNECT_TIMEOUT,
        metavar="SECONDS",
        help=f"how long to wait for --scheduler's handshake (default {CONNECT_TIMEOUT:g} s)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="reuse every sample the checkpoint in --out already holds (a campaign stopped by Ctrl-C, a lost "
        "cluster or a full disk), bit for bit, and run only the others",
    )
    p.add_argument(
        "--margins",
        action="store_true",
        help="also bisect, for each uncertain quantity (every parameter, each joint's Coulomb friction, sensor "
        "noise, initial velocities, delay), the largest range at which the design still reaches 99 %% (printed, "
        "in campaign.json and report.html)",
    )
    p.add_argument(
        "--margin-samples", type=integer(10, 100_000), default=200, help="samples per margin campaign (default 200)"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from underact.derive.outdir import results_folder
    from underact.verify.campaign.loop import build_library, c_sample
    from underact.verify.campaign.report import sample_traces, write_report
    from underact.verify.campaign.run import percentiles_text, run_campaign, start_local_cluster
    from underact.verify.campaign.spec import campaign_setup, draw

    setup = campaign_setup(args.scenario, args.samples)
    if not args.scheduler:
        start_local_cluster()  # its workers start while the campaign's C compiles
    out = results_folder(Path(args.out) if args.out else default_out("campaign", setup.name))
    blob = build_library(setup, out / "build")
    checkpoint = out / CHECKPOINT
    if args.resume and not checkpoint.exists():
        raise ModelError(
            f"{checkpoint} does not exist: nothing to resume", field="--resume", hint="run without --resume first"
        )
    try:
        result = run_campaign(
            setup, args.scheduler, None, blob, checkpoint=checkpoint, resume=args.resume,
            connect_timeout=args.connect_timeout,
        )  # fmt: skip
    except CampaignStopped as err:
        if err.checkpoint is None:
            raise
        again = f"underact campaign {shlex.quote(args.scenario)} --out {shlex.quote(str(out))} --resume"
        if args.samples:
            again += f" --samples {args.samples}"
        raise CampaignStopped(
            f"{err} — {again}", finished=err.finished, total=err.total, checkpoint=err.checkpoint
        ) from None
    worst = result.worst()
    margins = _robustness(setup, args, result.success_rate) if args.margins else None
    worst_draw = draw(setup.config, worst.index)
    t0 = time.perf_counter()
    c_sample(blob, setup.config, worst_draw)  # the C loop alone, timed on one sample
    c_loop = time.perf_counter() - t0
    files = write_report(result, out, sample_traces(blob, result), margins)
    t = result.totals()
    low, high = t["success_rate_wilson95"]
    print(
        f"campaign {setup.name}: {t['successes']}/{t['samples']} succeeded = {100 * t['success_rate']:.1f} % "
        f"(95 % Wilson {100 * low:.1f}–{100 * high:.1f} %), diverged {t['diverged']}, settle-time percentiles "
        f"{percentiles_text(t['settle_time_percentiles_s'])}, {t['seconds']:.1f} s on {t['workers']} workers "
        f"({t['scheduler']})"
    )
    print(f"worst sample {worst.index}: replay with underact simulate {args.scenario} --sample {worst.index}")
    ran = t["samples"] - result.resumed
    if ran > 0 and t["workers"]:
        bound = c_loop * ran / t["workers"]
        print(
            f"the C loop alone: {1e3 * c_loop:.2f} ms a sample (sample {worst.index} again, here): {ran} samples on "
            f"{t['workers']} workers need at least {bound:.2f} s; the campaign took {t['seconds']:.2f} s = "
            f"{t['seconds'] / bound:.1f}× that"
        )
    lqr_margins = _margins(setup.law)
    if lqr_margins:
        print(lqr_margins)
    if margins is not None:
        print(margins["table"])
    files += _asmc_certificate(setup, out)
    print("wrote " + ", ".join(map(str, files)))
    return 0


def _robustness(setup: Any, args: argparse.Namespace, rig_rate: float) -> dict[str, Any]:
    """The robustness margins of the setup's design, with a progress bar on a terminal
    (:func:`underact.verify.campaign.margins.robustness`)."""
    from underact.verify.campaign.margins import robustness

    return robustness(setup, args.margin_samples, rig_rate, args.scheduler)


def _margins(law: ControllerLaw) -> str:
    """The discrete LQR's closed-loop spectral radius and margins (of a DLQR or a hybrid's balance), or ''."""
    from underact.derive.controllers.law import DiscreteLQRSettings, HybridSettings

    settings = law.settings.balance if isinstance(law.settings, HybridSettings) else law.settings
    if not isinstance(settings, DiscreteLQRSettings):
        return ""
    m = dict(settings.margins)
    text = (
        f"discrete LQR at Ts = {settings.Ts:g} s, delay {settings.delay}: spectral radius "
        f"{settings.spectral_radius:.6f}, R × {settings.r_scale:.3g}"
    )
    if m:
        text += (
            f"; modulus margin {m['modulus_margin']:.3f} (gain {m['gain_low']:.3g}…{m['gain_high']:.3g}, "
            f"phase ≥ {m['phase_margin_deg_at_least']:.1f}°)"
        )
    return text


def _asmc_certificate(setup: Any, out: Path) -> list[Path]:
    """For an adaptive sliding-mode law: its δ*, σ* certified over the campaign's parameter box (printed,
    certificate.json); nothing for other laws."""
    from underact.derive.cache import write_atomic
    from underact.derive.controllers.law import ASMCSettings
    from underact.verify.properties.asmc_bounds import ANGLE_ERROR, certify_asmc

    if not isinstance(setup.law.settings, ASMCSettings):
        return []
    own = {str(p) for p in setup.model.parameter_symbols}
    box = {n: r for n, r in zip(setup.config.parameter_names, setup.config.relative) if r > 0 and n in own}
    try:
        cert = certify_asmc(setup.law, box)
    except ModelError as err:  # the campaign's figures stand; the proof does not reach this model
        print(f"no certificate for this law: {err}")
        return []
    print(
        f"certified over ±{box} and angle errors ≤ {ANGLE_ERROR} rad: δ* = ({cert.delta_star[0]:.3g}, "
        f"{cert.delta_star[1]:.3g}), σ* = {cert.sigma_star:.3g} (the law's σ* = {cert.law_sigma_star:g}): "
        + ("valid" if cert.valid else "NOT valid: the proof does not cover this box")
    )
    path = out / "certificate.json"
    write_atomic(path, (json.dumps(cert.as_dict(), indent=1) + "\n").encode())
    return [path]

"""Peak memory of a campaign's result and report for N samples (tests/test_campaign_faults.py runs it in a process of
its own): the outcome columns filled with seeded values as workers would fill them, the totals, the worst sample,
and campaign.json, the plots and report.html written. Prints one JSON line: base_MB, peak_MB, seconds, the
samples in campaign.json."""

from __future__ import annotations

import json
import resource
import sys
import time
from pathlib import Path

import numpy as np

from underact.verify.campaign.loop import SampleTrace
from underact.verify.campaign.outcomes import Outcomes
from underact.verify.campaign.report import write_report
from underact.verify.campaign.run import CampaignResult
from underact.verify.campaign.spec import campaign_setup


def main() -> None:
    n_samples, out, seed = int(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
    setup = campaign_setup("furuta-hybrid-campaign", samples=n_samples)
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    c = setup.config
    o = Outcomes(n_samples, c.parameter_names, c.n)
    rng = np.random.default_rng(seed)
    o.filled[:] = True
    o.success[:] = rng.random(n_samples) < 0.97
    o.settle[:] = np.where(o.success, rng.uniform(1, 5, n_samples), np.nan)
    o.peak_u[:] = rng.uniform(0, 0.1, n_samples)
    o.saturation[:] = rng.random(n_samples) * 0.01
    o.parameters[:] = np.asarray(c.parameters) * (1 + 0.2 * rng.uniform(-1, 1, (n_samples, len(c.parameters))))
    o.x0[:] = rng.normal(size=(n_samples, 2 * c.n))
    o.final_error[:] = np.abs(rng.normal(size=(n_samples, c.n)))
    t0 = time.perf_counter()
    result = CampaignResult(setup, o, 1.0, 2, "LocalCluster")
    result.totals()
    result.worst()
    steps = 101
    trace = SampleTrace(np.linspace(0, 10, steps), np.zeros((steps, 2 * c.n)), np.zeros((steps - 1, c.m)), False, 0)
    write_report(result, out, [(result.worst().index, trace)])
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    with (out / "campaign.json").open() as f:
        samples = len(json.load(f)["samples"])
    print(json.dumps({"base_MB": base, "peak_MB": peak, "seconds": time.perf_counter() - t0, "samples": samples}))


if __name__ == "__main__":
    main()

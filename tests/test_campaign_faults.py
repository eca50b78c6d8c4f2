"""Campaigns on shared machines and clusters (issue 27): no planted code, nothing lost, resumable, bounded.

Every process and signal here is one the test started, on localhost."""

from __future__ import annotations

import errno
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path

import pytest

from helpers import ROOT
from underact.derive.errors import BuildError, CampaignStopped, UnderactError
from underact.verify.campaign.checkpoint import Checkpoint, fingerprint
from underact.verify.campaign.loop import LibraryBlob, build_library, c_sample
from underact.verify.campaign.run import CampaignResult, dask_client, run_batch, run_campaign
from underact.verify.campaign.spec import CampaignSetup, campaign_setup, draw
from underact.verify.compiled import toolchain

SCENARIO = "acrobot-lqr-campaign"
SLOW_SCENARIO = "furuta-hybrid-campaign"  # about 0.1 s per sample: long enough to stop mid-run


@pytest.fixture(scope="module")
def setup() -> CampaignSetup:
    return campaign_setup(SCENARIO, samples=12)


@pytest.fixture(scope="module")
def blob(setup: CampaignSetup) -> LibraryBlob:
    return build_library(setup)


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "underact.verify.cli", *args]


def _planted_library(folder: Path, marker: Path) -> bytes:
    """A shared library whose constructor writes ``marker``: what another local user would plant."""
    source = folder / "planted.c"
    source.write_text(
        "#include <stdio.h>\n"
        f'__attribute__((constructor)) static void planted(void) {{ FILE *f = fopen("{marker}", "w"); '
        'if (f) { fputs("ran", f); fclose(f); } }\n'
        "int planted_symbol(void) { return 1; }\n"
    )
    lib = folder / "planted.so"
    toolchain.compile_c([source], lib, ["-shared", "-fPIC"], cwd=None, link=[], what="the planted library")
    return lib.read_bytes()


def test_planted_code_never_runs_and_nothing_is_left_in_the_temporary_folder(
    setup: CampaignSetup, blob: LibraryBlob, tmp_path: Path
) -> None:
    """The predictable name the campaign once used in $TMPDIR, planted with code that leaves a mark: a sample in
    a fresh process with that $TMPDIR runs the built library (its outcome is right) and never the planted one,
    and it leaves no file behind."""
    shared_tmp = tmp_path / "tmp"
    shared_tmp.mkdir()
    marker = tmp_path / "planted-ran"
    planted = _planted_library(tmp_path, marker)
    for digest in (blob.sha256, hashlib_of(blob.data)):
        (shared_tmp / f"underact-campaign-{os.getuid()}-{digest[:24]}.so").write_bytes(planted)
    before = sorted(p.name for p in shared_tmp.iterdir())
    expected = asdict(run_batch(blob, setup.config, [3])[0])
    blob_file = tmp_path / "blob.json"
    blob_file.write_text(json.dumps({"data": blob.data.hex(), "symbol": blob.symbol, "sha256": blob.sha256}))
    code = (
        "import json, sys\n"
        "from dataclasses import asdict\n"
        "from underact.verify.campaign.loop import LibraryBlob\n"
        "from underact.verify.campaign.run import run_batch\n"
        "from underact.verify.campaign.spec import campaign_setup\n"
        f"b = json.load(open({str(blob_file)!r}))\n"
        "blob = LibraryBlob(bytes.fromhex(b['data']), b['symbol'], b['sha256'])\n"
        f"setup = campaign_setup({SCENARIO!r}, samples=12)\n"
        "print(json.dumps(asdict(run_batch(blob, setup.config, [3])[0])))\n"
    )
    env = {**os.environ, "TMPDIR": str(shared_tmp)}
    command = [sys.executable, "-c", code]
    done = subprocess.run(command, check=False, capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout.splitlines()[-1]) == json.loads(json.dumps(expected))
    assert not marker.exists(), "the planted library ran"
    assert sorted(p.name for p in shared_tmp.iterdir()) == before  # nothing added, nothing left


def hashlib_of(data: bytes) -> str:
    import hashlib

    return hashlib.sha256(data).hexdigest()


def test_damaged_library_bytes_are_refused_before_loading(
    setup: CampaignSetup, blob: LibraryBlob, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Truncated on its way (the bytes no longer match the digest taken at the build), in a process that has not
    loaded it yet: refused with the reason; the intact library runs afterwards (nothing of the damaged one kept)."""
    from underact.verify.campaign import loop

    monkeypatch.setattr(loop, "_LOADED", {})
    cut = LibraryBlob(blob.data[: len(blob.data) // 2], blob.symbol, blob.sha256)
    with pytest.raises(BuildError, match="not the ones built"):
        c_sample(cut, setup.config, draw(setup.config, 0))
    assert c_sample(blob, setup.config, draw(setup.config, 0)).x.shape[0] == setup.config.steps + 1


def test_a_resumed_checkpoint_gives_the_samples_bit_for_bit(
    setup: CampaignSetup, blob: LibraryBlob, tmp_path: Path
) -> None:
    """Half the samples in a checkpoint, its last line cut by a kill mid-write: the resumed campaign reuses the
    whole lines, runs the rest, and equals a campaign run in one go."""
    path = tmp_path / "samples.jsonl"
    store = Checkpoint.open(path, setup.name, fingerprint(setup, blob), setup.table.samples, resume=False)
    store.append(run_batch(blob, setup.config, list(range(6))))
    store.close()
    with path.open("a") as f:
        f.write('{"index": 6, "parameters": {"m1": 1.0')  # the kill
    resumed = run_campaign(setup, progress=False, blob=blob, processes=False, checkpoint=path, resume=True)
    whole = run_campaign(setup, progress=False, blob=blob, processes=False)
    assert [asdict(o) for o in resumed.outcomes] == [asdict(o) for o in whole.outcomes]
    lines = path.read_text().splitlines()
    assert len(lines) == 1 + setup.table.samples and all(line.endswith("}") for line in lines)


def test_a_checkpoint_of_another_campaign_is_not_resumed(
    setup: CampaignSetup, blob: LibraryBlob, tmp_path: Path
) -> None:
    path = tmp_path / "samples.jsonl"
    other = campaign_setup(SCENARIO, samples=13)
    Checkpoint.open(path, other.name, fingerprint(other, blob), 13, resume=False).close()
    with pytest.raises(UnderactError, match="checkpoint of another campaign"):
        run_campaign(setup, progress=False, blob=blob, processes=False, checkpoint=path, resume=True)
    path.write_text("not json\n")
    with pytest.raises(UnderactError, match="not an underact campaign checkpoint"):
        run_campaign(setup, progress=False, blob=blob, processes=False, checkpoint=path, resume=True)


def _wait_for_lines(path: Path, lines: int, timeout: float) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists() and path.read_text().count("\n") >= lines:
            return
        time.sleep(0.2)
    raise AssertionError(f"{path} did not reach {lines} lines in {timeout} s")


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_campaign_keeps_its_samples_and_resumes(sig: signal.Signals, tmp_path: Path) -> None:
    """Ctrl-C (SIGINT) or SIGTERM mid-run: every finished sample is in the checkpoint, the command ends at
    once; ``--resume`` runs only the others, and the samples it reused are the first run's, bit for bit."""
    out = tmp_path / "c"
    args = ["campaign", SLOW_SCENARIO, "--samples", "200", "--out", str(out)]
    proc = subprocess.Popen(_cli(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    checkpoint = out / "samples.jsonl"
    _wait_for_lines(checkpoint, 30, 240)
    proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode in (2, 130, -signal.SIGTERM, 128 + signal.SIGTERM), stderr
    if sig == signal.SIGINT:
        assert proc.returncode == 2 and "--resume" in stderr and "Traceback" not in stderr, stderr
    first = {json.loads(line)["index"]: line for line in checkpoint.read_text().splitlines()[1:] if line.endswith("}")}
    assert 29 <= len(first) < 200
    done = subprocess.run(_cli(*args, "--resume"), check=False, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    after = {json.loads(line)["index"]: line for line in checkpoint.read_text().splitlines()[1:]}
    assert sorted(after) == list(range(200))
    assert all(after[k] == line for k, line in first.items())  # reused, not rerun
    samples = json.loads((out / "campaign.json").read_text())["samples"]
    assert [s["index"] for s in samples] == list(range(200))


@pytest.fixture
def local_cluster(tmp_path: Path) -> Iterator[tuple[str, list[subprocess.Popen[bytes]]]]:
    """A Dask scheduler and one worker started here (their PIDs the test's own), stopped afterwards."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    log = (tmp_path / "dask.log").open("wb")
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(port),
             "--no-dashboard"], stdout=log, stderr=log,
        )
    ]  # fmt: skip
    procs.append(_worker(address, log))
    try:
        yield address, procs
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(timeout=30)
        log.close()


def _worker(address: str, log: object) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1", "--no-dashboard",
         "--no-nanny"], stdout=log, stderr=log,  # type: ignore[arg-type]
    )  # fmt: skip


@pytest.mark.slow
def test_a_lost_worker_is_replaced_and_a_lost_scheduler_is_named(
    local_cluster: tuple[str, list[subprocess.Popen[bytes]]], tmp_path: Path
) -> None:
    """Every worker SIGKILLed mid-run (the OOM killer), a new one joining: the library reaches it from the
    scheduler and the campaign completes with every sample. Then the scheduler SIGKILLed mid-run: a one-line
    error naming what finished and the resume command, exit 2, and the finished samples on disk."""
    address, procs = local_cluster
    setup = campaign_setup(SLOW_SCENARIO, samples=120)
    blob = build_library(setup)
    checkpoint = tmp_path / "samples.jsonl"
    result: dict[str, object] = {}

    def run() -> None:
        try:
            result["value"] = run_campaign(setup, address, False, blob, checkpoint=checkpoint)
        except Exception as err:  # the assertion below reports it
            result["error"] = err

    thread = threading.Thread(target=run)
    thread.start()
    _wait_for_lines(checkpoint, 10, 240)
    procs[1].kill()
    procs[1].wait(timeout=30)
    with open(tmp_path / "dask.log", "ab") as log:
        procs.append(_worker(address, log))
    thread.join(timeout=600)
    assert "error" not in result, result.get("error")
    outcomes = result["value"].outcomes  # type: ignore[attr-defined]
    assert [o.index for o in outcomes] == list(range(120))

    out = tmp_path / "cli"
    args = ["campaign", SLOW_SCENARIO, "--samples", "400", "--out", str(out), "--scheduler", address]
    proc = subprocess.Popen(_cli(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_lines(out / "samples.jsonl", 20, 240)
    procs[0].kill()
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 2, stderr
    message = stderr.strip().splitlines()
    assert len(message) == 1 and "stopped after" in message[0] and "--resume" in message[0], stderr


@pytest.mark.parametrize(
    "address", ["http://127.0.0.1:8786", "not-an-address", "tcp://127.0.0.1", "tcp://127.0.0.1:99999", "tcp://h:1/x"]
)
def test_a_scheduler_address_that_is_not_one_is_an_input_error(address: str, tmp_path: Path) -> None:
    done = subprocess.run(
        _cli("campaign", SCENARIO, "--samples", "2", "--out", str(tmp_path / "c"), "--scheduler", address),
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2 and "tcp://HOST:PORT" in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert not (tmp_path / "c").exists()  # refused before anything was built


def _server(reply: bytes | None) -> tuple[socket.socket, threading.Event]:
    """A localhost server that accepts and then says nothing (``reply`` None) or answers ``reply``."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    stop = threading.Event()
    held: list[socket.socket] = []

    def serve() -> None:
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except OSError:
                continue
            held.append(conn)
            if reply is not None:
                try:
                    conn.recv(4096)
                    conn.sendall(reply)
                except OSError:
                    pass
        for c in held:
            c.close()

    threading.Thread(target=serve, daemon=True).start()
    return server, stop


@pytest.mark.parametrize("reply", [None, b"HTTP/1.1 200 OK\r\nContent-Length: 2\r\n\r\nok"])
@pytest.mark.slow
def test_a_scheduler_that_never_answers_is_given_up_in_bounded_time(reply: bytes | None, tmp_path: Path) -> None:
    server, stop = _server(reply)
    port = server.getsockname()[1]
    try:
        t0 = time.monotonic()
        done = subprocess.run(
            _cli("campaign", SCENARIO, "--samples", "2", "--out", str(tmp_path / "c"),
                 "--scheduler", f"tcp://127.0.0.1:{port}", "--connect-timeout", "3"),
            check=False, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        elapsed = time.monotonic() - t0
    finally:
        stop.set()
        server.close()
    assert done.returncode == 2, done.stderr
    assert "cannot reach a Dask scheduler" in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert elapsed < 90  # the build (about 10 s) plus the 3 s bound, not a hang


def test_the_local_cluster_and_its_dashboard_listen_on_localhost_only() -> None:
    """Worker processes and the dashboard: every listening socket of the scheduler on 127.0.0.1 (the dashboard
    of Dask's default listens on every interface)."""
    client, cluster = dask_client(None, processes=True)
    try:
        assert cluster is not None and cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        scheduler = cluster.scheduler
        assert scheduler is not None and scheduler.http_server is not None
        bound = [sock.getsockname()[0] for sock in scheduler.http_server._sockets.values()]
        assert bound and set(bound) == {"127.0.0.1"}, bound
        assert all(a.startswith("tcp://127.0.0.1:") for a in client.scheduler_info()["workers"])
    finally:
        client.close()
        cluster.close()


@pytest.mark.slow
def test_a_large_campaign_fits_in_bounded_memory(tmp_path: Path) -> None:
    """200 000 samples' result, totals and report (campaign.json streamed, the plots on a subset, the failed table
    cut at 200 rows) cost under 1 KB a sample above the process's base — 10⁶ samples well under 1 GB (measured
    once: 10⁶ in 655 MB peak, 199 MB of it the base; the objects kept before took about 6 KB a sample)."""
    script = ROOT / "tests" / "data" / "scripts" / "campaign_memory.py"
    n = 200_000
    done = subprocess.run(
        [sys.executable, str(script), str(n), str(tmp_path / "c"), "20121214"],
        check=False, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    figures = json.loads(done.stdout.splitlines()[-1])
    assert figures["samples"] == n
    per_sample_kb = (figures["peak_MB"] - figures["base_MB"]) * 1024 / n
    assert per_sample_kb < 1.0, figures
    html = (tmp_path / "c" / "report.html").read_text()
    assert html.count("<tr><td>") <= 201 and "more failed samples" in html


@pytest.mark.parametrize(
    ("fault", "said"),
    [(OSError(errno.ENOSPC, "No space left on device"), "the disk is full"), (MemoryError(), "out of memory")],
)
def test_a_full_disk_or_exhausted_memory_keeps_what_finished(
    fault: BaseException, said: str, setup: CampaignSetup, blob: LibraryBlob, tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    """The second batch cannot be written (ENOSPC) or kept (MemoryError): the campaign stops with one sentence
    naming the cause, the count on disk and the resume path; --resume then completes it to the same samples."""
    path = tmp_path / "samples.jsonl"
    real_append = Checkpoint.append
    calls = {"n": 0}

    def failing(self: Checkpoint, outcomes: object) -> None:
        calls["n"] += 1
        if calls["n"] == 2:
            raise fault
        real_append(self, outcomes)  # type: ignore[arg-type]

    monkeypatch.setattr(Checkpoint, "append", failing)
    with pytest.raises(CampaignStopped) as stopped:
        run_campaign(setup, progress=False, blob=blob, processes=False, checkpoint=path)
    lines = path.read_text().splitlines()[1:]
    assert said in str(stopped.value) and f"after {stopped.value.finished} of 12" in str(stopped.value)
    assert stopped.value.checkpoint == str(path) and len(lines) >= 1
    monkeypatch.setattr(Checkpoint, "append", real_append)
    resumed = run_campaign(setup, progress=False, blob=blob, processes=False, checkpoint=path, resume=True)
    assert [asdict(o) for o in resumed.outcomes] == [asdict(o) for o in run_batch(blob, setup.config, list(range(12)))]


@pytest.mark.slow
def test_a_campaign_leaves_nothing_in_the_temporary_folder(tmp_path: Path) -> None:
    """The build, the library and the Dask workers' scratch space (locks, spill) all go with the command."""
    private = tmp_path / "tmp"
    private.mkdir()
    done = subprocess.run(
        _cli("campaign", SCENARIO, "--samples", "8", "--out", str(tmp_path / "c")),
        check=False, capture_output=True, text=True, timeout=300, env={**os.environ, "TMPDIR": str(private)},
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert sorted(str(p.relative_to(private)) for p in private.rglob("*")) == []


def test_the_python_api_checkpoints_and_resumes(tmp_path: Path) -> None:
    import underact as ua

    path = tmp_path / "s.jsonl"
    first = ua.campaign(SCENARIO, samples=4, checkpoint=path)
    again = ua.campaign(SCENARIO, samples=4, checkpoint=path, resume=True)  # nothing left to run
    assert [asdict(o) for o in again.outcomes] == [asdict(o) for o in first.outcomes] and again.workers == 0


def test_campaigns_in_a_keeping_block_share_one_local_cluster_closed_as_it_ends(
    setup: CampaignSetup, blob: LibraryBlob
) -> None:
    """Inside keeping_local_cluster the campaigns share one LocalCluster (started in the background by
    start_local_cluster, its workers already holding the campaign module), bit for bit; a closed one is
    replaced; the block's end closes it, and outside a block no cluster outlives its campaign."""
    from underact.verify.campaign import run
    from underact.verify.campaign.keep import keeping_local_cluster

    with keeping_local_cluster():
        run.start_local_cluster()
        first = run_campaign(setup, blob=blob)
        client = run.local_client()
        address = client.scheduler.address
        assert all(client.run(lambda: "underact.verify.campaign.run" in sys.modules).values())
        with keeping_local_cluster():  # nested: the same cluster, still open after the inner block
            second = run_campaign(setup, blob=blob)
        assert run.local_client().scheduler.address == address and first.scheduler == "LocalCluster"
        assert _samples(first) == _samples(second)
        run.close_local_clusters()
        assert client.status != "running"
        third = run_campaign(setup, blob=blob)
        kept = run.local_client()
        assert kept.scheduler.address != address and _samples(third) == _samples(first)
    assert kept.status != "running" and not run._LOCAL
    fourth = run_campaign(setup, blob=blob)
    assert not run._LOCAL and _samples(fourth) == _samples(first)


def _samples(result: CampaignResult) -> list[dict[str, object]]:
    return [result.outcomes.outcome(k).as_dict() for k in range(result.outcomes.total)]

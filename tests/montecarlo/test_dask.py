"""The same campaign on a real local Dask cluster (scheduler + 2 workers) is bit-identical."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from softlanding.core.errors import InputError
from softlanding.montecarlo import load_adapter, load_campaign, make_campaign, runner
from softlanding.montecarlo.runner import Campaign, read_runs, run_campaign


def toy_campaign(*sets: str) -> Campaign:
    """A validated toy campaign with ``sets`` overrides."""
    cfg, _ = load_campaign(load_adapter("toy"), None, list(sets))
    return make_campaign("toy", cfg)


DASK = Path(sys.executable).parent / "dask"


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A scheduler on 127.0.0.1 (free port) and two single-thread workers; torn down after."""
    if not DASK.exists():
        pytest.fail(f"dask CLI not found at {DASK}")
    tmp = tmp_path_factory.mktemp("dask")
    sched_file = tmp / "scheduler.json"
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "MPLBACKEND": "Agg"}
    procs: list[subprocess.Popen] = []
    logs = []

    def start(args, name):
        log = open(tmp / f"{name}.log", "w")  # noqa: SIM115
        logs.append(log)
        procs.append(
            subprocess.Popen([str(DASK), *args], stdout=log, stderr=subprocess.STDOUT, env=env)
        )

    address = None
    try:
        start(
            [
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(sched_file),
            ],
            "scheduler",
        )
        deadline = time.monotonic() + 30
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        for w in range(2):
            start(
                [
                    "worker",
                    address,
                    "--nthreads",
                    "1",
                    "--no-nanny",
                    "--no-dashboard",
                    "--memory-limit",
                    "0",
                    "--host",
                    "127.0.0.1",
                    "--name",
                    f"w{w}",
                ],
                f"worker{w}",
            )
        from distributed import Client

        with Client(address, timeout="20s") as client:
            client.wait_for_workers(2, timeout=60)
            assert len(client.scheduler_info()["workers"]) == 2
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=3)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for log in logs:
            log.close()


def test_dask_matches_embedded(tmp_path, cluster):
    sets = ("runs=23", "chunk_size=4", "seed=5", "nominal.gust_sigma_mps=0.2")
    c = toy_campaign(*sets)
    emb = run_campaign(c, tmp_path / "emb", progress=False, figures=False)
    dsk = run_campaign(c, tmp_path / "dsk", scheduler=cluster, progress=False, figures=False)
    assert dsk["executor"].startswith("dask")
    # the chunks really ran on the workers: each compiled (and cached) the chunk function
    from distributed import Client

    with Client(cluster, timeout="20s") as client:
        compiled = client.run(lambda: len(runner._CHUNK_FNS))
    assert len(compiled) == 2 and sum(compiled.values()) >= 1
    pd.testing.assert_frame_equal(
        read_runs(tmp_path / "emb"), read_runs(tmp_path / "dsk"), check_exact=True
    )
    assert (tmp_path / "emb" / "runs.parquet").read_bytes() == (
        tmp_path / "dsk" / "runs.parquet"
    ).read_bytes()
    assert emb["success_rate"] == dsk["success_rate"]


def test_unreachable_scheduler_is_an_input_error(tmp_path):
    c = toy_campaign("runs=3")
    with pytest.raises(InputError, match="--scheduler"):
        run_campaign(
            c, tmp_path / "x", scheduler="tcp://127.0.0.1:9", progress=False, connect_timeout_s=1
        )
    assert not (tmp_path / "x").exists()
    assert not (tmp_path / "x.chunks").exists()


def test_probe_accepts_a_real_scheduler(cluster):
    hello = runner.probe_scheduler(cluster, 20.0)
    assert {"compression", "python"} <= set(hello)


# --------------------------------------------------------------- peers that are not schedulers


def _serve(kind: str):
    """A server on 127.0.0.1 (free port) that is not a Dask scheduler; returns (address, stop).

    ``garbage``: accepts and sends bytes that read as an absurd message length (the old client
    tried to allocate exabytes); ``http``: Python's HTTP server (it waits for a request);
    ``silent``: a listening socket that is never accepted (the kernel completes the TCP
    handshake, nothing is ever said)."""
    import socket
    import threading

    if kind == "http":
        from http.server import HTTPServer, SimpleHTTPRequestHandler

        httpd = HTTPServer(("127.0.0.1", 0), SimpleHTTPRequestHandler)
        threading.Thread(target=httpd.serve_forever, daemon=True).start()
        return f"tcp://127.0.0.1:{httpd.server_address[1]}", httpd.shutdown
    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    stop = threading.Event()
    conns = []

    def garbage():
        srv.settimeout(0.2)
        while not stop.is_set():
            try:
                conn, _ = srv.accept()
            except OSError:
                continue
            conns.append(conn)
            conn.sendall(b"\xff" * 64 + b"SSH-2.0-OpenSSH_9.6\r\n")

    if kind == "garbage":
        threading.Thread(target=garbage, daemon=True).start()

    def close():
        stop.set()
        for conn in conns:
            conn.close()
        srv.close()

    return f"tcp://127.0.0.1:{srv.getsockname()[1]}", close


@pytest.mark.parametrize("kind", ["garbage", "http", "silent"])
def test_a_peer_that_is_not_a_dask_scheduler_is_one_line_exit_2(tmp_path, kind):
    """--scheduler at another service: one line naming --scheduler, exit 2, within the
    --connect-timeout, nothing written (before: a 78-line traceback, or a silent hang)."""
    from typer.testing import CliRunner

    from softlanding.cli import app

    address, stop = _serve(kind)
    try:
        out = tmp_path / "mc"
        res = CliRunner().invoke(
            app,
            ["montecarlo", "toy", "--runs", "3", "--no-progress", "--out", str(out),
             "--scheduler", address, "--connect-timeout", "1"],
        )  # fmt: skip
    finally:
        stop()
    assert res.exit_code == 2, res.output
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("error: --scheduler:") and "not a Dask scheduler" in err, err
    assert "Traceback" not in res.output
    assert list(tmp_path.iterdir()) == []


def test_scheduler_address_and_timeout_are_checked():
    with pytest.raises(InputError, match="port must be an integer"):
        runner.connect("tcp://127.0.0.1:99999", 1.0)
    with pytest.raises(InputError, match="--connect-timeout"):
        runner.connect("tcp://127.0.0.1:8786", 0.0)


def test_divert_map_on_dask_matches_embedded(tmp_path, cluster):
    """``softlanding divert-map --scheduler``: the chunks go to the workers, the table is the
    embedded one (same per-site program; rounding may differ only in the last bits)."""
    import numpy as np
    from typer.testing import CliRunner

    from softlanding.cli import app

    sets = ["--set", "divert.half_width_m=40.0", "--set", "divert.spacing_m=20.0",
            "--set", "divert.chunk_size=8", "--no-progress"]  # fmt: skip
    runner = CliRunner()
    a = runner.invoke(app, ["divert-map", "--out", str(tmp_path / "emb"), *sets])
    b = runner.invoke(
        app, ["divert-map", "--out", str(tmp_path / "dask"), "--scheduler", cluster, *sets]
    )
    assert a.exit_code == 0, a.output
    assert b.exit_code == 0, b.output
    ta = pd.read_parquet(tmp_path / "emb" / "divert_map.parquet")
    tb = pd.read_parquet(tmp_path / "dask" / "divert_map.parquet")
    assert len(ta) == 25 and list(ta["status"]) == list(tb["status"])
    np.testing.assert_allclose(tb["fuel_kg"], ta["fuel_kg"], rtol=1e-12)
    sb = json.loads((tmp_path / "dask" / "summary.json").read_text())
    assert sb["chunks"] == 4 and sb["devices"] == 1 and sb["compile_time_s"] == 0.0

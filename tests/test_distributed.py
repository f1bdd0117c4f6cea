"""Frames and tiles on Dask through real worker processes: the same images as the single-process command.

Needs the ``distributed`` package (in the test extra). The cluster tests run
the command in a subprocess, against ``--scheduler local:2`` or a LocalCluster
of 2 worker processes started here (for the test that kills one).
"""

import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from warpmedia.cli.jobs import Job, StageChanged, finished, renderer_for
from warpmedia.io import read_exr
from warpmedia.usd.dependencies import stage_hash

distributed = pytest.importorskip("distributed", reason="pip install 'warpmedia[distributed]'")

STAGE = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "scenes", "lamp_through_fog.usda"))
SMALL = ["--resolution", "32x18", "--spp", "16", "--quiet"]


def run(*args, timeout=900):
    return subprocess.run([sys.executable, "-m", "warpmedia.cli.main", *map(str, args)], capture_output=True, text=True, timeout=timeout)


def frames(pattern, numbers):
    return [read_exr(str(pattern).replace("####", f"{f:04d}")) for f in numbers]


@pytest.fixture(scope="module")
def single(tmp_path_factory):
    """Frames 1..3 by the single-process command."""
    out = tmp_path_factory.mktemp("single") / "ref.####.exr"
    r = run("render", STAGE, "--frames", "1:3", "-o", out, *SMALL)
    assert r.returncode == 0, r.stderr
    return frames(out, range(1, 4))


@pytest.mark.parametrize("tiles", [1, pytest.param(3, marks=pytest.mark.slow)])
def test_frames_and_tiles_on_two_worker_processes_equal_the_single_process_render(tmp_path, single, tiles):
    out = tmp_path / "shot.####.exr"
    r = run("render", STAGE, "--frames", "1:3", "-o", out, "--scheduler", "local:2", "--tiles", tiles, *SMALL)
    assert r.returncode == 0, r.stderr
    assert "dashboard http" in r.stderr and "on 2 workers" in r.stderr
    for (img, header), (ref, ref_header) in zip(frames(out, range(1, 4)), single):
        assert np.array_equal(img, ref) and ref.max() > 0
        assert header["warpmedia:frame"] == ref_header["warpmedia:frame"] and header["warpmedia:interrupted"] == 0
    # frames differ (the lamp moves): the comparison above is not of one image three times
    assert not np.array_equal(single[0][0], single[2][0])

    # re-running the finished job renders nothing: nothing is sent and no file is touched
    stamps = [os.stat(str(out).replace("####", f"{f:04d}")).st_mtime_ns for f in range(1, 4)]
    again = run("render", STAGE, "--frames", "1:3", "-o", out, "--scheduler", "local:2", "--tiles", tiles, *SMALL)
    assert again.returncode == 0, again.stderr
    assert "3 of 3 frames already rendered" in again.stderr and "dashboard" not in again.stderr
    assert stamps == [os.stat(str(out).replace("####", f"{f:04d}")).st_mtime_ns for f in range(1, 4)]


@pytest.mark.slow
def test_resume_checks_the_settings_and_the_finish(tmp_path):
    out = tmp_path / "f.0002.exr"
    r = run("render", STAGE, "--frame", 2, "-o", out, "--resolution", "8x6", "--spp", "4", "--quiet")
    assert r.returncode == 0, r.stderr
    job = Job(scene=STAGE, spp=4, technique="fitted_product_adaptive", resolution=(8, 6), stage_hash=stage_hash(STAGE))
    assert finished(str(out), job, 2)
    assert not finished(str(out), job, 3)  # another frame
    # another version of the stage at the same path (the lamp's intensity changed, say) is not finished either
    for changed in ({"spp": 8}, {"seed": 1}, {"technique": "product"}, {"max_depth": 2}, {"resolution": (16, 12)}, {"stage_hash": "0" * 32}):
        assert not finished(str(out), Job(**{**job.__dict__, **changed}), 2), changed
    assert not finished(str(tmp_path / "missing.exr"), job, 2)
    (tmp_path / "broken.exr").write_bytes(b"not an exr")
    assert not finished(str(tmp_path / "broken.exr"), job, 2)


@pytest.mark.slow
def test_a_worker_killed_mid_frame_loses_nothing(tmp_path):
    settings = ["--resolution", "96x54", "--spp", "64", "--quiet"]
    ref = tmp_path / "ref.####.exr"
    r = run("render", STAGE, "--frames", "1:6", "-o", ref, "--threads", "1", *settings)
    assert r.returncode == 0, r.stderr
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
    client = distributed.Client(cluster)
    try:
        out = tmp_path / "shot.####.exr"
        job = subprocess.Popen([sys.executable, "-m", "warpmedia.cli.main", "render", STAGE, "--frames", "1:6", "-o", str(out), "--scheduler", cluster.scheduler_address, *settings], stderr=subprocess.PIPE, text=True)
        # wait until the workers are warm (a frame is written) and one of them is in the middle of a frame
        deadline = time.time() + 120
        victim = None
        while victim is None and time.time() < deadline and job.poll() is None:
            time.sleep(0.05)
            if not any(os.path.exists(str(out).replace("####", f"{f:04d}")) for f in range(1, 7)):
                continue
            busy = [w for w, tasks in client.processing().items() if tasks]
            if busy:
                victim = busy[0]
        assert victim is not None, "no frame was in progress to interrupt"
        pid = client.run(os.getpid, workers=[victim])[victim]
        lost = client.processing()[victim]
        os.kill(pid, signal.SIGKILL)
        _, err = job.communicate(timeout=240)
        assert job.returncode == 0, err
        assert lost, "the killed worker had a frame in progress"
        for (img, _), (expected, _) in zip(frames(out, range(1, 7)), frames(ref, range(1, 7))):
            assert np.array_equal(img, expected)
    finally:
        client.close()
        cluster.close()


def test_a_missing_extra_is_one_line_and_exit_2(tmp_path):
    code = "import sys; sys.modules['distributed'] = None; from warpmedia.cli.main import main; sys.exit(main(sys.argv[1:]))"
    r = subprocess.run([sys.executable, "-c", code, "render", STAGE, "--frames", "1:2", "-o", str(tmp_path / "x.####.exr"), "--scheduler", "local:2"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install 'warpmedia[distributed]'" in lines[0] and "Traceback" not in r.stderr
    assert os.listdir(tmp_path) == []


@pytest.mark.slow
def test_ctrl_c_keeps_the_frames_written_and_a_rerun_renders_only_the_rest(tmp_path):
    out = tmp_path / "x.####.exr"
    args = ["render", STAGE, "--frames", "1:8", "-o", str(out), "--scheduler", "local:2", "--resolution", "96x54", "--spp", "64", "--quiet"]
    job = subprocess.Popen([sys.executable, "-m", "warpmedia.cli.main", *args], stderr=subprocess.PIPE, text=True)
    first = str(out).replace("####", "0001")
    deadline = time.time() + 120
    while not any(os.path.exists(str(out).replace("####", f"{f:04d}")) for f in range(1, 9)) and job.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    job.send_signal(signal.SIGINT)
    _, err = job.communicate(timeout=120)
    assert job.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    written = [f for f in range(1, 9) if os.path.exists(str(out).replace("####", f"{f:04d}"))]
    assert 1 <= len(written) < 8, written
    job_spec = Job(scene=STAGE, spp=64, technique="fitted_product_adaptive", resolution=(96, 54), stage_hash=stage_hash(STAGE))
    assert all(finished(str(out).replace("####", f"{f:04d}"), job_spec, f) for f in written)
    again = run(*args)
    assert again.returncode == 0, again.stderr
    assert f"{len(written)} of 8 frames already rendered" in again.stderr
    assert all(os.path.exists(str(out).replace("####", f"{f:04d}")) for f in range(1, 9)) and os.path.exists(first)


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--tiles", "3"], "--tiles needs --scheduler"),
        (["--scheduler", "local:x"], "local:K"),
        (["--scheduler", "local:2", "--time", "1"], "give --spp"),
        (["--scheduler", "local:2", "--samples", "0:4"], "--samples"),
    ],
)
def test_bad_distributed_options_are_one_line_and_exit_2(tmp_path, extra, needle):
    r = run("render", STAGE, "-o", tmp_path / "x.exr", *extra)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in r.stderr, r.stderr
    assert os.listdir(tmp_path) == []


def test_a_worker_refuses_a_stage_that_differs_from_the_commands(tmp_path):
    copy = tmp_path / "lamp.usda"
    shutil.copy(STAGE, copy)
    job = Job(scene=str(copy), spp=1, technique="fitted_product_adaptive", resolution=(8, 6), stage_hash=stage_hash(copy))
    copy.write_text(copy.read_text() + "\n")  # another version of the stage at the same path: one more byte
    with pytest.raises(StageChanged, match="lamp.usda: this worker's copy of the stage or of its assets differs"):
        renderer_for(job, 1)


def listening(process):
    """The addresses the process and its children listen on."""
    import psutil

    return [(p.pid, c.laddr.ip) for p in [process, *process.children(recursive=True)] for c in p.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN]


def test_a_local_cluster_listens_on_the_loopback_interface_only():
    import psutil

    from warpmedia.cli.distributed import open_client

    client, cluster = open_client("local:1", distributed)
    try:
        addresses = listening(psutil.Process())
        # the scheduler, its dashboard (it was on 0.0.0.0 while the link said 127.0.0.1), the worker and its nanny
        assert len(addresses) >= 3 and {ip for _, ip in addresses} == {"127.0.0.1"}, addresses
        assert client.dashboard_link.startswith("http://127.0.0.1:")
    finally:
        client.close()
        cluster.close()


def self_signed_certificate(folder):
    """(certificate, key) files of a self-signed certificate for 127.0.0.1, made with openssl."""
    cert, key = folder / "cert.pem", folder / "key.pem"
    r = subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-subj", "/CN=127.0.0.1", "-keyout", str(key), "-out", str(cert)], capture_output=True)
    if r.returncode != 0:
        pytest.skip("openssl cannot make a certificate here")
    return cert, key


@pytest.mark.slow
def test_a_tls_scheduler_takes_dasks_own_security_configuration(tmp_path):
    if shutil.which("openssl") is None:
        pytest.skip("no openssl to make a certificate")
    cert, key = self_signed_certificate(tmp_path)
    security = distributed.Security(tls_ca_file=str(cert), tls_client_cert=str(cert), tls_client_key=str(key), tls_scheduler_cert=str(cert), tls_scheduler_key=str(key), tls_worker_cert=str(cert), tls_worker_key=str(key), require_encryption=True)
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, protocol="tls://", host="127.0.0.1", dashboard_address=None, security=security)
    try:
        assert cluster.scheduler_address.startswith("tls://")
        out = tmp_path / "f.####.exr"
        args = ["render", STAGE, "--frames", "1:1", "-o", out, "--scheduler", cluster.scheduler_address, "--resolution", "8x6", "--spp", "2", "--quiet"]
        # without certificates the client cannot connect: one line, exit 2
        r = run(*args)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "cannot connect" in r.stderr, r.stderr
        # with Dask's own configuration, here its environment variables, it renders
        env = {
            "DASK_DISTRIBUTED__COMM__TLS__CA_FILE": str(cert),
            "DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT": str(cert),
            "DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY": str(key),
            "DASK_DISTRIBUTED__COMM__REQUIRE_ENCRYPTION": "True",
        }
        r = subprocess.run([sys.executable, "-m", "warpmedia.cli.main", *map(str, args)], capture_output=True, text=True, timeout=900, env={**os.environ, **env})
        assert r.returncode == 0, r.stderr
        img, header = read_exr(str(out).replace("####", "0001"))
        assert img.shape == (6, 8, 3) and header["warpmedia:spp"] == 2
    finally:
        cluster.close()

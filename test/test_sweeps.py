"""Sweeps in chunks: the plan, chunked == unchunked bytes, and the CLI on a real 2-worker dask cluster."""

import io
import socket
import subprocess
import sys

import numpy as np
import pytest

from tugwar_ros import sweeps
from tugwar_ros.cli.main import main
from tugwar_ros.errors import TugwarInputError
from tugwar_ros.io.motor_file import load_motor
from tugwar_ros.model import monte_carlo, motor_coefficients, velocity_profile
from tugwar_ros.sweeps import ChunkedProfile, DaskRunner, open_cluster, plan_chunks, serial_runner, validate_scheduler

from conftest import MOTORS, wait_for


def run(capsys, *argv):
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def children():
    """Live child processes of this test process (a local cluster's workers and the forkserver
    that forks them would be some), but multiprocessing's resource tracker: the first spawned
    process starts it, for the parent's life."""
    import psutil

    live = []
    for child in psutil.Process().children(recursive=True):
        try:
            if child.status() != psutil.STATUS_ZOMBIE and "resource_tracker" not in " ".join(child.cmdline()):
                live.append(child)
        except psutil.NoSuchProcess:
            pass
    return live


@pytest.mark.parametrize("motors, frequencies, chunk_cases", [(1, 1, 1), (1, 75, 16), (31, 75, 256), (7, 3, 5),
                                                              (101, 200, 256), (4, 10, 1)])
def test_plan_covers_every_case_once_within_the_chunk_size(motors, frequencies, chunk_cases):
    chunks = plan_chunks(motors, frequencies, chunk_cases)
    hits = np.zeros((motors, frequencies), dtype=int)
    for chunk in chunks:
        assert 1 <= chunk.size <= chunk_cases
        hits[np.ix_(chunk.rows, chunk.columns)] += 1
    assert (hits == 1).all()
    again = plan_chunks(motors, frequencies, chunk_cases)
    assert [(c.rows.tolist(), c.columns.tolist()) for c in again] == \
        [(c.rows.tolist(), c.columns.tolist()) for c in chunks]


def test_plan_deals_frequencies_round_robin():
    chunks = plan_chunks(1, 10, 4)  # 3 groups: every chunk spans the band, cheap and slow frequencies mixed
    assert [c.columns.tolist() for c in chunks] == [[0, 3, 6, 9], [1, 4, 7], [2, 5, 8]]


def test_chunked_profile_gives_the_bytes_of_one_batch():
    # fig5 has 2 helices, fig6 3: the padded width must stay that of the whole batch
    coefficients = motor_coefficients([load_motor(MOTORS / "fig5.yaml"), load_motor(MOTORS / "fig6.yaml")])
    frequencies = np.linspace(-9.0, 12.0, 23)
    whole = velocity_profile(coefficients, frequencies, tolerance=1e-3)
    for chunk_cases in (1, 5, 64):
        chunked = ChunkedProfile(serial_runner, chunk_cases)(coefficients, frequencies, tolerance=1e-3)
        for name in ("velocity", "error", "converged"):
            assert getattr(chunked, name).tobytes() == getattr(whole, name).tobytes(), (name, chunk_cases)
            assert getattr(chunked, name).dtype == getattr(whole, name).dtype


def test_chunked_monte_carlo_draws_once_and_gives_the_same_bytes():
    motor = load_motor(MOTORS / "fig8.yaml")
    frequencies = np.linspace(0.5, 30.0, 9)
    whole = monte_carlo(motor, frequencies, count=7, error=0.05, seed=4, tolerance=1e-3)
    chunked = monte_carlo(motor, frequencies, count=7, error=0.05, seed=4, tolerance=1e-3,
                          profile=ChunkedProfile(serial_runner, 4))
    for name in ("velocities", "nominal", "mean", "spread", "wrong_way", "errors"):
        assert getattr(chunked, name).tobytes() == getattr(whole, name).tobytes(), name


@pytest.mark.slow
@pytest.mark.subprocess
def test_without_cluster_options_dask_is_never_imported(tmp_path):
    code = f"""
import sys
from tugwar_ros.cli.main import main
from tugwar_ros.errors import TugwarInputError
assert main(['profile', 'fig5', '--frequencies', '3,7']) == 0
assert main(['montecarlo', 'fig8', '--count', '2', '--error', '0.05', '--seed', '1', '--frequencies', '4,20',
             '--tolerance', '2e-3']) == 0
assert main(['figures', '--out', {str(tmp_path)!r}, '--only', '5']) == 0
loaded = sorted(name for name in sys.modules if name.split('.')[0] in ('dask', 'distributed'))
print('LOADED', loaded)
"""
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.splitlines()[-1] == "LOADED []"


def closed_port() -> int:
    """A loopback port nothing listens on (bound, then released)."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.mark.parametrize("options, expected", [
    (["--workers", "0"], "--workers = 0 is out of range; allowed: 1 .. "),
    (["--workers", "two"], "--workers = 'two' is not an integer; allowed: an integer >= 1"),
    (["--workers", "2", "--chunk-cases", "1.5"], "--chunk-cases = '1.5' is not an integer"),
    (["--scheduler", "tcp://127.0.0.1:PORT", "--connect-timeout", "soon"], "--connect-timeout = 'soon' is not a"),
    (["--scheduler", "tcp://127.0.0.1:PORT", "--connect-timeout", "nan"], "--connect-timeout = 'nan' is not a"),
    (["--workers", "10000"], "--workers = 10000 is out of range; allowed: 1 .. "),
    (["--scheduler", "not an address"], "--scheduler 'not an address' is not a scheduler address; allowed:"),
    (["--scheduler", "tcp://127.0.0.1:99999"], "is not a scheduler address; allowed:"),
    (["--scheduler", "udp://127.0.0.1:8786"], "is not a scheduler address; allowed:"),
    (["--scheduler", "tcp://127.0.0.1:PORT", "--connect-timeout", "1"], "no dask scheduler answered within 1 s"),
    (["--scheduler", "tcp://127.0.0.1:PORT", "--connect-timeout", "0"], "--connect-timeout = 0.0 is out of range"),
    (["--scheduler", "tcp://127.0.0.1:PORT", "--dashboard"], "--dashboard applies to the local cluster"),
    (["--workers", "2", "--chunk-cases", "0"], "--chunk-cases = 0 is out of range; allowed: 1 .. 1000000, whole"),
    (["--chunk-cases", "8"], "--chunk-cases applies to a cluster run only"),
    (["--connect-timeout", "3"], "--connect-timeout applies to a cluster run only"),
    # a Dask cluster runs code in the client (pickles): another machine needs TLS (no connection is tried)
    (["--scheduler", "tcp://10.0.0.5:8786"], "--scheduler tcp://10.0.0.5:8786 is another machine without TLS"),
    (["--scheduler", "ws://lab-head:8786"], "is another machine without TLS: a Dask scheduler and its workers can run "
                                            "any code in this process"),
    (["--scheduler", "tls://127.0.0.1:PORT"], "is encrypted: it needs --tls-ca, --tls-cert and --tls-key"),  # TypeError
    (["--scheduler", "wss://127.0.0.1:PORT"], "is encrypted: it needs --tls-ca, --tls-cert and --tls-key"),
    (["--scheduler", "tcp://127.0.0.1:PORT", "--tls-ca", "PEM", "--tls-cert", "PEM", "--tls-key", "PEM"],
     "--tls-ca/--tls-cert/--tls-key apply to a tls:// or wss:// scheduler; allowed: tls://127.0.0.1:"),
    (["--scheduler", "tls://127.0.0.1:PORT", "--tls-ca", "PEM"], "TLS needs --tls-ca, --tls-cert and --tls-key "
                                                                 "together (--tls-cert, --tls-key missing)"),
    (["--scheduler", "tls://127.0.0.1:PORT", "--tls-ca", "PEM", "--tls-cert", "PEM", "--tls-key", "/nowhere.pem"],
     "--tls-key '/nowhere.pem' is not a readable file"),
    (["--workers", "2", "--insecure"], "--tls-ca/--tls-cert/--tls-key and --insecure apply to --scheduler only"),
    (["--insecure"], "--insecure applies to a cluster run only"),
    (["--tls-ca", "PEM"], "--tls-ca applies to a cluster run only"),
])
def test_bad_cluster_options_are_one_line_and_exit_2(capsys, options, expected):
    options = [option.replace("PORT", str(closed_port())).replace("PEM", __file__) for option in options]
    code, out, err = run(capsys, "profile", "fig5", "--frequencies", "3,7", *options)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("tugwar profile: error: ") and expected in err, err
    assert not children()


def test_dashboard_without_bokeh_is_one_line(capsys, monkeypatch):
    import importlib.util

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "bokeh" else find_spec(name, *a))
    code, out, err = run(capsys, "profile", "fig5", "--frequencies", "3", "--workers", "1", "--dashboard")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "--dashboard needs the bokeh package" in err


def test_local_cluster_listens_on_loopback_only_and_has_no_dashboard():
    import urllib.error
    import urllib.request

    import psutil

    before = {(c.laddr.ip, c.laddr.port) for c in psutil.Process().net_connections("inet")
              if c.status == psutil.CONN_LISTEN}
    with open_cluster(workers=2) as client:
        info = client.scheduler_info()
        assert info["address"].startswith("tcp://127.0.0.1:")
        assert len(info["workers"]) == 2
        listening = [(c.laddr.ip, c.laddr.port) for process in [psutil.Process(), *children()]
                     for c in process.net_connections("inet") if c.status == psutil.CONN_LISTEN]
        opened = [address for address in listening if address not in before]
        assert len(opened) >= 5  # scheduler, its HTTP server, 2 nannies, 2 workers
        assert all(ip == "127.0.0.1" for ip, _ in opened), opened
        http = info["services"]["dashboard"]  # Dask's name for the scheduler's HTTP server
        for route in ("status", "info/main/workers.html", "health", "metrics", "json/identity.json"):
            with pytest.raises(urllib.error.HTTPError) as answer:
                urllib.request.urlopen(f"http://127.0.0.1:{http}/{route}", timeout=10)
            assert answer.value.code == 404, route
    assert not children()


def test_scheduler_addresses_are_normalized():
    assert validate_scheduler("10.0.0.5:8786") == "tcp://10.0.0.5:8786"
    assert validate_scheduler("tls://node-3.cluster:8786") == "tls://node-3.cluster:8786"
    assert validate_scheduler("tcp://[::1]:8786") == "tcp://[::1]:8786"


CASES = {
    "profile": ["profile", "fig5", "fig6", "--range", "0.5", "12", "9", "--format", "json", "--tolerance", "1e-3"],
    "montecarlo": ["montecarlo", "fig8", "--count", "5", "--error", "0.05", "--seed", "3", "--range", "1", "30", "6",
                   "--tolerance", "2e-3", "--format", "json"],
}


@pytest.fixture
def always_pays(monkeypatch):
    """Small sweeps on a cluster all the same: no sweep is too small for the workers to pay."""
    monkeypatch.setattr(sweeps, "PAYING_SECONDS", 0.0)


@pytest.mark.slow
@pytest.mark.parametrize("command", sorted(CASES))
def test_workers_2_prints_the_serial_bytes(capsys, always_pays, command):
    code, serial, _ = run(capsys, *CASES[command])
    assert code == 0
    code, clustered, _ = run(capsys, *CASES[command], "--workers", "2", "--chunk-cases", "4")
    assert code == 0
    assert clustered == serial
    assert not children(), "the local cluster's processes outlived the command"


@pytest.mark.slow
def test_figures_with_workers_2_write_the_serial_files(capsys, always_pays, tmp_path):
    # two figures through one cluster; Fig. 8's Monte Carlo goes through the montecarlo command's test
    code, serial_list, _ = run(capsys, "figures", "--out", str(tmp_path / "serial"), "--only", "3,5")
    assert code == 0
    code, cluster_list, _ = run(capsys, "figures", "--out", str(tmp_path / "cluster"), "--only", "3,5",
                                "--workers", "2", "--chunk-cases", "128")
    assert code == 0
    names = sorted(path.name for path in (tmp_path / "serial").iterdir())
    assert names == ["fig3.csv", "fig3.png", "fig5.csv", "fig5.png", "fig5_points.csv"]
    assert sorted(path.name for path in (tmp_path / "cluster").iterdir()) == names
    for name in names:
        assert (tmp_path / "cluster" / name).read_bytes() == (tmp_path / "serial" / name).read_bytes(), name
    assert cluster_list.replace("cluster", "serial") == serial_list
    assert not children()


def test_a_sweep_too_small_to_pay_is_solved_serially_and_said_in_one_line(capsys, monkeypatch):
    def no_cluster(**options):
        raise AssertionError("a cluster was started")

    argv = CASES["montecarlo"]
    code, serial, serial_err = run(capsys, *argv)
    assert code == 0
    monkeypatch.setattr(sweeps, "open_cluster", no_cluster)
    code, small, err = run(capsys, *argv, "--workers", "2")
    assert code == 0 and small == serial
    said = [line for line in err.splitlines() if line not in serial_err.splitlines()]
    assert len(said) == 1 and said[0].startswith("tugwar: --workers 2: about "), err
    assert "too little for 2 workers to pay back a cluster's start-up" in said[0]
    assert said[0].endswith("solved here, serially")


def test_the_pilot_estimates_the_whole_grid_from_a_spread_of_cases():
    pilot = sweeps.pilot_chunk(801, 120)  # about 1 case in 64: every 8th realization x every 8th frequency
    assert pilot.rows.tolist() == list(range(0, 801, 8)) and pilot.columns.tolist() == list(range(0, 120, 8))
    pilot = sweeps.pilot_chunk(201, 120)  # 1 in 64 would be 376 cases: 1024 at least, 1 in 23.55
    assert pilot.rows.tolist() == list(range(0, 201, 5)) and pilot.columns.tolist() == list(range(0, 120, 5))
    assert sweeps.pilot_chunk(4, 200).size == 200 and sweeps.pilot_chunk(1, 1).size == 1  # small: a quarter
    coefficients = motor_coefficients([load_motor(MOTORS / "fig6.yaml")] * 16)
    seconds = sweeps.estimate_serial_seconds(coefficients, np.linspace(0.5, 12.0, 64), "coupled",
                                             {"tolerance": 1e-3})
    assert 0 < seconds < sweeps.PAYING_SECONDS


def test_chunks_for_a_cluster_are_a_few_per_worker_and_not_small():
    assert sweeps.auto_chunk_cases(401 * 120, 2) == 3008  # 16 chunks, 8 a worker
    assert sweeps.auto_chunk_cases(1000, 2) == sweeps.MIN_CHUNK_CASES
    assert sweeps.auto_chunk_cases(10**9, 2) == sweeps.MAX_AUTO_CHUNK_CASES


def test_this_process_solves_chunks_while_the_cluster_starts(monkeypatch):
    import threading

    coefficients = motor_coefficients([load_motor(MOTORS / "fig5.yaml"), load_motor(MOTORS / "fig6.yaml")])
    frequencies = np.linspace(0.5, 12.0, 6)
    whole = velocity_profile(coefficients, frequencies, tolerance=1e-3)
    solved, all_solved = [], threading.Event()
    solve_chunk = sweeps.solve_chunk

    def counted(*task):
        answer = solve_chunk(*task)
        solved.append(task)
        if len(solved) == 4:  # 2 motors x 6 frequencies in chunks of 3: 4 chunks
            all_solved.set()
        return answer

    def start():  # a cluster that comes up only once this process has solved every chunk
        all_solved.wait()
        return "cluster", "client"

    monkeypatch.setattr(sweeps, "solve_chunk", counted)
    runner = sweeps.WhileStarting(start, progress=False)
    chunked = ChunkedProfile(runner, 3)(coefficients, frequencies, tolerance=1e-3)
    assert len(solved) == 4 and runner.started == ("cluster", "client")
    for name in ("velocity", "error", "converged"):
        assert getattr(chunked, name).tobytes() == getattr(whole, name).tobytes(), name

    def fails():
        raise RuntimeError("no cluster today")

    with pytest.raises(RuntimeError, match="no cluster today"):
        ChunkedProfile(sweeps.WhileStarting(fails, progress=False), 3)(coefficients, frequencies, tolerance=1e-3)


def test_workers_of_the_local_cluster_do_not_trim_malloc_and_run_one_thread():
    import os

    with open_cluster(workers=2) as client:
        # distributed's own default would be MALLOC_TRIM_THRESHOLD_=65536 (the solver's temporaries
        # unmapped and faulted back at every window)
        assert set(client.run(os.environ.get, "MALLOC_TRIM_THRESHOLD_").values()) == {None}
        for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
            assert set(client.run(os.environ.get, name).values()) == {"1"}, name
        assert set(client.run(lambda: __import__("dask").config.get("distributed.worker.profile.enabled"))
                   .values()) == {False}
    assert not children()


class FinishedTasks:
    """A scheduler plugin that records the keys of the tasks that finished (reached memory)."""

    name = "finished-tasks"

    def __init__(self):
        self.keys = []

    def transition(self, key, start, finish, *args, **kwargs):
        if finish == "memory":
            self.keys.append(str(key))


@pytest.fixture(scope="module")
def existing_cluster():
    """A 2-worker cluster started apart from the command, as a lab's cluster would be."""
    from distributed import LocalCluster
    from distributed.diagnostics.plugin import SchedulerPlugin

    # no HTTP server on a fixed port (8787): the other pytest-xdist worker may hold it
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None,
                      scheduler_kwargs=dict(dashboard=False, dashboard_address="127.0.0.1:0")) as cluster:
        finished = type("Recorder", (FinishedTasks, SchedulerPlugin), {})()
        cluster.scheduler.add_plugin(finished)
        yield cluster, finished


@pytest.mark.xdist_group("existing_cluster")  # one worker starts the module's cluster for both tests
@pytest.mark.slow
def test_scheduler_runs_the_chunks_on_an_existing_cluster(capsys, existing_cluster):
    cluster, finished = existing_cluster
    argv = CASES["profile"]
    code, serial, _ = run(capsys, *argv)
    assert code == 0
    code, clustered, err = run(capsys, *argv, "--scheduler", cluster.scheduler_address, "--chunk-cases", "3")
    assert code == 0 and clustered == serial, err
    # 2 motors x 9 frequencies in chunks of <= 3 cases: 6 chunks ran on the cluster's workers
    assert sum(key.startswith("solve_chunk-") for key in finished.keys) == 6, finished.keys
    assert len(cluster.scheduler.workers) == 2  # the command closed its client, not the cluster


class Terminal(io.StringIO):
    def isatty(self):
        return True


@pytest.mark.xdist_group("existing_cluster")
@pytest.mark.slow
def test_progress_bar_counts_chunks_on_a_terminal_only(monkeypatch, existing_cluster):
    from distributed import Client

    cluster, _ = existing_cluster
    coefficients = motor_coefficients([load_motor(MOTORS / "fig5.yaml")])
    frequencies = np.linspace(1.0, 12.0, 5)
    with Client(cluster) as client:
        for terminal, shown in ((Terminal(), True), (io.StringIO(), False)):
            monkeypatch.setattr(sys, "stderr", terminal)
            profile = ChunkedProfile(DaskRunner(client, label="sweep"), chunk_cases=1)
            profile(coefficients, frequencies, tolerance=1e-3)
            monkeypatch.undo()
            # a bar over the 5 chunks (cleared when done), and nothing at all when stderr is no terminal
            assert ("sweep:   0%" in terminal.getvalue() and "0/5 [" in terminal.getvalue()) == shown, \
                terminal.getvalue()


SEVEN = "name: seven\nhelices:\n" + "".join(
    f"- {{chirality: {1 - 2 * (k % 2)}, pitch_angle: 0.7, turns: 2.0, magnetization: {1.0 + k}}}\n" for k in range(7))
LOW_DRAG = "name: slick\ndrag_ratio: 0.05\nhelices:\n- {chirality: 1, pitch_angle: 0.785, turns: 5.0, magnetization: 1.0}\n"


@pytest.mark.parametrize("text, model, expected", [
    (SEVEN, "coupled", "coupled model: a motor has 7 helices; allowed: at most 6"),
    (LOW_DRAG, "mean-field", "mean-field model: a helix's own coupling"),
])
def test_a_motor_the_model_refuses_is_refused_before_a_cluster_starts(capsys, monkeypatch, tmp_path, text, model,
                                                                      expected):
    from tugwar_ros import sweeps

    def no_cluster(**options):
        raise AssertionError("a cluster was started")

    monkeypatch.setattr(sweeps, "open_cluster", no_cluster)
    path = tmp_path / "motor.yaml"
    path.write_text(text)
    code, out, err = run(capsys, "profile", str(path), "--frequencies", "1", "--workers", "1", "--model", model)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("tugwar profile: error: ") and expected in err, err


def test_a_chunked_sweep_checks_the_whole_input_before_any_chunk():
    def runner(tasks):
        raise AssertionError("a chunk was solved")

    coefficients = motor_coefficients([load_motor(MOTORS / "fig5.yaml")])
    solve = ChunkedProfile(runner, chunk_cases=1)
    with pytest.raises(TugwarInputError, match="step = 0"):
        solve(coefficients, [3.0, 7.0], model="coupled", step=0.0)
    with pytest.raises(TugwarInputError, match="not finite"):
        solve(coefficients, [3.0, np.nan], model="decoupled")
    with pytest.raises(TugwarInputError, match="model = 'nope' is unknown"):
        solve(coefficients, [3.0], model="nope")


def test_a_task_that_fails_on_a_worker_prints_no_traceback(capfd):
    coefficients = motor_coefficients([load_motor(MOTORS / "fig5.yaml")])
    with open_cluster(workers=1) as client:
        with pytest.raises(TugwarInputError, match="model = 'nope' is unknown"):
            DaskRunner(client, progress=False)([(coefficients, np.array([3.0]), "nope", {})])
    err = capfd.readouterr().err
    assert "Traceback" not in err and "Compute Failed" not in err, err


def silent_peer(answer: bytes | None):
    """A loopback server in a thread: accepts, then sends ``answer`` and closes (None: never answers,
    keeping the connection open).  Returns (port, stop)."""
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    server.settimeout(0.1)
    held, stop = [], threading.Event()

    def serve():
        while not stop.is_set():
            try:
                connection, _ = server.accept()
            except OSError:
                continue
            if answer is None:
                held.append(connection)
            else:
                connection.sendall(answer)
                connection.close()
        for connection in held:
            connection.close()
        server.close()

    threading.Thread(target=serve, daemon=True).start()
    return server.getsockname()[1], stop


def run_cli(*argv, timeout=120):
    """The tugwar command in a process of its own (a hang ends in the timeout, not in a stuck test run)."""
    code = "import sys; from tugwar_ros.cli.main import main; sys.exit(main())"
    return subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("answer, expected", [
    (None, "no dask scheduler answered within 2 s"),  # accepted and never answered: hung for ever
    (b"\xff" * 64, "did not answer as a dask scheduler"),  # garbage: an ArrayMemoryError of EiB, struct.error
    (b"", "no dask scheduler answered within 2 s"),  # closes at once
])
def test_a_peer_that_is_no_scheduler_is_one_line_in_bounded_time(answer, expected):
    port, stop = silent_peer(answer)
    try:
        result = run_cli("profile", "fig5", "--frequencies", "3", "--scheduler", f"tcp://127.0.0.1:{port}",
                         "--connect-timeout", "2")
    finally:
        stop.set()
    assert result.returncode == 2 and result.stdout == "", result.stderr[-2000:]
    assert result.stderr.count("\n") == 1 and expected in result.stderr, result.stderr


@pytest.fixture(scope="module")
def certificate(tmp_path_factory):
    """A self-signed certificate for 127.0.0.1 (its own CA) and its key, made by openssl."""
    import shutil

    if shutil.which("openssl") is None:
        pytest.skip("no openssl to make a certificate")
    folder = tmp_path_factory.mktemp("tls")
    cert, key = folder / "cert.pem", folder / "key.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj", "/CN=127.0.0.1",
                    "-addext", "subjectAltName=IP:127.0.0.1", "-keyout", str(key), "-out", str(cert)],
                   check=True, capture_output=True, timeout=60)
    return str(cert), str(key)


def test_a_tls_scheduler_gives_the_serial_bytes(capsys, certificate):
    """tls:// failed with a TypeError when no Dask TLS settings existed: --tls-* are those settings."""
    from distributed import LocalCluster
    from distributed.security import Security

    cert, key = certificate
    security = Security(tls_ca_file=cert, tls_scheduler_cert=cert, tls_scheduler_key=key, tls_worker_cert=cert,
                        tls_worker_key=key, tls_client_cert=cert, tls_client_key=key, require_encryption=True)
    code, serial, _ = run(capsys, *CASES["profile"])
    assert code == 0
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1", protocol="tls://",
                      security=security, dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tls://127.0.0.1:")
        tls = ["--tls-ca", cert, "--tls-cert", cert, "--tls-key", key]
        code, clustered, err = run(capsys, *CASES["profile"], "--scheduler", address, *tls)
        assert code == 0, err
        assert clustered == serial
        # the same scheduler without TLS is refused in one line (encrypted scheme, no files)
        code, out, err = run(capsys, *CASES["profile"], "--scheduler", address)
        assert code == 2 and err.count("\n") == 1 and "is encrypted: it needs --tls-ca" in err


def test_a_tls_peer_that_closes_is_one_line(certificate):
    """wss:// to a server that closes at once raised a ValueError from the websocket layer."""
    cert, key = certificate
    port, stop = silent_peer(b"")
    try:
        for scheme in ("tls", "wss"):
            result = run_cli("profile", "fig5", "--frequencies", "3", "--scheduler", f"{scheme}://127.0.0.1:{port}",
                             "--tls-ca", cert, "--tls-cert", cert, "--tls-key", key, "--connect-timeout", "3")
            assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr[-2000:]
            assert f"--scheduler {scheme}://127.0.0.1:{port}" in result.stderr
    finally:
        stop.set()


def test_a_cluster_whose_workers_all_died_is_one_line():
    """After repeated worker deaths the local cluster had no worker left and the sweep waited
    silently for ever.  (Killed, a worker is restarted by its nanny, which runs in this process;
    the cluster is brought to no worker by scaling it down instead.)"""
    coefficients = motor_coefficients([load_motor(MOTORS / "fig5.yaml")])
    before = {child.pid for child in children()}  # an earlier test's processes may still be ending
    with open_cluster(workers=1) as client:
        client.cluster.scale(0)
        assert wait_for(lambda: not client.scheduler_info()["workers"], 60)
        with pytest.raises(TugwarInputError, match="the dask cluster has had no worker for 2 s"):
            ChunkedProfile(DaskRunner(client, progress=False, no_workers_grace=2.0), 4)(
                coefficients, np.linspace(1.0, 9.0, 8), tolerance=1e-3)
    assert not {child.pid for child in children()} - before

"""Issue 17, section 5: resources, hangs and tracebacks.

    14  --substeps is counted in the simulation's size limits before anything is allocated
    15  the pool workers of a sweep end when the sweep is killed with SIGKILL
    16  a user file argument that is a FIFO (or a device) is refused at once
    17  what ended in an internal error (exit 4, a traceback) is one line and exit 2
    18  --dask-local serves no dashboard
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time

import pytest
import yaml

import fogen
from fogen.cli import main
from fogen.core.errors import FogenError, SpecError
from fogen.frontend.schema import MAX_PLANT_STEPS, MAX_SIMULATION_STEPS, simulation_size_problem
from support.helpers import EXAMPLES, ROOT

SPEC_PATH = EXAMPLES / "paper_second_order_tracking.yaml"
SWEEP = """\
sampling: random
N: 1
t_end: 0.3
metrics: [sup_u]
parameters:
  theta[1][0]: {distribution: uniform, low: 0.5, high: 1.5}
"""
SPACE = "t_end: 0.3\nsearch:\n  eta: {low: 1, high: 8}\n"


def run_cli(capsys, *args) -> tuple[int, str]:
    capsys.readouterr()
    code = main([str(a) for a in args])
    return code, capsys.readouterr().err


def one_error_line(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fogen: error: "), stderr
    assert "Traceback" not in stderr and "internal error" not in stderr, stderr
    return lines[0]


# --- 14: the size of a sampled run --------------------------------------------------------

def test_size_limits_count_the_plant_steps_and_the_logged_rows():
    samples = MAX_SIMULATION_STEPS                      # t_end / h at the limit of the spec's reader
    assert simulation_size_problem(samples, 1, 10) is None
    assert simulation_size_problem(samples, 1, MAX_PLANT_STEPS // samples + 1) is not None
    assert simulation_size_problem(4000, 1, 10**9).startswith("t_end / h x substeps = 4000 x 1000000000")
    assert simulation_size_problem(4000, 1, 250, every_node=True) is None            # 1e6 rows
    assert "rows" in simulation_size_problem(4000, 1, 251, every_node=True)
    assert simulation_size_problem(4000, 1, 2500) is None                            # samples only: 4000 rows


@pytest.mark.parametrize("options", [["--substeps", "1000000000"], ["--substeps", "250000"],
                                     ["--substeps", "2500", "--log", "nodes"]])
def test_huge_substeps_are_refused_before_any_work(tmp_path, capsys, monkeypatch, options):
    import fogen.cli.commands as cli

    def no_work(*_args, **_kw):
        raise AssertionError("the controller was derived before the options were checked")

    monkeypatch.setattr(cli, "_build", no_work)
    code, err = run_cli(capsys, "simulate", SPEC_PATH, "-o", tmp_path / "out", *options)
    line = one_error_line(err)
    assert code == 2 and f"--substeps {options[1]}" in line and "at most 1e+0" in line
    assert not (tmp_path / "out").exists()


def test_simulate_checks_substeps_before_emitting_or_allocating(monkeypatch):
    import fogen.codegen.emit as emit_module
    import fogen.simulation.simulate as sim

    b = fogen.build(SPEC_PATH)
    derivation, code = b.derivation, b.code

    def no_emit(*_args, **_kw):
        raise AssertionError("emitted before the size was checked")

    monkeypatch.setattr(emit_module, "emit", no_emit)     # what the pipeline's Build.code calls
    with pytest.raises(FogenError, match="plant steps"):
        sim.simulate(derivation, code, mode="sampled", substeps=10**9, progress=False)
    with pytest.raises(FogenError, match="plant steps"):
        sim.simulate(fogen.build(SPEC_PATH), mode="sampled", substeps=10**9, progress=False)


# --- 15: pool workers end with a killed sweep ---------------------------------------------

def test_sigkill_of_a_sweep_leaves_no_process_behind(tmp_path):
    psutil = pytest.importorskip("psutil")
    pytest.importorskip("pyarrow")
    over = tmp_path / "sweep.yaml"
    over.write_text(SWEEP.replace("N: 1", "N: 40").replace("t_end: 0.3", "t_end: 20"))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "fogen", "sweep", str(SPEC_PATH), "--over", str(over),
                             "-o", str(tmp_path / "out"), "--workers", "2", "-q", "--no-plots"],
                            cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    main_process = psutil.Process(proc.pid)
    children = []
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None and len(_pool_workers(main_process)) < 2:
            time.sleep(0.2)
        assert len(_pool_workers(main_process)) == 2, "the pool never started its two workers"
        children = main_process.children(recursive=True)   # the workers, the resource tracker, compilers
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        _, alive = psutil.wait_procs(children, timeout=60)
        assert not alive, [(p.pid, p.name()) for p in alive]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for child in children:                               # clean up after a failure
            try:
                child.kill()
            except psutil.Error:
                pass


def _pool_workers(process) -> list:
    import psutil

    found = []
    try:
        for child in process.children(recursive=True):
            try:
                if "spawn_main" in " ".join(child.cmdline()):
                    found.append(child)
            except psutil.Error:
                pass                                         # a compiler that just ended
    except psutil.Error:
        pass
    return found


def test_a_worker_whose_parent_is_gone_exits():
    """exit_with_parent, both ways: prctl (Linux) and the watchdog thread used elsewhere. A
    middle process starts the worker, waits until it is armed, and ends; the worker must follow."""
    worker = ("import os, sys, time; from fogen.sweep import worker_init as w; w.PARENT_POLL = 0.05; "
              "how = w.exit_with_parent(os.getppid()) if sys.argv[1] == 'prctl' else "
              "(w.threading.Thread(target=w._watch, args=(os.getppid(),), daemon=True).start() or 'watchdog'); "
              "print(how, flush=True); time.sleep(120)")
    for how in (["prctl"] if sys.platform.startswith("linux") else []) + ["watchdog"]:
        middle = (f"import subprocess, sys; p = subprocess.Popen([sys.executable, '-c', {worker!r}, {how!r}], "
                  "stdout=subprocess.PIPE, text=True); print(p.pid, p.stdout.readline().strip(), flush=True)")
        out = subprocess.run([sys.executable, "-c", middle], capture_output=True, text=True, timeout=120,
                             env=dict(os.environ, PYTHONPATH=str(ROOT)))
        pid, armed = out.stdout.split()
        assert armed == how, out
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and _alive(int(pid)):
            time.sleep(0.1)
        assert not _alive(int(pid)), f"the {how} worker outlived its parent"


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False
    except OSError:
        try:
            os.kill(pid, 0)
            return True
        except ProcessLookupError:
            return False


# --- 16: FIFOs and devices as file arguments ---------------------------------------------

@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs")
@pytest.mark.parametrize("argument", ["spec", "--over", "--space"])
def test_a_fifo_as_a_file_argument_is_refused_at_once(tmp_path, argument):
    fifo = tmp_path / "input.fifo"
    os.mkfifo(fifo)
    (tmp_path / "sweep.yaml").write_text(SWEEP)
    (tmp_path / "space.yaml").write_text(SPACE)
    spec = fifo if argument == "spec" else SPEC_PATH
    if argument == "--space":
        args = ["tune", spec, "--space", fifo, "--trials", 1]
    else:
        args = ["sweep", spec, "--over", fifo if argument == "--over" else tmp_path / "sweep.yaml"]
    res = subprocess.run([sys.executable, "-m", "fogen", *map(str, args), "-o", str(tmp_path / "out")],
                         cwd=tmp_path, capture_output=True, text=True, timeout=120,
                         env=dict(os.environ, PYTHONPATH=str(ROOT)))
    line = one_error_line(res.stderr)
    assert res.returncode == 2 and str(fifo) in line and "it is a FIFO (named pipe), not a regular file" in line
    assert not (tmp_path / "out").exists()


# --- 17: one line and exit 2 instead of a traceback ---------------------------------------

@pytest.fixture(scope="module")
def sweep_folder(tmp_path_factory):
    pytest.importorskip("pyarrow")
    from fogen.frontend.spec import load_spec
    from fogen.sweep.config import parse_sweep
    from fogen.sweep.executors import InlineExecutor
    from fogen.sweep.run import run_sweep

    out = tmp_path_factory.mktemp("sweep") / "out"
    run_sweep(SPEC_PATH, parse_sweep(SWEEP, load_spec(SPEC_PATH), "sweep.yaml"), out, InlineExecutor(),
              plots=False, progress=False)
    return out


def _sweep_file(tmp_path, text=SWEEP):
    path = tmp_path / "sweep.yaml"
    path.write_text(text)
    return path


def _damaged(sweep_folder, tmp_path, damage):
    out = tmp_path / "out"
    shutil.copytree(sweep_folder, out)
    damage(out)
    return out


def _truncate_part(out):
    (part,) = (out / "rows").glob("part-*.parquet")
    part.write_bytes(part.read_bytes()[:100])


def _foreign_part(out):
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"a": [1, 2]}), out / "rows" / "part-1.parquet")


def _sweep_json(text):
    return lambda out: (out / "sweep.json").write_text(text)


def _sweep_case(tmp_path, folder, extra=(), over=None):
    executor = [] if "--scheduler" in extra else ["--workers", 1]
    return ["sweep", SPEC_PATH, "--over", over or _sweep_file(tmp_path), "-o", folder, *executor, *extra]


def _tune_case(tmp_path, out):
    (tmp_path / "space.yaml").write_text(SPACE)
    return ["tune", SPEC_PATH, "--space", tmp_path / "space.yaml", "--trials", 1, "-o", out, "--workers", 1]


def _a_file(tmp_path):
    (tmp_path / "a_file").write_text("x")
    return tmp_path / "a_file"


def _random_study_db(tmp_path):
    (tmp_path / "t").mkdir()
    (tmp_path / "t" / "study.db").write_bytes(os.urandom(4096))
    return tmp_path / "t"


CASES = {   # name: (argv of tmp_path and the sweep folder, words of the message)
    "sweep range +-1e308": (lambda tmp, sf: _sweep_case(tmp, tmp / "out", over=_sweep_file(
        tmp, SWEEP.replace("low: 0.5, high: 1.5", "low: -1e308, high: 1e308"))), "overflows a double"),
    "sweep normal of sd 1e308": (lambda tmp, sf: _sweep_case(tmp, tmp / "out", over=_sweep_file(
        tmp, SWEEP.replace("uniform, low: 0.5, high: 1.5", "normal, mean: 0, sd: 1e308"))), "overflows a double"),
    "tune -o a file": (lambda tmp, sf: _tune_case(tmp, _a_file(tmp)), "is not a directory"),
    "tune -o under a file": (lambda tmp, sf: _tune_case(tmp, _a_file(tmp) / "sub"), "is on the path and not"),
    "tune -o a 300-character name": (lambda tmp, sf: _tune_case(tmp, tmp / ("x" * 300)), "File name too long"),
    "random bytes as study.db": (lambda tmp, sf: _tune_case(tmp, _random_study_db(tmp)), "not a fogen tune folder"),
    "--scheduler garbage": (lambda tmp, sf: _sweep_case(tmp, tmp / "out", ["--scheduler", "garbage"]),
                            "expected a scheduler address"),
    "--resume, a truncated part": (lambda tmp, sf: _sweep_case(tmp, _damaged(sf, tmp, _truncate_part),
                                                               ["--resume"]), "not a readable Parquet part"),
    "--resume, a foreign parquet": (lambda tmp, sf: _sweep_case(tmp, _damaged(sf, tmp, _foreign_part),
                                                                ["--resume"]), "not a part of a fogen sweep"),
    "sweep.json not JSON": (lambda tmp, sf: _sweep_case(tmp, _damaged(sf, tmp, _sweep_json('{"context": ')),
                                                        ["--resume"]), "not a fogen sweep manifest"),
    "sweep.json a list": (lambda tmp, sf: _sweep_case(tmp, _damaged(sf, tmp, _sweep_json("[1, 2]")),
                                                      ["--resume"]), "not a fogen sweep manifest"),
    "sweep.json context a list": (lambda tmp, sf: _sweep_case(tmp, _damaged(sf, tmp, _sweep_json(
        '{"context": [1]}')), ["--resume"]), "not a fogen sweep manifest"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_what_was_an_internal_error_is_one_line_exit_2(name, tmp_path, capsys, sweep_folder):
    pytest.importorskip("optuna")
    make, words = CASES[name]
    argv = make(tmp_path, sweep_folder)
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    code, err = run_cli(capsys, *argv)
    assert code == 2 and words in one_error_line(err), err
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before      # nothing written


def test_random_bytes_as_study_db_of_a_marked_folder(tmp_path):
    from fogen.sweep.tune_folder import check_database

    (tmp_path / "study.db").write_bytes(os.urandom(4096))
    with pytest.raises(FogenError, match="not a usable SQLite database"):
        check_database(tmp_path / "study.db", "fogen-tune-x")


def _spec_dict():
    return yaml.safe_load((EXAMPLES / "paper_second_order.yaml").read_text())


def _holding_itself():
    data = _spec_dict()
    data["design"]["me"] = data
    return data


@pytest.mark.parametrize("make,key,words", [
    (lambda: {**_spec_dict(), "alpha": complex(0.9, 0.1)}, "alpha", "type complex"),
    (lambda: {**_spec_dict(), "g": object()}, "g", "type object"),
    (_holding_itself, "design.me", "contains itself"),
], ids=["complex", "object", "itself"])
def test_load_spec_of_a_dict_with_a_foreign_value_names_the_key(make, key, words):
    with pytest.raises(SpecError) as info:
        fogen.load_spec(make())
    message = str(info.value)
    assert message.startswith(f"<dict>: {key}: ") and words in message and "\n" not in message


# --- 18: no dashboard ---------------------------------------------------------------------

def test_dask_local_serves_no_dashboard():
    psutil = pytest.importorskip("psutil")
    pytest.importorskip("distributed")
    import urllib.error
    import urllib.request

    from fogen.sweep.executors import DaskExecutor

    ex = DaskExecutor.local(1)
    try:
        me = psutil.Process()
        listening = {(c.laddr.ip, c.laddr.port) for p in [me, *me.children(recursive=True)]
                     for c in p.net_connections("inet") if c.status == psutil.CONN_LISTEN}
        assert listening and all(ip == "127.0.0.1" for ip, _ in listening), listening
        assert 8787 not in {port for _, port in listening}
        http = ex.cluster.scheduler.http_server
        (port,) = {s.getsockname()[1] for s in http._sockets.values()}
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=10) as reply:
            assert reply.status == 200                           # the health check only
        for page in ("/status", "/info/main/workers.html", "/json/counts.json", "/metrics"):
            with pytest.raises(urllib.error.HTTPError) as info:
                urllib.request.urlopen(f"http://127.0.0.1:{port}{page}", timeout=10)
            assert info.value.code == 404, page
    finally:
        ex.close()

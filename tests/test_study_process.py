"""The end of a study's processes (rzda_compare.study.process)."""

import sys

import pytest


def test_quick_exit_freezes_the_collector_once_per_process_at_exit():
    """A worker's (and the command's) exit skips the collector's last sweep; registered once however often asked."""
    import subprocess
    import sys

    code = ("import atexit, gc\n"
            "from rzda_compare.study.process import quick_exit\n"
            "n = atexit._ncallbacks()\n"
            "quick_exit(); quick_exit()\n"
            "print(atexit._ncallbacks() - n, gc.get_freeze_count() == 0)\n"
            "atexit._run_exitfuncs()\n"
            "print(gc.get_freeze_count() > 0)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["1", "True", "True"]


def test_kill_9_of_a_study_leaves_no_process_of_it_alive_after_5_s(tmp_path):
    """``kill -9`` runs no handler in the killed process: the joblib workers and loky's resource tracker must
    see it gone on their own (each worker watches the study's process, :func:`end_with`)."""
    import subprocess
    import sys
    import time
    from pathlib import Path

    import psutil
    import pytest

    if not sys.platform.startswith("linux"):
        pytest.skip("the process tree is read the Linux way")
    smoke = (Path(__file__).resolve().parent.parent / "studies" / "smoke.toml").read_text()
    spec = tmp_path / "long.toml"  # small blocks, many of them: workers busy for a while
    spec.write_text(smoke.replace("block_runs = 10", "block_runs = 2").replace("n_runs = 4", "n_runs = 40"))
    proc = subprocess.Popen([sys.executable, "-m", "rzda_compare", "run", str(spec), "--out", str(tmp_path / "o"),
                             "--jobs", "2", "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    main = psutil.Process(proc.pid)
    deadline = time.monotonic() + 120
    workers = []
    while time.monotonic() < deadline and proc.poll() is None:
        workers = [p for p in main.children(recursive=True) if "loky" in " ".join(p.cmdline())]
        if len(workers) >= 2:
            break
        time.sleep(0.2)
    assert proc.poll() is None and len(workers) >= 2, "the study ended before its workers could be seen"
    family = main.children(recursive=True)
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 5

    def running(p):  # a zombie has ended; whoever adopted it reaps it when it will
        try:
            return p.status() != psutil.STATUS_ZOMBIE
        except psutil.NoSuchProcess:
            return False

    alive = family
    while alive and time.monotonic() < deadline:
        time.sleep(0.1)
        alive = [p for p in alive if running(p)]
    names = []
    for p in alive:  # not to leave them behind whatever the test says
        try:
            names.append(f"{p.pid} {p.name()} {' '.join(p.cmdline())[-90:]} {p.status()} ppid={p.ppid()}")
            p.kill()
        except psutil.Error:
            pass
    assert not alive, f"alive 5 s after kill -9: {names}"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a process's start time is read from Linux's /proc")
def test_a_worker_ends_when_the_main_pid_is_taken_by_another_process():
    """A worker whose main process is not its parent (a local Dask worker) watches the pid and its start time:
    the pid alive but taken by another process (its start time changed) ends the worker too."""
    import os
    import subprocess
    import sys
    import time

    from rzda_compare.study.process import _start_time

    me = os.getpid()
    assert _start_time(me) is not None and _start_time(me) == _start_time(me)
    assert _start_time(2**22 + 12345) is None  # no such process
    code = ("import time\n"
            "from rzda_compare.study import process\n"
            "real, calls = process._start_time, []\n"
            "def reused(pid):\n"
            "    calls.append(pid)\n"
            "    return real(pid) + (len(calls) > 3)\n"  # the pid is taken by a newer process after 1.5 s
            f"process._start_time = reused\nprocess.end_with({me})\n"
            "time.sleep(30)\n")
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", code], timeout=20)
    assert proc.returncode == 70 and time.monotonic() - t0 < 10

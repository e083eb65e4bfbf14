"""A joblib worker ends with its parent (rzda_compare._worker)."""

import subprocess
import sys
import time

import pytest


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_a_loky_worker_importing_the_package_dies_with_its_parent():
    """A process named like a loky worker imports the package (what unpickling its first task does), then its
    parent ends: the kernel ends it at once, whatever it is doing (here a busy loop holding the interpreter)."""
    import psutil

    grandchild = ("import multiprocessing as mp, sys\n"
                  "mp.current_process().name = 'LokyProcess-7'\n"
                  "import rzda_compare\n"
                  "print('ready', flush=True)\n"
                  "while True: pass\n")
    parent = ("import subprocess, sys\n"
              f"p = subprocess.Popen([sys.executable, '-c', {grandchild!r}], stdout=subprocess.PIPE,\n"
              "                     stderr=subprocess.DEVNULL, text=True)\n"
              "assert p.stdout.readline().strip() == 'ready'\n"
              "print(p.pid, flush=True)\n")  # then the parent exits, without waiting for it
    out = subprocess.run([sys.executable, "-c", parent], capture_output=True, text=True, timeout=120, check=True)
    pid = int(out.stdout.split()[0])
    deadline = time.monotonic() + 3
    while time.monotonic() < deadline and psutil.pid_exists(pid):
        try:
            if psutil.Process(pid).status() == psutil.STATUS_ZOMBIE:
                break
        except psutil.NoSuchProcess:
            break
        time.sleep(0.05)
    alive = psutil.pid_exists(pid) and psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    if alive:
        psutil.Process(pid).kill()
    assert not alive, "the worker outlived its parent"

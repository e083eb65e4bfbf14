"""The end of a study's processes (rzda_compare.study.process)."""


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

"""The same spec and seeds give the same tables, value for value, on every back end."""

import io
from pathlib import Path

import pandas as pd
import pytest

from rzda_compare.study import expand_cases, plan_tasks, run_study
from rzda_compare.study.backends import Progress

SMOKE = Path(__file__).resolve().parent.parent / "studies" / "smoke.toml"


def _tables(out):
    return {n: pd.read_csv(out / f"{n}.csv") for n in ("results", "summary")}


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    run_study(SMOKE, out, jobs=1, progress="none")
    return _tables(out)


def _same(a, b):
    for name in a:
        pd.testing.assert_frame_equal(a[name], b[name], check_exact=True)


@pytest.mark.slow
def test_joblib_workers_give_the_serial_tables(serial, tmp_path):
    run_study(SMOKE, tmp_path / "j2", jobs=2, progress="none")
    _same(serial, _tables(tmp_path / "j2"))


def test_a_dask_local_cluster_gives_the_serial_tables(serial, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        run_study(SMOKE, tmp_path / "dask", dask_workers=cluster, progress="none")
    _same(serial, _tables(tmp_path / "dask"))


@pytest.fixture(scope="module")
def every_detector():
    """The smoke study with every registered detector (each with its defaults), one noise level."""
    from rzda_compare.registry import available_detectors
    from rzda_compare.spec import read_spec_file

    spec = read_spec_file(SMOKE)
    spec["name"] = "every_detector"
    spec["noise"]["noise_std"] = 0.1
    spec["detectors"] = [{"kind": name} for name in available_detectors()]
    spec["sim"].update(n_runs=4, block_runs=2)
    return spec


@pytest.mark.slow
def test_every_registered_detector_gives_the_same_bytes_serially_on_joblib_workers_and_on_dask(every_detector,
                                                                                              tmp_path):
    """BLAS runs on one thread in every process (run_task), so a least-squares fit (data_driven) or a product
    rounds alike in the main process and in the workers."""
    distributed = pytest.importorskip("distributed")
    run_study(every_detector, tmp_path / "serial", jobs=1, progress="none")
    run_study(every_detector, tmp_path / "j2", jobs=2, progress="none")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        run_study(every_detector, tmp_path / "dask", dask_workers=cluster, progress="none")
    serial = {n: (tmp_path / "serial" / f"{n}.csv").read_bytes() for n in ("results", "summary")}
    assert len(pd.read_csv(tmp_path / "serial" / "summary.csv")["detector"].unique()) == len(
        every_detector["detectors"])
    for other in ("j2", "dask"):
        for name, data in serial.items():
            assert (tmp_path / other / f"{name}.csv").read_bytes() == data, (other, name)


def test_a_block_runs_with_blas_on_one_thread_and_the_callers_threads_come_back(monkeypatch, tmp_path):
    """The cause of tables differing between ``--jobs 1`` and workers: a multi-threaded BLAS rounds by thread
    count. Every block runs on one BLAS thread, wherever it runs, and the caller's setting is restored."""
    threadpoolctl = pytest.importorskip("threadpoolctl")
    from rzda_compare.study import tasks

    seen = []
    original = tasks._run_task

    def spy(task):
        seen.append({d["internal_api"]: d["num_threads"] for d in threadpoolctl.threadpool_info()})
        return original(task)

    monkeypatch.setattr(tasks, "_run_task", spy)
    with threadpoolctl.threadpool_limits(limits=2):
        before = [d["num_threads"] for d in threadpoolctl.threadpool_info()]
        run_study(SMOKE, tmp_path / "s", jobs=1, progress="none")
        assert [d["num_threads"] for d in threadpoolctl.threadpool_info()] == before
    assert seen and all(set(s.values()) == {1} for s in seen)


def test_plain_progress_lines_name_the_study_cases_failures_and_eta():
    _, cases = expand_cases(SMOKE)
    tasks = plan_tasks(cases)
    buf = io.StringIO()
    p = Progress(total=len(tasks), mode="lines", name="smoke", stream=buf, n_cases=2, jobs=2, every=0.0)
    p.task_done(tasks[0])
    p.case_done(cases[0], failed=False)
    p.case_done(cases[1], failed=True)
    lines = buf.getvalue().splitlines()
    assert lines[0] == f"smoke: 2 case(s), {len(tasks)} task(s); 2 worker(s)"
    assert lines[1].startswith(f"smoke: [task 1/{len(tasks)}] case 0 evaluation block 0 done; elapsed ")
    assert lines[2].startswith("smoke: [1/2] case 0 (noise.noise_std=0.05) done; failures 0; elapsed ")
    assert lines[3].startswith("smoke: [2/2] case 1 (noise.noise_std=0.1) FAILED; failures 1; elapsed ")
    assert "eta" in lines[2]


def test_progress_lines_on_resume_say_what_is_done():
    buf = io.StringIO()
    Progress(total=6, done=4, mode="lines", name="smoke", stream=buf, n_cases=2)
    assert buf.getvalue() == "smoke: 2 case(s), 6 task(s), 4 already done; 1 worker(s)\n"


def test_auto_progress_is_plain_lines_when_not_a_terminal():
    assert Progress(total=1, mode="auto", stream=io.StringIO()).mode == "lines"
    with pytest.raises(ValueError, match="progress must be"):
        Progress(total=1, mode="fancy")



def test_a_dask_scheduler_without_workers_says_so_instead_of_waiting(tmp_path, monkeypatch):
    from distributed import LocalCluster

    from rzda_compare.study import StudyError, backends

    monkeypatch.setattr(backends, "WORKERS_GRACE", 1.0)
    with LocalCluster(n_workers=0, processes=False, dashboard_address=None) as cluster:
        with pytest.raises(StudyError, match=r"no Dask worker joined it within 1 s; start one \(dask worker "):
            run_study(Path(__file__).resolve().parent.parent / "studies" / "smoke.toml", tmp_path / "o",
                      scheduler=cluster.scheduler_address,
                      progress="none")


def test_a_scheduler_that_loses_every_worker_cancels_the_run_and_says_so(monkeypatch):
    """While a study runs: no worker for WORKERS_GRACE seconds cancels its futures (the run then ends, exit 3)."""
    import threading

    from rzda_compare.study import backends

    class Client:
        cancelled = None

        def __init__(self):
            self.workers = {"w1": {}}

        def scheduler_info(self):
            return {"workers": self.workers}

        def cancel(self, futures):
            Client.cancelled = futures

    monkeypatch.setattr(backends, "WORKERS_GRACE", 0.2)
    client, stop, gone = Client(), threading.Event(), []
    watch = threading.Thread(target=backends._watch_workers, args=(client, ["f1"], stop, gone, 0.05))
    watch.start()
    client.workers = {}
    watch.join(timeout=10)
    assert not watch.is_alive() and Client.cancelled == ["f1"]
    assert gone == ["every Dask worker left and none came back within 0.2 s"]
    from rzda_compare.cli.failures import outside_failure

    status, line = outside_failure(backends.WorkersGone(gone[0]))
    assert status == 3 and "every Dask worker left" in line

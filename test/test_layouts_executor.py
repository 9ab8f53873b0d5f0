"""Chunked sweeps give identical numbers through every executor (serial, processes, Dask)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hems_vibration.errors import InputError
from hems_vibration.layouts import evaluate as ev
from hems_vibration.layouts.cabin import load_cabin
from hems_vibration.layouts.enumerate import enumerate_layouts
from hems_vibration.layouts.executor import Progress, SerialExecutor, SweepTask, open_executor, sweep
from hems_vibration.layouts.synthetic import generated_cabin, modal_floor

ROOT = Path(__file__).resolve().parents[1]
SUBJECTS = ROOT / "config" / "subjects"


def _builder(cabin, spec, points):
    # small hand-built elements (the evaluation is what is under test, not the subject library)
    from test_layouts_evaluate import toy_builder

    return toy_builder(cabin, spec, points)


@pytest.fixture(scope="module")
def sweep_case(tmp_path_factory):
    models = {"pilot": SUBJECTS / "seated.yaml", "crew": SUBJECTS / "seated.yaml",
              "patient": SUBJECTS / "patient.yaml", "equipment": SUBJECTS / "equipment.yaml"}
    path = generated_cabin(tmp_path_factory.mktemp("cabin") / "gen.yaml", {k: str(v) for k, v in models.items()},
                           n_rows=5, sides=("A", "B", "C", "D"), crew_pairs=2)
    cabin = load_cabin(path)
    layouts = enumerate_layouts(cabin)
    G = modal_floor({p.label: p.position for p in cabin.points}, seed=5)
    dofs = [cabin.dof(p) for p in cabin.labels]
    tasks = []
    for cid, f in (("hover", 25.0), ("cruise", 24.6)):  # two flight conditions (rotor speed)
        exc = ev.Excitation(cid, np.array([f]), ("hub.fx", "hub.fy", "hub.fz"),
                            np.array([[2.3e3, 0.9e3, 1.05e4]])).with_sampled_phases(3, seed=1)
        tables = ev.subject_tables(layouts, exc.freqs_hz, _builder)
        tasks.append(SweepTask(ev.plant_compliance(ev.Plant("nominal", G), dofs, exc), tables))
    return layouts, tasks


def test_serial_process_and_dask_sweeps_are_identical(sweep_case):
    from distributed import LocalCluster

    layouts, tasks = sweep_case
    assert len(layouts) > 300
    chunk = 97  # several chunks per task, the last one short
    ticks = []
    serial = sweep(tasks, layouts.choice, SerialExecutor(), chunk_size=chunk, progress=ticks.append)
    n_chunks = len(tasks) * -(-len(layouts) // chunk)
    assert len(ticks) == n_chunks
    assert serial.shape == (2, 4, len(layouts), tasks[0].tables and sum(len(t.columns) for t in tasks[0].tables))
    # a chunk equals the layouts evaluated on their own
    one = ev.evaluate_choice(tasks[1].compliance, tasks[1].tables, layouts.choice[5:6])
    np.testing.assert_allclose(serial[1][:, 5:6], one, rtol=1e-12)
    with open_executor("process", workers=2) as ex:
        procs = sweep(tasks, layouts.choice, ex, chunk_size=chunk)
    assert np.array_equal(serial, procs)
    with open_executor("dask", workers=2) as ex:  # in-process cluster on 127.0.0.1
        dask_local = sweep(tasks, layouts.choice, ex, chunk_size=chunk)
    assert np.array_equal(serial, dask_local)
    # --scheduler ADDRESS path: connect to a running scheduler by its address
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, protocol="tcp://", host="127.0.0.1",
                      scheduler_port=0, dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        with open_executor(scheduler=cluster.scheduler_address) as ex:
            dask_remote = sweep(tasks, layouts.choice, ex, chunk_size=chunk)
    assert np.array_equal(serial, dask_remote)


def test_executor_errors_are_input_errors():
    with pytest.raises(InputError, match="executor 'threads'"):
        with open_executor("threads"):
            pass
    with pytest.raises(InputError, match="cannot connect"):
        with open_executor(scheduler="tcp://127.0.0.1:9", connect_timeout_s=1.0):
            pass


def test_progress_line_only_after_the_delay():
    import io

    class Tty(io.StringIO):
        def isatty(self):
            return False

    quiet = Tty()
    p = Progress(3, delay_s=60.0, stream=quiet)
    for _ in range(3):
        p.update()
    assert quiet.getvalue() == ""
    loud = Tty()
    p = Progress(2, delay_s=0.0, stream=loud)
    p.update()
    p.update()
    assert "100.0% (2/2)" in loud.getvalue()


def test_rank_cli_with_a_dask_scheduler_gives_the_serial_numbers(tmp_path):
    import json

    from distributed import LocalCluster

    from hems_vibration.cli import main

    demo = str(ROOT / "config" / "cabin" / "demo_cabin.yaml")
    common = ["rank", "--config", demo, "--phase-samples", "8", "--chunk-size", "3", "--quiet", "--costs", "equal"]
    assert main([*common, "--executor", "serial", "--json", str(tmp_path / "serial.json")]) == 0
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, protocol="tcp://", host="127.0.0.1",
                      scheduler_port=0, dashboard_address=None) as cluster:
        assert main([*common, "--scheduler", cluster.scheduler_address, "--json", str(tmp_path / "dask.json")]) == 0
    a = json.loads((tmp_path / "serial.json").read_text())["rankings"]
    b = json.loads((tmp_path / "dask.json").read_text())["rankings"]
    assert a == b

"""The on-disk cache of the demo helicopter: same model, same numbers; keyed by content; robust.

``graph_core.models.cached_demo_helicopter`` pickles the built demo helicopter
under ``$HEMS_VIBRATION_CACHE_DIR`` keyed by a hash of its YAML, the building
code and the library versions. Reference: the model built with the cache off.
"""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hems_vibration import disk_cache
from hems_vibration import pipeline as pl
from hems_vibration.graph_core import models as gm
from hems_vibration.vehicle import demo_helicopter as dh


@pytest.fixture
def cache(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv(disk_cache.CACHE_ENV, str(d))
    gm._cached_heli.cache_clear()
    yield d
    gm._cached_heli.cache_clear()


def fresh_build():
    data, src = dh.read_config()
    return dh.build_demo_helicopter(data, src)


def assert_same_heli(a, b) -> None:
    for m in "ABCD":
        np.testing.assert_array_equal(getattr(a.rom, m), getattr(b.rom, m))
    assert a.rom.inputs == b.rom.inputs and a.rom.outputs == b.rom.outputs
    assert a.points == b.points and a.struts == b.struts and a.modes == b.modes
    assert (a.tow_kg, a.nb_rev_hz, a.cg_m) == (b.tow_kg, b.nb_rev_hz, b.cg_m)


def test_cached_model_equals_a_fresh_build_and_is_read_from_disk(cache, monkeypatch) -> None:
    ref = fresh_build()
    built = gm.cached_demo_helicopter()
    files = list(cache.glob("demo_helicopter-*.pickle"))
    assert len(files) == 1
    assert_same_heli(built, ref)
    # a new process (empty in-memory caches) must read the file, not rebuild
    gm._cached_heli.cache_clear()
    monkeypatch.setattr(dh, "load_demo_helicopter", lambda *a, **k: pytest.fail("rebuilt despite the cache"))
    loaded = gm.cached_demo_helicopter()
    assert loaded is not built
    assert_same_heli(loaded, ref)


def test_key_follows_the_yaml_content_and_place(cache, tmp_path) -> None:
    src = dh.default_config_path()
    copy = tmp_path / "heli.yaml"
    shutil.copy(src, copy)
    k0 = gm.demo_helicopter_key(copy)
    assert gm.demo_helicopter_key(copy) == k0
    # the same bytes elsewhere: another key, as the model records the path it was built from
    assert gm.demo_helicopter_key(src) != k0
    copy.write_text(copy.read_text() + "\n# edited\n")
    assert gm.demo_helicopter_key(copy) != k0


def test_a_model_cached_from_one_checkout_is_not_served_to_another(cache, tmp_path) -> None:
    src = dh.default_config_path()
    copy = tmp_path / "heli.yaml"
    shutil.copy(src, copy)
    assert gm.cached_demo_helicopter(src).config_path == str(src.resolve())
    gm._cached_heli.cache_clear()
    assert gm.cached_demo_helicopter(copy).config_path == str(copy.resolve())


def test_unreadable_entry_is_rebuilt(cache) -> None:
    gm.cached_demo_helicopter()
    (f,) = cache.glob("demo_helicopter-*.pickle")
    f.write_bytes(b"not a pickle")
    gm._cached_heli.cache_clear()
    assert_same_heli(gm.cached_demo_helicopter(), fresh_build())
    assert f.read_bytes()[:1] == b"\x80"  # rewritten as a pickle


def test_replay_numbers_equal_with_and_without_cache(cache, monkeypatch) -> None:
    cfg = replace(pl.GraphConfig(), source="model", duration_s=2.0)
    monkeypatch.setattr(gm, "_MODELS_CACHE", {})

    def run():  # as a new process would: every in-memory cache of the models empty
        gm._MODELS_CACHE.clear()
        gm._cached_heli.cache_clear()
        dh._cached.cache_clear()
        res = pl.replay(None, cfg, progress=False)
        return [r.as_dict() for r in res.ratings], res.final_vi.vi, list(res.final_vi.aw)

    monkeypatch.setenv(disk_cache.CACHE_ENV, "off")
    off = run()
    monkeypatch.setenv(disk_cache.CACHE_ENV, str(cache))
    gm.cached_demo_helicopter()  # builds and writes the entry
    assert list(cache.glob("*.pickle"))
    monkeypatch.setattr(dh, "load_demo_helicopter", lambda *a, **k: pytest.fail("rebuilt despite the cache"))
    assert run() == off  # from the file


# --- the graph's block simulators (graph_core.vehicle_stream.streaming), kept on disk -----------

def _demo_subject_filter_run(seed: int):
    """Every subject of the demo's initial layout through SubjectFilter: outputs of 3 blocks."""
    from hems_vibration.graph_core.config import config_from_params_file, default_params_file
    from hems_vibration.signal_block import Block

    cfg = config_from_params_file(default_params_file())
    models = gm.load_models(cfg.models, vehicle=False)
    rng = np.random.default_rng(seed)
    out = {}
    for p in cfg.initial_layout(models).placements:
        f = pl.SubjectFilter(models.element(p))
        ys = []
        for k, n in enumerate((50, 1, 333)):
            first = sum((50, 1, 333)[:k])
            b = Block(data=rng.standard_normal((n, len(f.inputs))), channels=f.inputs,
                      units=("m/s^2",) * len(f.inputs), sample_rate_hz=1000.0, first_sample_index=first,
                      sequence=k, stream_start_ns=0)
            ys.append(f.step(b)[0].data)
        out[p.subject_id] = np.concatenate(ys)
    return out


def test_a_cached_block_simulator_gives_the_same_numbers_as_a_fresh_one(cache, monkeypatch):
    from hems_vibration.graph_core.vehicle_stream import streaming
    from hems_vibration.simulate import StreamingSimulator

    monkeypatch.setenv(disk_cache.CACHE_ENV, "off")
    ref = _demo_subject_filter_run(1)
    monkeypatch.setenv(disk_cache.CACHE_ENV, str(cache))
    first = _demo_subject_filter_run(1)          # builds and writes the entries
    # one entry per distinct model: the two pilots (and the two crew) share theirs
    assert 0 < len(list(cache.glob("streaming-*.pickle"))) < len(ref)
    again = _demo_subject_filter_run(1)          # reads them
    for sid in ref:
        np.testing.assert_array_equal(first[sid], ref[sid])
        np.testing.assert_array_equal(again[sid], ref[sid])
    # a cached simulator is given the caller's model and state, as a fresh one is
    G = pl.load_models("demo", vehicle=False)
    e = next(iter(G.element(p) for p in pl.GraphConfig().initial_layout(G).placements))
    ss = e.rating.select(outputs=[e.rating.outputs[0]])
    x0 = np.linspace(-1.0, 1.0, ss.n_states)
    u = np.random.default_rng(2).standard_normal((200, ss.n_inputs))
    for _ in range(2):
        sim = streaming(ss, 1000.0, x0, cached=True)
        assert sim.model is ss
        np.testing.assert_array_equal(sim.step(u), StreamingSimulator(ss, 1000.0, x0=x0, hold="foh").step(u))
    # only on request: the vehicle's coupled models (MB each, one per layout and flight condition) never
    before = set(cache.glob("*"))
    streaming(ss, 500.0, None)
    assert set(cache.glob("*")) == before


def _cold_then_warm(cache, tmp_path, run: str, module: str) -> tuple[list[bool], Any, Any]:
    """``run(3)`` of this file in two fresh processes sharing the disk cache ``cache``: whether
    each imported ``module``, and the two runs' outputs (npz)."""
    import os
    import subprocess
    import sys

    probe = tmp_path / "probe.py"
    probe.write_text(
        "import sys\nimport numpy as np\n"
        "sys.path.insert(0, %r)\n" % str(Path(__file__).parent)
        + "import test_model_cache as t\n"
        f"out = t.{run}(3)\n"
        "np.savez(sys.argv[1], **out)\n"
        f"print({module!r} in sys.modules)\n")
    env = dict(os.environ, **{disk_cache.CACHE_ENV: str(cache)})
    runs = [subprocess.run([sys.executable, str(probe), str(tmp_path / f"run{i}.npz")], capture_output=True,
                           text=True, timeout=300, env=env) for i in range(2)]
    for r in runs:
        assert r.returncode == 0, r.stdout + r.stderr
    return ([r.stdout.strip() == "True" for r in runs], np.load(tmp_path / "run0.npz"),
            np.load(tmp_path / "run1.npz"))


def test_a_warm_subject_never_loads_scipy_linalg(cache, tmp_path):
    loaded, cold, warm = _cold_then_warm(cache, tmp_path, "_demo_subject_filter_run", "scipy.linalg")
    assert loaded[0]      # cold: the modal forms and holds were computed
    for sid in cold.files:
        np.testing.assert_array_equal(warm[sid], cold[sid])
    # warm: every subject's simulator came from the disk, and the stretcher beam's modal damping
    # (a generalised eigenproblem) too, so a layout with a patient does not load it either
    from hems_vibration.graph_core.config import config_from_params_file, default_params_file

    roles = {p.role for p in config_from_params_file(default_params_file()).initial_layout(
        pl.load_models("demo", vehicle=False)).placements}
    assert "patient" in roles
    assert not loaded[1]


def _demo_rating_run(seed: int):
    """Every subject of the demo's initial layout rated (RaterBank, ISO 2631 weightings started in
    the steady state) over 3 blocks, and a plot decimator: the numbers a rater node starts with."""
    from hems_vibration.graph_core.config import config_from_params_file, default_params_file
    from hems_vibration.plot_series import Decimator
    from hems_vibration.signal_block import Block

    cfg = config_from_params_file(default_params_file())
    models = gm.load_models(cfg.models, vehicle=False)
    layout = cfg.initial_layout(models)
    bank = pl.RaterBank(models, layout, cfg.cost, cfg.cost_id, cfg.daily_exposure_h * 3600.0)
    rng = np.random.default_rng(seed)
    for p in layout.placements:
        f = pl.SubjectFilter(models.element(p))
        for k, n in enumerate((50, 1, 333)):
            b = Block(data=9.81 + rng.standard_normal((n, len(f.inputs))), channels=f.inputs,
                      units=("m/s^2",) * len(f.inputs), sample_rate_hz=1000.0,
                      first_sample_index=sum((50, 1, 333)[:k]), sequence=k, stream_start_ns=0)
            bank.advance(p.subject_id, f.step(b)[0])
    out = {r.subject_id: np.array([r.metrics.aw, r.metrics.vdv, r.metrics.mtvv, r.metrics.running_rms])
           for r in bank.final_ratings()}
    out["decimated"] = Decimator(10, 3).feed(0, 9.81 + rng.standard_normal((400, 3)))[1]
    return out


def test_a_warm_rater_never_loads_scipy_signal(cache, tmp_path):
    # importing scipy.signal takes more than a second: with the filter designs and their
    # steady states on disk, a rater's (or a decimator's) first block does without it
    loaded, cold, warm = _cold_then_warm(cache, tmp_path, "_demo_rating_run", "scipy.signal")
    assert loaded == [True, False]   # cold: the designs were computed
    assert len(cold.files) > 2 and np.all(np.isfinite(cold["decimated"]))
    for k in cold.files:
        np.testing.assert_array_equal(warm[k], cold[k])


def test_the_compiled_cascade_alone_is_the_one_scipy_signal_uses():
    # loaded without scipy.signal's package import and registered under its name: the
    # package, imported later, finds that very module (no second initialisation)
    import subprocess
    import sys

    code = ("import sys\nfrom hems_vibration import weighting as w\nf = w._sosfilt_in_place()\n"
            "assert f is not None and 'scipy.signal' not in sys.modules\n"
            "from scipy.signal._sosfilt import _sosfilt\nimport scipy.signal\n"
            "assert _sosfilt is f\nprint('same')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "same", r.stdout + r.stderr

"""The on-disk cache of the demo helicopter: same model, same numbers; keyed by content; robust.

``graph_core.models.cached_demo_helicopter`` pickles the built demo helicopter
under ``$HEMS_VIBRATION_CACHE_DIR`` keyed by a hash of its YAML, the building
code and the library versions. Reference: the model built with the cache off.
"""

from __future__ import annotations

import shutil
from dataclasses import replace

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

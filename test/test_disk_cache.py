"""The on-disk cache of the optimised digital weightings: same filters, bit for bit; keyed by content.

Reference: the design computed with the cache off (``HEMS_VIBRATION_CACHE_DIR=off``).
"""

from __future__ import annotations

import numpy as np
import pytest

from hems_vibration import disk_cache
from hems_vibration import weighting as wt


def clear() -> None:
    wt._design_kept.cache_clear()
    wt._design.cache_clear()


@pytest.fixture
def cache(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv(disk_cache.CACHE_ENV, str(d))
    clear()
    yield d
    clear()


def fresh(name: str, fs: float, monkeypatch) -> tuple[np.ndarray, float]:
    monkeypatch.setenv(disk_cache.CACHE_ENV, "off")
    clear()
    out = wt.digital_sos(name, fs), wt.digital_error(name, fs)
    clear()
    return out


@pytest.mark.parametrize("name,fs", [("Wk", 2000.0), ("Wd", 1000.0), ("Wf", 512.0)])
def test_written_and_read_entries_equal_a_fresh_design_bit_for_bit(cache, monkeypatch, name: str, fs: float) -> None:
    ref_sos, ref_err = fresh(name, fs, monkeypatch)
    monkeypatch.setenv(disk_cache.CACHE_ENV, str(cache))
    written = wt.digital_sos(name, fs)
    entries = sorted(cache.glob(f"weighting_{name}-*.pickle"))
    assert len(entries) == 1
    clear()
    read = wt.digital_sos(name, fs)  # from the file now: the optimiser is not run
    assert np.array_equal(written, ref_sos) and np.array_equal(read, ref_sos)
    assert wt.digital_error(name, fs) == ref_err
    # the result depends on the rate: another rate is another entry, not the same filter
    wt.digital_sos(name, 1.5 * fs)
    assert len(sorted(cache.glob(f"weighting_{name}-*.pickle"))) == 2


def test_a_damaged_entry_is_rebuilt_not_used(cache, monkeypatch) -> None:
    ref_sos, _ = fresh("Wk", 2000.0, monkeypatch)
    monkeypatch.setenv(disk_cache.CACHE_ENV, str(cache))
    wt.digital_sos("Wk", 2000.0)
    (entry,) = cache.glob("weighting_Wk-*.pickle")
    entry.write_bytes(b"not a pickle")
    clear()
    assert np.array_equal(wt.digital_sos("Wk", 2000.0), ref_sos)
    clear()
    assert np.array_equal(wt.digital_sos("Wk", 2000.0), ref_sos)  # rewritten: read back intact


def test_the_min_rate_search_leaves_no_entries(cache) -> None:
    assert wt.min_sample_rate("Wk") > 0
    assert not cache.exists() or not list(cache.glob("*.pickle"))


def test_the_key_is_the_content() -> None:
    a = disk_cache.content_key(("hems_vibration.weighting",), b"Wk", b"2000")
    assert a == disk_cache.content_key(("hems_vibration.weighting",), b"Wk", b"2000")
    assert a != disk_cache.content_key(("hems_vibration.weighting",), b"Wk", b"2001")
    # parts are length-prefixed: moving a byte from one part to the next is another key
    assert disk_cache.content_key((), b"ab", b"c") != disk_cache.content_key((), b"a", b"bc")

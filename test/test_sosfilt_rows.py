"""weighting.sosfilt_rows (the rater's in-place filter) against scipy.signal.sosfilt, bit for bit.

Both paths: scipy's compiled cascade called directly, and the public-function
fallback used when a scipy release moves it. Blocks of any length chained
through the carried state give the whole record's output.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from hems_vibration import weighting as wt


@pytest.mark.parametrize("direct", [True, False])
def test_rows_in_place_equal_sosfilt_across_blocks(direct: bool, monkeypatch) -> None:
    if not direct:
        monkeypatch.setattr(wt, "_sosfilt_in_place", lambda: None)
    elif wt._sosfilt_in_place() is None:
        pytest.skip("this scipy has no scipy.signal._sosfilt._sosfilt")
    sos = wt.digital_sos("Wk", 1000.0)
    x = np.random.default_rng(3).standard_normal((5, 3001)) + 9.81
    zi0 = wt.steady_state_zi(sos, x[:, 0])  # (sections, 2, rows)
    ref, zref = signal.sosfilt(sos, x, axis=-1, zi=zi0.transpose(0, 2, 1))
    zi = np.ascontiguousarray(zi0.transpose(2, 0, 1))  # (rows, sections, 2)
    out = []
    for a, b in ((0, 1), (1, 50), (50, 1777), (1777, 3001)):
        blk = np.array(x[:, a:b], order="C")
        wt.sosfilt_rows(sos, blk, zi)
        out.append(blk)
    np.testing.assert_array_equal(np.concatenate(out, axis=1), ref)
    np.testing.assert_array_equal(zi, zref.transpose(1, 0, 2))

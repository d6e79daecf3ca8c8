import numpy as np
import pytest

from evl_bench.perception.propagation import propagate, propagate_step, unknown_fraction
from evl_bench.taxonomy import UNKNOWN

H, W = 6, 8


def _labels() -> np.ndarray:
    return (np.arange(H * W).reshape(H, W) % 40).astype(np.uint8)


def _const(du: float, dv: float) -> np.ndarray:
    return np.broadcast_to(np.array([du, dv], np.float32), (H, W, 2)).copy()


def test_propagate_known_translation():
    a = _labels()
    b = propagate(a, _const(2, 1), np.ones((H, W), bool))  # B's pixel p shows A's p + (2, 1)
    np.testing.assert_array_equal(b[: H - 1, : W - 2], a[1:, 2:])
    assert (b[H - 1, :] == UNKNOWN).all() and (b[:, W - 2 :] == UNKNOWN).all()


def test_propagate_nearest_and_invalid():
    a = _labels()
    valid = np.ones((H, W), bool)
    valid[0, 0] = False
    b = propagate(a, _const(0.6, -0.4), valid)  # rounds to (+1, 0)
    assert b[0, 0] == UNKNOWN
    np.testing.assert_array_equal(b[:, : W - 1][valid[:, : W - 1]], a[:, 1:][valid[:, : W - 1]])
    nan_flow = _const(0, 0)
    nan_flow[2, 3] = np.nan
    assert propagate(a, nan_flow, np.ones((H, W), bool))[2, 3] == UNKNOWN


def test_propagate_step_and_unknown_accumulates():
    a = _labels()
    a[0, 0] = UNKNOWN
    fab, fba = _const(-1, 0), _const(1, 0)  # A's content moves one pixel left in B
    b = propagate_step(a, fab, fba)
    np.testing.assert_array_equal(b[:, : W - 1], a[:, 1:])
    assert unknown_fraction(b) == pytest.approx(H / (H * W))  # last column
    c = propagate_step(b, fab, fba)
    assert unknown_fraction(c) == pytest.approx(2 * H / (H * W))
    assert c[0, W - 3] == a[0, W - 1] and (c[:, W - 2 :] == UNKNOWN).all()
    d = propagate_step(a, fab, _const(3, 0))  # inconsistent by 2 px: nothing passes the check
    assert unknown_fraction(d) == 1.0


def test_unknown_source_stays_unknown_and_errors():
    a = np.full((H, W), UNKNOWN, np.uint8)
    assert unknown_fraction(propagate(a, _const(0, 0), np.ones((H, W), bool))) == 1.0
    with pytest.raises(ValueError, match="one size"):
        propagate(a, np.zeros((H, W + 1, 2)), np.ones((H, W), bool))
    with pytest.raises(ValueError, match="empty"):
        unknown_fraction(np.zeros((0, 3)))

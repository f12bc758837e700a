"""The belief cloud's fast paths (issue 14, Performance) give what the general code gives.

The encoder's layouts are computed once, the 1-D shell skips the elevation terms, the exact-degree check
skips the wrapped difference when the radians agree exactly, and the decoder remembers its last cloud: none of
that may change a value, an error or the independence of what two callers get.
"""
from __future__ import annotations

import numpy as np
import pytest

from avr_interfaces import conversions as cv
from avr_interfaces.convert import belief as codec

NAMES = ("a", "b", "c")


def _belief(dims: int, m: int = 200, seed: int = 0):
    rng = np.random.default_rng(seed)
    classes = rng.integers(0, len(NAMES), m)
    poses = np.column_stack([rng.uniform(0, 360, m), rng.uniform(10, 80, m)])[:, :dims]
    w = rng.uniform(0.1, 1.0, m)
    return cv.BeliefData(NAMES, classes, poses, w / w.sum())


def _fields(msg) -> dict[str, np.ndarray]:
    rec = np.frombuffer(bytes(msg.data), dtype=np.dtype({
        "names": [f.name for f in msg.fields], "offsets": [f.offset for f in msg.fields], "itemsize": msg.point_step,
        "formats": ["<f4" if f.datatype == 7 else "<f8" for f in msg.fields]}))
    return {n: rec[n] for n in rec.dtype.names}


@pytest.mark.parametrize("dims", [1, 2])
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_cloud_values_are_the_general_formula(dims, precision):
    b = _belief(dims)
    got = _fields(cv.belief_to_cloud(b, 7, precision=precision))
    az = np.radians(b.poses[:, 0])
    el = np.radians(b.poses[:, 1]) if dims == 2 else np.zeros(len(az))
    shell = 1.0 + codec.CLASS_SHELL_STEP * b.classes
    np.testing.assert_array_equal(got["x"], (shell * np.cos(el) * np.cos(az)).astype(np.float32))
    np.testing.assert_array_equal(got["y"], (shell * np.cos(el) * np.sin(az)).astype(np.float32))
    np.testing.assert_array_equal(got["z"], (shell * np.sin(el)).astype(np.float32))
    vdt = np.float32 if precision == "float32" else np.float64
    np.testing.assert_array_equal(got["azimuth"], az.astype(vdt))
    np.testing.assert_array_equal(got["weight"], b.weights.astype(vdt))
    if precision == "float64":
        np.testing.assert_array_equal(got["azimuth_deg"], b.poses[:, 0])


def test_each_decode_of_the_same_cloud_gets_its_own_arrays():
    msg = cv.belief_to_cloud(_belief(2), 7, precision="float64")
    first = cv.cloud_to_belief(msg, NAMES)
    first.weights[:] = 0.0  # a caller changing what it got
    first.poses[:] = -1.0
    second = cv.cloud_to_belief(msg, NAMES)
    np.testing.assert_array_equal(second.poses, _belief(2).poses)
    np.testing.assert_array_equal(second.weights, _belief(2).weights)
    assert second.weights is not first.weights


def test_a_changed_cloud_is_decoded_anew():
    good = cv.belief_to_cloud(_belief(1), 7, precision="float64")
    cv.cloud_to_belief(good, NAMES)
    other = cv.belief_to_cloud(_belief(1, seed=1), 7, precision="float64")
    np.testing.assert_array_equal(cv.cloud_to_belief(other, NAMES).poses, _belief(1, seed=1).poses)
    # same layout and bytes, other class names: the names are part of what is remembered
    with pytest.raises(cv.ConversionError, match="class"):
        cv.cloud_to_belief(good, ("a",))


def test_a_bad_copy_of_a_remembered_cloud_is_still_refused():
    good = cv.belief_to_cloud(_belief(1), 7, precision="float64")
    cv.cloud_to_belief(good, NAMES)
    bad = cv.belief_to_cloud(_belief(1), 7, precision="float64")
    rec = np.frombuffer(bad.data, dtype=np.uint8).copy()
    off = next(f.offset for f in bad.fields if f.name == "azimuth_deg")
    rec[off:off + 8] = np.frombuffer(np.float64(123.0).tobytes(), np.uint8)  # disagrees with 'azimuth'
    bad.data = rec.tobytes()
    with pytest.raises(cv.ConversionError, match="azimuth_deg"):
        cv.cloud_to_belief(bad, NAMES)


def test_degree_fields_within_the_tolerance_are_accepted_by_the_slow_path():
    """Radians that differ from radians(degrees) by a wrap (2 pi) or an ulp: accepted, degrees kept."""
    b = _belief(1)
    msg = cv.belief_to_cloud(b, 7, precision="float64")
    rec = np.frombuffer(msg.data, dtype=np.uint8).copy()
    off = next(f.offset for f in msg.fields if f.name == "azimuth")
    raw = rec.reshape(-1, msg.point_step)
    az = np.frombuffer(raw[:, off:off + 8].tobytes(), "<f8") - 2 * np.pi
    raw[:, off:off + 8] = np.frombuffer(az.astype("<f8").tobytes(), np.uint8).reshape(-1, 8)
    msg.data = raw.tobytes()
    np.testing.assert_array_equal(cv.cloud_to_belief(msg, NAMES).poses, b.poses)

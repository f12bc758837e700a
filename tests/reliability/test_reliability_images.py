"""Reliability: bad images into the feature_extractor node (own rclpy.Context per test, synthetic 16x16 model).

Each test injects a bad image, then a good one: the bad one is refused with an error on ``avr/errors``
naming what is wrong (and no features for its stamp), the good one still gets its features: the node
keeps running.
"""
from __future__ import annotations

import numpy as np
import pytest
from sensor_msgs.msg import Image

from avr_interfaces import conversions as cv
from avr_interfaces import frames, topics
from avr_nodes.nodes.feature_extractor import FeatureExtractorNode
from support.nodes_harness import CLASSES, render, synthetic_components
from support.reliability_harness import bench, dropped, header

pytestmark = pytest.mark.ros

GOOD_STAMP = 10_000


@pytest.fixture
def extractor(ros_context):
    parts = synthetic_components()
    with bench(ros_context, FeatureExtractorNode(parts, context=ros_context), (topics.IMAGE,),
               (topics.FEATURES, topics.ERRORS)) as b:
        yield b


def _image(stamp: int, pose: float = 30.0, cls: str = CLASSES[0]) -> Image:
    return cv.image_to_msg(render(cls, np.array([pose])), header(stamp, frames.CAMERA_OPTICAL))


def _refused_then_recovers(b, bad: Image, stamp: int, *words: str) -> cv.NodeError:
    """Inject ``bad`` (stamp ``stamp``) then a good image; return the error; check the good one is answered."""
    p = b.probe
    p.publish(topics.IMAGE, bad)
    p.publish(topics.IMAGE, _image(GOOD_STAMP))
    assert b.spin_until(lambda: p.error_for(stamp) is not None and GOOD_STAMP in p.stamps(topics.FEATURES))
    assert stamp not in p.stamps(topics.FEATURES)
    err = p.error_for(stamp)
    assert err.node == "feature_extractor"
    for w in words:
        assert w in err.message, err.message
    return err


def test_unsupported_encoding_is_refused_naming_the_allowed_ones(extractor):
    bad = _image(1)
    bad.encoding = "16UC1"
    _refused_then_recovers(extractor, bad, 1, "encoding", "16UC1", "mono8", "rgb8", "bgr8")


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8"])
def test_colour_encodings_are_converted_like_mono8(extractor, encoding):
    """A grey picture sent as mono8, rgb8 or bgr8 gives the same features; bgr8 channels are swapped back."""
    grey = render(CLASSES[1], np.array([70.0]))
    rgb = np.repeat(grey[:, :, None], 3, axis=2)
    p = extractor.probe
    p.publish(topics.IMAGE, cv.image_to_msg(grey, header(1, frames.CAMERA_OPTICAL)))
    p.publish(topics.IMAGE, cv.image_to_msg(rgb, header(2, frames.CAMERA_OPTICAL), encoding=encoding))
    colour = np.stack([grey, np.roll(grey, 3, axis=1), 255 - grey], axis=2).astype(np.uint8)
    p.publish(topics.IMAGE, cv.image_to_msg(colour, header(3, frames.CAMERA_OPTICAL), encoding=encoding))
    assert extractor.spin_until(lambda: sorted(p.stamps(topics.FEATURES)) == [1, 2, 3])
    assert not p.errors()
    by_stamp = {cv.stamp_of(m): cv.msg_to_features(m) for m in p.got[topics.FEATURES.name]}
    np.testing.assert_allclose(by_stamp[2], by_stamp[1], rtol=0, atol=1e-9)
    parts = synthetic_components()
    np.testing.assert_allclose(by_stamp[3], parts.extractor.observe(colour), rtol=0, atol=1e-9)
    if encoding == "bgr8":  # on the wire the channels are reversed
        assert bytes(cv.image_to_msg(colour, encoding="bgr8").data) == colour[:, :, ::-1].tobytes()


def test_wrong_width_height_for_the_model_is_refused(extractor):
    bad = cv.image_to_msg(np.zeros((12, 20), np.uint8), header(2, frames.CAMERA_OPTICAL))
    _refused_then_recovers(extractor, bad, 2, "12x20", "16x16")


@pytest.mark.parametrize("change", ["short", "long", "step"])
def test_data_length_not_step_times_height_is_refused(extractor, change):
    bad = _image(3)
    if change == "short":
        bad.data = bytes(bad.data)[:-5]
    elif change == "long":
        bad.data = bytes(bad.data) + b"\0" * 16
    else:
        bad.step = bad.step + 4  # claims row padding the data does not have
    err = _refused_then_recovers(extractor, bad, 3)
    assert "data" in err.message and "step * height" in err.message


@pytest.mark.parametrize("shape", [(0, 0), (16, 0), (16, 16)])
def test_empty_image_data_is_refused(extractor, shape):
    bad = Image(header=header(4, frames.CAMERA_OPTICAL), height=shape[0], width=shape[1], encoding="mono8",
                step=shape[1], data=b"")
    err = _refused_then_recovers(extractor, bad, 4)
    assert ("must be positive" in err.message) if 0 in shape else ("length 0" in err.message)


def test_a_huge_image_is_refused_without_stopping_the_node(extractor):
    huge = np.zeros((2048, 2048, 3), np.uint8)  # 12 MiB
    huge[::7] = 200
    bad = cv.image_to_msg(huge, header(5, frames.CAMERA_OPTICAL))
    _refused_then_recovers(extractor, bad, 5, "2048x2048", "16x16")


def test_all_black_image_is_a_valid_view(extractor):
    """An all-black (or all-white) frame is no error: finite features, published with its stamp."""
    p = extractor.probe
    for stamp, value in ((6, 0), (7, 255)):
        p.publish(topics.IMAGE, cv.image_to_msg(np.full((16, 16), value, np.uint8), header(stamp, frames.CAMERA_OPTICAL)))
    assert extractor.spin_until(lambda: sorted(p.stamps(topics.FEATURES)) == [6, 7])
    assert not p.errors()
    for m in p.got[topics.FEATURES.name]:
        assert np.all(np.isfinite(cv.msg_to_features(m)))


def test_all_black_image_with_wavelet_features_is_finite():
    """The wavelet extractor (log of block distances) on a black frame: finite features, finite likelihood."""
    from avr_nodes.core.likelihood import GibbsLikelihood
    from avr_nodes.core.model_build import build_model
    from avr_nodes.core.types import PoseSpace

    def render32(name, pose):
        return np.kron(render(name, pose), np.ones((2, 2), np.uint8))

    model = build_model(render32, CLASSES, PoseSpace(1), np.arange(0.0, 360.0, 30.0), extractor="wavelet",
                        progress=False)
    lik = GibbsLikelihood(model, mu=1.0)
    black = lik.observe(np.zeros((32, 32), np.uint8))
    assert np.all(np.isfinite(black))
    ll = lik.log_likelihood(black, np.array([0, 1, 2]), np.array([[0.0], [90.0], [180.0]]))
    assert np.all(np.isfinite(ll))


def test_refused_images_are_counted_by_kind(extractor):
    p = extractor.probe
    for stamp in (1, 2, 3):
        bad = _image(stamp)
        bad.encoding = "yuv422"
        p.publish(topics.IMAGE, bad)
    p.publish(topics.IMAGE, _image(3))  # the same stamp again: a duplicate capture
    p.publish(topics.IMAGE, _image(GOOD_STAMP))
    assert extractor.spin_until(lambda: len(p.errors()) == 3 and GOOD_STAMP in p.stamps(topics.FEATURES))
    assert extractor.spin_until(lambda: dropped(extractor.node) == 4)
    assert dict(extractor.node.dropped) == {"refused": 3, "duplicate": 1}
    assert p.stamps(topics.FEATURES) == [GOOD_STAMP]


def test_refusals_are_logged_throttled(extractor, capfd):
    """Twenty bad images in a row: each is reported on avr/errors and counted, the log is throttled."""
    p = extractor.probe
    for stamp in range(1, 21):
        bad = _image(stamp)
        bad.encoding = "yuv422"
        p.publish(topics.IMAGE, bad)
        assert extractor.spin_until(lambda n=stamp: len(p.errors()) == n)
    assert dropped(extractor.node) == 20
    lines = [ln for ln in capfd.readouterr().err.splitlines() if "yuv422" in ln]
    assert 1 <= len(lines) < 20

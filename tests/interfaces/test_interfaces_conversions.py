"""avr_interfaces.conversions: round trips for every message conversion and a clear ConversionError for bad input."""
from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from sensor_msgs.msg import PointField

from avr_interfaces import conversions as cv
from avr_interfaces import frames
from avr_interfaces.conversions import ConversionError

STAMP = 1_234_567_890_123


# ------------------------------------------------------------------------------------------ stamps
def test_stamp_round_trip_and_header():
    t = cv.ns_to_stamp(STAMP)
    assert (t.sec, t.nanosec) == (1234, 567_890_123)
    assert cv.stamp_to_ns(t) == STAMP
    h = cv.make_header(STAMP, frames.OBJECT)
    assert cv.stamp_to_ns(h) == STAMP and h.frame_id == frames.OBJECT
    assert cv.stamp_to_ns(cv.header_from_dict(cv.header_to_dict(h))) == STAMP
    with pytest.raises(ConversionError, match="header.stamp"):
        cv.stamp_to_ns(-1)
    with pytest.raises(ConversionError, match="header.stamp"):
        cv.header_from_dict({"stamp": {"sec": 1, "nanosec": 2_000_000_000}})


def test_the_stamp_of_a_serialized_message_is_read_from_its_bytes():
    from rclpy.serialization import serialize_message

    stamps = (0, STAMP, (2**31 - 1) * cv.NS_PER_S + 999_999_999)
    for stamp in stamps:
        msgs = (cv.image_to_msg(np.zeros((3, 4), np.uint8), stamp), cv.viewpoint_to_pose_msg([10.0, 20.0], stamp),
                cv.features_to_msg(np.arange(5.0), cv.make_header(stamp, frames.CAMERA_OPTICAL)),
                cv.move_to_msg([5.0], cv.make_header(stamp, frames.OBJECT)))
        for msg in msgs:
            assert cv.serialized_stamp_ns(serialize_message(msg)) == stamp, type(msg).__name__
    raw = serialize_message(cv.viewpoint_to_pose_msg([10.0], STAMP))
    big = b"\x00\x00\x00\x00" + (1234).to_bytes(4, "big") + (567_890_123).to_bytes(4, "big")
    assert cv.serialized_stamp_ns(big) == STAMP  # big-endian CDR
    for bad in (b"", raw[:11], b"\x00\x07" + raw[2:], raw[:8] + (2_000_000_000).to_bytes(4, "little"),
                raw[:4] + (-1).to_bytes(4, "little", signed=True) + raw[8:]):
        with pytest.raises(ConversionError, match="header.stamp"):
            cv.serialized_stamp_ns(bad)


# ------------------------------------------------------------------------------------------ images
@pytest.mark.parametrize("shape", [(5, 7), (4, 6, 3)])
def test_image_round_trip(shape):
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, size=shape, dtype=np.uint8)
    msg = cv.image_to_msg(img, STAMP)
    assert msg.encoding == ("mono8" if len(shape) == 2 else "rgb8")
    assert cv.stamp_to_ns(msg.header) == STAMP and msg.header.frame_id == frames.CAMERA_OPTICAL
    back = cv.msg_to_image(msg)
    assert back.dtype == np.uint8 and np.array_equal(back, img)


def test_bgr8_is_reordered_both_ways():
    img = np.zeros((2, 3, 3), dtype=np.uint8)
    img[..., 0] = 200  # red
    msg = cv.image_to_msg(img, encoding="bgr8")
    raw = np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(2, 3, 3)
    assert np.all(raw[..., 2] == 200) and np.all(raw[..., 0] == 0)
    assert np.array_equal(cv.msg_to_image(msg), img)


def test_image_row_padding_is_removed():
    msg = cv.image_to_msg(np.arange(6, dtype=np.uint8).reshape(2, 3))
    msg.step = 4
    msg.data = bytes([0, 1, 2, 99, 3, 4, 5, 99])
    assert cv.msg_to_image(msg).tolist() == [[0, 1, 2], [3, 4, 5]]


def test_bad_images_name_the_field():
    msg = cv.image_to_msg(np.zeros((4, 4), dtype=np.uint8))
    msg.encoding = "16UC1"
    with pytest.raises(ConversionError, match="encoding.*16UC1.*mono8") as e:
        cv.msg_to_image(msg)
    assert e.value.field == "encoding"
    msg = cv.image_to_msg(np.zeros((4, 4), dtype=np.uint8))
    msg.data = bytes(15)
    with pytest.raises(ConversionError, match=r"data: length 15 != step \* height") as e:
        cv.msg_to_image(msg)
    msg = cv.image_to_msg(np.zeros((4, 4, 3), dtype=np.uint8))
    msg.step = 4
    with pytest.raises(ConversionError, match="step"):
        cv.msg_to_image(msg)
    with pytest.raises(ConversionError, match="uint8"):
        cv.image_to_msg(np.zeros((4, 4), dtype=np.float32))
    with pytest.raises(ConversionError, match="shape"):
        cv.image_to_msg(np.zeros((4, 4, 4), dtype=np.uint8))
    with pytest.raises(ConversionError, match="encoding"):
        cv.image_to_msg(np.zeros((4, 4), dtype=np.uint8), encoding="rgb8")


# ------------------------------------------------------------------------------------------ features
@pytest.mark.parametrize("shape,enc", [((9,), "32FC1"), ((3, 4), "32FC1"), ((2, 3, 2), "32FC2")])
def test_features_round_trip(shape, enc):
    f = np.random.default_rng(1).normal(size=shape)
    src = cv.image_to_msg(np.zeros((2, 2), dtype=np.uint8), STAMP)
    msg = cv.features_to_msg(f, src.header)
    assert msg.encoding == enc and msg.header == src.header
    back = cv.msg_to_features(msg)
    assert back.dtype == np.float32 and back.shape == shape
    np.testing.assert_array_equal(back, f.astype(np.float32))


def test_features_big_endian_and_bad_inputs():
    f = np.array([[1.5, -2.0, 3.25]], dtype=np.float32)
    msg = cv.features_to_msg(f)
    msg.is_bigendian = 1
    msg.data = f.astype(">f4").tobytes()
    np.testing.assert_array_equal(cv.msg_to_features(msg), f[0])
    with pytest.raises(ConversionError, match="features.*finite"):
        cv.features_to_msg(np.array([1.0, np.nan]))
    msg = cv.features_to_msg(f)
    msg.data = np.array([1.0, np.inf, 0.0], dtype="<f4").tobytes()
    with pytest.raises(ConversionError, match="data.*finite"):
        cv.msg_to_features(msg)
    msg.encoding = "mono8"
    with pytest.raises(ConversionError, match="unsupported feature encoding 'mono8'"):
        cv.msg_to_features(msg)
    with pytest.raises(ConversionError, match="shape"):
        cv.features_to_msg(np.zeros((2, 2, 3)))


# ------------------------------------------------------------------------------------------ moves and poses
def test_move_degrees_to_radians_and_back():
    msg = cv.move_to_msg([90.0, -10.0], STAMP)
    assert math.isclose(msg.vector.x, math.pi / 2) and math.isclose(msg.vector.y, math.radians(-10))
    assert msg.vector.z == 0.0 and msg.header.frame_id == frames.OBJECT
    np.testing.assert_allclose(cv.msg_to_move(msg, 2), [90.0, -10.0])
    one = cv.move_to_msg([45.0])
    assert one.vector.y == 0.0
    np.testing.assert_allclose(cv.msg_to_move(one, 1), [45.0])
    with pytest.raises(ConversionError, match="vector.y.*1-D"):
        cv.msg_to_move(msg, 1)
    msg.vector.x = float("nan")
    with pytest.raises(ConversionError, match="vector.*finite"):
        cv.msg_to_move(msg, 2)
    with pytest.raises(ConversionError, match="move"):
        cv.move_to_msg([1.0, 2.0, 3.0])


@pytest.mark.parametrize("pose", [[30.0, 45.0], [200.0, 10.0], [359.0, 80.0]])
def test_viewpoint_pose_round_trip_and_camera_looks_at_object(pose):
    msg = cv.viewpoint_to_pose_msg(pose, STAMP, radius=0.4)
    p = msg.pose.position
    assert math.isclose(math.sqrt(p.x**2 + p.y**2 + p.z**2), 0.4)
    np.testing.assert_allclose(cv.pose_msg_to_viewpoint(msg, 2), pose, atol=1e-9)
    np.testing.assert_allclose(cv.pose_msg_to_viewpoint(msg, 1), pose[:1], atol=1e-9)
    # The camera's x axis (rotated by the quaternion) points from the camera to the object origin.
    o = msg.pose.orientation
    x, y, z, w = o.x, o.y, o.z, o.w
    forward = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])
    np.testing.assert_allclose(forward, -np.array([p.x, p.y, p.z]) / 0.4, atol=1e-9)


def test_bad_pose_messages():
    msg = cv.viewpoint_to_pose_msg([0.0, 90.0])
    with pytest.raises(ConversionError, match="no azimuth"):
        cv.pose_msg_to_viewpoint(msg, 2)
    with pytest.raises(ConversionError, match="radius"):
        cv.viewpoint_to_pose_msg([0.0, 10.0], radius=0.0)
    msg = cv.viewpoint_to_pose_msg([0.0, 10.0])
    msg.pose.position.x = float("inf")
    with pytest.raises(ConversionError, match="pose.position"):
        cv.pose_msg_to_viewpoint(msg, 2)


# ------------------------------------------------------------------------------------------ belief
def _belief(dims: int, m: int = 50, k: int = 3, seed: int = 2) -> cv.BeliefData:
    rng = np.random.default_rng(seed)
    poses = np.column_stack([rng.uniform(0, 360, m), rng.uniform(10, 80, m)])[:, :dims]
    w = rng.uniform(0.1, 1.0, m)
    return cv.BeliefData(tuple(f"c{i}" for i in range(k)), rng.integers(0, k, m), poses, w / w.sum())


@pytest.mark.parametrize("dims", [1, 2])
@pytest.mark.parametrize("precision,atol", [("float32", 1e-4), ("float64", 1e-9)])
def test_belief_round_trip(dims, precision, atol):
    b = _belief(dims)
    msg = cv.belief_to_cloud(b, STAMP, precision=precision)
    names = [f.name for f in msg.fields]
    assert names[:4] == ["x", "y", "z", "class"] and ("elevation" in names) == (dims == 2)
    assert msg.width == b.size and msg.height == 1 and msg.header.frame_id == frames.OBJECT
    back = cv.cloud_to_belief(msg, b.class_names)
    assert back.class_names == b.class_names and back.dims == dims
    np.testing.assert_array_equal(back.classes, b.classes)
    np.testing.assert_allclose(back.poses, b.poses, atol=atol)
    np.testing.assert_allclose(back.weights, b.weights, atol=atol / 100)
    assert abs(back.weights.sum() - 1.0) < 1e-12


def test_belief_cloud_xyz_is_on_the_class_shell():
    b = _belief(2, m=10)
    rec = np.frombuffer(bytes(cv.belief_to_cloud(b).data), dtype=np.float32).reshape(10, -1)
    radius = np.linalg.norm(rec[:, :3], axis=1)
    np.testing.assert_allclose(radius, 1.0 + 0.5 * b.classes, rtol=1e-5)


def test_core_belief_is_accepted():
    from avr_nodes.core.types import Belief, PoseSpace

    core = Belief(("a", "b"), np.array([0, 1, 1]), np.array([[10.0, 20.0], [30.0, 40.0], [50.0, 60.0]]),
                  np.array([0.2, 0.3, 0.5]), PoseSpace(dims=2))
    back = cv.cloud_to_belief(cv.belief_to_cloud(core, precision="float64"), core.class_names)
    rebuilt = Belief(back.class_names, back.classes, back.poses, back.weights, core.space).validate()
    np.testing.assert_allclose(rebuilt.class_probabilities(), core.class_probabilities())


def test_bad_beliefs_name_the_field():
    b = _belief(2, m=5)
    with pytest.raises(ConversionError, match="weight.*sum to 1"):
        cv.belief_to_cloud(cv.BeliefData(b.class_names, b.classes, b.poses, b.weights * 2))
    with pytest.raises(ConversionError, match="class.*indices"):
        cv.belief_to_cloud(cv.BeliefData(b.class_names[:1], b.classes + 1, b.poses, b.weights))
    bad = b.poses.copy()
    bad[0, 1] = np.nan
    with pytest.raises(ConversionError, match="poses.*finite"):
        cv.belief_to_cloud(cv.BeliefData(b.class_names, b.classes, bad, b.weights))
    msg = cv.belief_to_cloud(b)
    msg.fields = [f for f in msg.fields if f.name != "weight"]
    with pytest.raises(ConversionError, match=r"fields: belief cloud lacks field\(s\) \['weight'\]"):
        cv.cloud_to_belief(msg, b.class_names)
    msg = cv.belief_to_cloud(b)
    msg.fields[-1].datatype = PointField.UINT8
    with pytest.raises(ConversionError, match="fields.weight"):
        cv.cloud_to_belief(msg, b.class_names)
    msg = cv.belief_to_cloud(b)
    msg.data = bytes(msg.data)[:-4]
    with pytest.raises(ConversionError, match="data: length"):
        cv.cloud_to_belief(msg, b.class_names)
    msg = cv.belief_to_cloud(b)
    raw = np.frombuffer(bytes(msg.data), dtype=np.float32).copy().reshape(5, -1)
    raw[2, -1] = np.nan
    msg.data = raw.tobytes()
    with pytest.raises(ConversionError, match="weight.*finite"):
        cv.cloud_to_belief(msg, b.class_names)
    msg = cv.belief_to_cloud(b)
    with pytest.raises(ConversionError, match="class"):
        cv.cloud_to_belief(msg, ("only_one",))


# ------------------------------------------------------------------------------------------ class probabilities
def test_class_probabilities_round_trip_and_errors():
    msg = cv.class_probabilities_to_msg(["cup_a", "cup_b", "cup_c"], [0.7, 0.2, 0.1])
    assert msg.layout.dim[0].label == "class:cup_a,cup_b,cup_c" and msg.layout.dim[0].size == 3
    names, p = cv.msg_to_class_probabilities(msg)
    assert names == ("cup_a", "cup_b", "cup_c")
    np.testing.assert_allclose(p, [0.7, 0.2, 0.1], atol=1e-7)
    with pytest.raises(ConversionError, match="class_names.*commas"):
        cv.class_probabilities_to_msg(["a,b", "c"], [0.5, 0.5])
    with pytest.raises(ConversionError, match="sum to 1"):
        cv.class_probabilities_to_msg(["a", "b"], [0.5, 0.6])
    with pytest.raises(ConversionError, match="one probability per class"):
        cv.class_probabilities_to_msg(["a", "b"], [1.0])
    msg.layout.dim[0].label = "classes"
    with pytest.raises(ConversionError, match="layout.dim"):
        cv.msg_to_class_probabilities(msg)
    msg = cv.class_probabilities_to_msg(["a", "b"], [0.5, 0.5])
    msg.data = [0.5, float("nan")]
    with pytest.raises(ConversionError, match="data.*finite"):
        cv.msg_to_class_probabilities(msg)


# ------------------------------------------------------------------------------------------ joint states
def test_joint_states_round_trip_and_errors():
    msg = cv.joint_state_to_msg(["j1", "j2"], [0.1, -0.2], STAMP)
    names, q = cv.msg_to_joint_state(msg)
    assert names == ("j1", "j2") and q.tolist() == [0.1, -0.2] and msg.header.frame_id == frames.BASE
    with pytest.raises(ConversionError, match="position"):
        cv.joint_state_to_msg(["j1"], [0.1, 0.2])
    with pytest.raises(ConversionError, match="name"):
        cv.joint_state_to_msg(["j1", "j1"], [0.1, 0.2])


def test_stamp_types():
    assert cv.stamp_to_ns(Time(sec=2, nanosec=5)) == 2_000_000_005
    with pytest.raises(ConversionError):
        cv.stamp_to_ns("now")  # type: ignore[arg-type]


def test_features_float64_is_exact_and_shape_is_checked():
    f = np.random.default_rng(3).normal(size=(4, 3, 2))
    msg = cv.features_to_msg(f, STAMP, precision="float64")
    assert msg.encoding == "64FC2" and msg.step == 3 * 8 * 2
    back = cv.msg_to_features(msg)
    assert back.dtype == np.float64 and np.array_equal(back, f)
    vec = cv.features_to_msg(np.arange(5.0), precision="float64")
    assert vec.encoding == "64FC1"
    assert cv.msg_to_features(vec, shape=(5,)).tolist() == [0.0, 1.0, 2.0, 3.0, 4.0]
    with pytest.raises(ConversionError, match="expected feature shape"):
        cv.msg_to_features(vec, shape=(6,))
    with pytest.raises(ConversionError, match="precision"):
        cv.features_to_msg(f, precision="float16")


def test_float64_belief_is_bit_exact_and_checked():
    b = _belief(2, m=200)
    msg = cv.belief_to_cloud(b, precision="float64")
    assert [f.name for f in msg.fields][-2:] == ["azimuth_deg", "elevation_deg"]
    back = cv.cloud_to_belief(msg, b.class_names)
    assert np.array_equal(back.poses, b.poses) and np.array_equal(back.weights, b.weights)
    # a corrupted exact field that disagrees with the radians is refused
    names = [f.name for f in msg.fields]
    raw = np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(200, msg.point_step).copy()
    off = msg.fields[names.index("azimuth_deg")].offset
    raw[0, off:off + 8] = np.frombuffer(np.float64(b.poses[0, 0] + 5.0).tobytes(), dtype=np.uint8)
    msg.data = raw.tobytes()
    with pytest.raises(ConversionError, match="azimuth_deg"):
        cv.cloud_to_belief(msg, b.class_names)

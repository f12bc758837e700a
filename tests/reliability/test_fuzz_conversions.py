"""Fuzzing every conversion of avr_interfaces with generated messages (issue 20).

Messages of every input type of the graph (``support.fuzz_messages``: images of any encoding/size/step/data
length, belief clouds with arbitrary fields, duplicate names, offsets and point_step, moves with
NaN/inf/1e300, camera poses, class probabilities, joint states, JSON payloads of every kind) go into their
decoders. The property: a decoder returns a valid value or raises ConversionError whose ``field`` opens the
message; nothing else escapes. Hypothesis draws the seeds (seeded: ``derandomize``, no example database);
``EXAMPLES * PER_EXAMPLE`` = 2000 messages per input type.
"""
from __future__ import annotations

import json

import numpy as np
from hypothesis import given

from avr_interfaces import conversions as cv
from avr_interfaces import payloads
from support import fuzz_messages as fm

EXAMPLES = 2000 // fm.PER_EXAMPLE
FUZZ = fm.fuzz_settings(EXAMPLES)
NAME_SETS = (fm.CLASSES, fm.CLASSES[:1], (*fm.CLASSES, "d"))


def refused_or(convert, *args):
    """``convert(*args)``'s value, or None when it raised ConversionError naming its field (anything else fails)."""
    try:
        return convert(*args)
    except cv.ConversionError as err:
        assert isinstance(err.field, str) and err.field, f"refusal names no field: {err!r}"
        assert str(err).startswith(err.field + ":"), err
        return None


def messages(make, seed, **kw):
    rng = np.random.default_rng(seed)
    return [make(rng, **kw) for _ in range(fm.PER_EXAMPLE)]


@FUZZ
@given(fm.SEEDS)
def test_fuzz_images(seed):
    for msg in messages(fm.make_image, seed, valid_features=6):
        img = refused_or(cv.msg_to_image, msg)
        if img is not None:
            assert img.dtype == np.uint8 and img.shape[:2] == (msg.height, msg.width)
        feats = refused_or(cv.msg_to_features, msg)
        if feats is not None:
            assert np.all(np.isfinite(feats))
        vec = refused_or(cv.msg_to_features, msg, (6,))
        if vec is not None:
            assert vec.shape == (6,)


@FUZZ
@given(fm.SEEDS)
def test_fuzz_belief_clouds(seed):
    for i, msg in enumerate(messages(fm.make_cloud, seed)):
        names = NAME_SETS[(seed + i) % 3]
        b = refused_or(cv.cloud_to_belief, msg, names)
        if b is not None:
            assert np.all(np.isfinite(b.poses)) and np.all(b.weights >= 0) and abs(b.weights.sum() - 1) < 1e-4
            assert np.all((b.classes >= 0) & (b.classes < len(names)))
            assert np.all((b.poses[:, 0] >= 0) & (b.poses[:, 0] < 360))
            assert len({f.name for f in msg.fields}) == len(msg.fields), "a cloud with duplicate field names accepted"


@FUZZ
@given(fm.SEEDS)
def test_fuzz_moves(seed):
    for i, msg in enumerate(messages(fm.make_move, seed, dims=1 + seed % 2)):
        dims = 1 + (seed + i) % 3  # 3: refused, naming 'dims'
        move = refused_or(cv.msg_to_move, msg, dims)
        if move is not None:
            assert move.shape == (dims,) and np.all(np.isfinite(move)) and np.all(np.abs(move) <= 360.0)


@FUZZ
@given(fm.SEEDS)
def test_fuzz_camera_poses(seed):
    for i, msg in enumerate(messages(fm.make_pose, seed)):
        pose = refused_or(cv.pose_msg_to_viewpoint, msg, (seed + i) % 3)
        if pose is not None:
            assert np.all(np.isfinite(pose)) and 0.0 <= pose[0] < 360.0


@FUZZ
@given(fm.SEEDS)
def test_fuzz_class_probabilities(seed):
    for msg in messages(fm.make_probabilities, seed):
        got = refused_or(cv.msg_to_class_probabilities, msg)
        if got is not None:
            names, p = got
            assert len(names) == p.size and np.all(np.isfinite(p)) and abs(p.sum() - 1) < 1e-4


@FUZZ
@given(fm.SEEDS)
def test_fuzz_joint_states(seed):
    for msg in messages(fm.make_joint_state, seed):
        got = refused_or(cv.msg_to_joint_state, msg)
        if got is not None:
            assert np.all(np.isfinite(got[1])) and len(got[0]) == got[1].size


PAYLOADS = (payloads.ResetRequest, payloads.Status, payloads.Verdict, payloads.Decision, payloads.EpisodeStart,
            payloads.NodeError, payloads.NodeInfo)
VALID = (
    payloads.ResetRequest("stripes_a", np.array([10.0]), 3), payloads.Status("info", "ok"),
    payloads.Verdict(True, "certainty", "stripes_a", 0, 0.95, 2, cv.make_header(5)),
    payloads.Decision(0, "stripes_a", 0, 0.95, 2, "certainty", header=cv.make_header(5)),
    payloads.EpisodeStart(0, 1, "recognize", cv.make_header(5), "cups", {"termination": "f"}),
    payloads.NodeError("n", "m", cv.make_header(5)), payloads.NodeInfo("n", "termination", "cups", "f", {"a": 1}),
)


@FUZZ
@given(fm.SEEDS)
def test_fuzz_json_payloads(seed):
    rng = np.random.default_rng(seed)
    for i in range(fm.PER_EXAMPLE):
        valid = VALID[(seed + i) % len(VALID)]
        msg = fm.make_string(rng, json.loads(valid.to_msg().data))
        for kind in PAYLOADS:
            got = refused_or(kind.from_msg, msg)
            if got is not None:
                assert type(kind.from_msg(got.to_msg())) is kind  # what a node accepts, it can send on
        refused_or(cv.stamp_of, msg)


def test_the_fuzz_generators_make_the_attacks_of_issue_20():
    """The generators reach the attacks (so the fuzz tests above really try them)."""
    rng = np.random.default_rng(0)
    texts = [fm.payload_text(rng) for _ in range(400)]
    assert any(t.startswith('{"header": 9999') for t in texts) and any(t.startswith("[" * 1000) for t in texts)
    clouds = [fm.make_cloud(rng) for _ in range(300)]
    assert any(len({f.name for f in c.fields}) < len(c.fields) for c in clouds)
    moves = [fm.make_move(rng) for _ in range(300)]
    assert any(abs(m.vector.x) == 1e300 for m in moves) and any(np.isnan(m.vector.x) for m in moves)


# -- what the fuzzing found, as plain regression tests ----------------------------------------------------
def test_a_cloud_with_duplicate_field_names_is_refused():
    msg = fm.make_cloud(np.random.default_rng(1), dims=1)
    msg.fields = [*msg.fields, msg.fields[-1]]  # a second 'weight' at the same offset
    try:
        cv.cloud_to_belief(msg, fm.CLASSES)
    except cv.ConversionError as err:
        assert err.field == "fields" and "duplicate field name(s) ['weight']" in str(err)
    else:
        raise AssertionError("a cloud with two 'weight' fields was accepted")


def test_a_move_beyond_a_full_circle_is_refused_naming_the_vector():
    msg = cv.move_to_msg([10.0])
    msg.vector.x = 1e300
    try:
        cv.msg_to_move(msg, 1)
    except cv.ConversionError as err:
        assert err.field == "vector" and "beyond +-2 pi rad (360 deg)" in str(err)
    else:
        raise AssertionError("a 1e300-rad move was accepted")
    msg.vector.x = -2 * np.pi  # a full circle still is a move
    assert cv.msg_to_move(msg, 1)[0] == -360.0


def test_a_camera_just_below_the_x_axis_has_an_azimuth_below_360():
    msg = cv.viewpoint_to_pose_msg([0.0])
    msg.pose.position.x, msg.pose.position.y = 1e300, -1.0
    assert cv.pose_msg_to_viewpoint(msg, 1)[0] == 0.0


def test_exact_degree_fields_beyond_the_point_are_refused_naming_the_field():
    class One:
        class_names, classes, poses, weights = fm.CLASSES, np.array([0]), np.array([[10.0]]), np.array([1.0])
    msg = cv.belief_to_cloud(One(), 0, precision="float64")
    msg.fields[-1].offset = 2**32 - 1  # azimuth_deg far beyond the point (raised a bare ValueError)
    try:
        cv.cloud_to_belief(msg, fm.CLASSES)
    except cv.ConversionError as err:
        assert err.field == "fields.azimuth_deg" and "exceeds point_step" in str(err)
    else:
        raise AssertionError("an azimuth_deg field beyond the point was accepted")


def test_a_tiny_negative_azimuth_in_a_cloud_decodes_below_360():
    class One:
        class_names, classes, poses, weights = fm.CLASSES, np.array([0]), np.array([[-1e-300]]), np.array([1.0])
    assert cv.cloud_to_belief(cv.belief_to_cloud(One(), 0, precision="float64"), fm.CLASSES).poses[0, 0] == 0.0

"""avr_interfaces.payloads: the JSON payloads of std_msgs/String topics, their one decoder and field reader."""
from __future__ import annotations

import json

import numpy as np
import pytest
from std_msgs.msg import String

from avr_interfaces import conversions as cv
from avr_interfaces import frames
from avr_interfaces.conversions import ConversionError
from avr_interfaces.payloads import Fields, dump

STAMP = 1_234_567_890_123


def test_reset_request_round_trip_and_errors():
    req = cv.ResetRequest("cup_b", np.array([120.0, 30.0]), 7, cv.make_header(STAMP))
    back = cv.ResetRequest.from_msg(req.to_msg())
    assert back.object == "cup_b" and back.pose_deg.tolist() == [120.0, 30.0] and back.seed == 7
    assert cv.stamp_to_ns(back.header) == STAMP
    minimal = cv.ResetRequest.from_msg(String(data='{"object": "cup_a", "pose_deg": [10]}'))
    assert minimal.seed is None and minimal.pose_deg.tolist() == [10.0] and minimal.image_readers == 0
    counted = cv.ResetRequest("cup_b", np.array([120.0, 30.0]), 7, cv.make_header(STAMP), image_readers=3)
    assert cv.ResetRequest.from_msg(counted.to_msg()).image_readers == 3
    with pytest.raises(ConversionError, match="image_readers"):
        cv.ResetRequest("a", np.array([1.0]), image_readers=-1).to_msg()
    for payload, field in [("not json", "data"), ("[1]", "data"), ('{"pose_deg": [1]}', "object"),
                           ('{"object": "a", "pose_deg": [1], "image_readers": -2}', "image_readers"),
                           ('{"object": "a", "pose_deg": [1], "image_readers": "3"}', "image_readers"),
                           ('{"object": "a", "pose_deg": [1, 2, 3]}', "pose_deg"),
                           ('{"object": "a", "pose_deg": ["x"]}', "pose_deg"),
                           ('{"object": "a", "pose_deg": [1], "seed": -1}', "seed"),
                           ('{"object": "a", "pose_deg": [1], "seed": 1.5}', "seed")]:
        with pytest.raises(ConversionError) as e:
            cv.ResetRequest.from_msg(String(data=payload))
        assert e.value.field == field, payload
    with pytest.raises(ConversionError, match="pose_deg"):
        cv.ResetRequest("a", np.array([np.nan])).to_msg()


def test_status_verdict_decision_episode_error_round_trips():
    h = cv.make_header(STAMP, frames.OBJECT)
    s = cv.Status.from_msg(cv.Status("error", "unknown object 'x': use cup_a", h, {"request": 3}).to_msg())
    assert s.level == "error" and s.extra == {"request": 3} and cv.stamp_to_ns(s.header) == STAMP
    v = cv.Verdict.from_msg(cv.Verdict(True, "certainty", "cup_a", 0, 0.93, 4, h).to_msg())
    assert v.done and v.reason == "certainty" and v.certainty == 0.93 and v.t == 4
    d = cv.Decision.from_msg(cv.Decision(2, "cup_a", 0, 0.95, 3, "t_max", np.array([10.0]), "cup_a", 4.5,
                                         h).to_msg())
    assert d.views == 3 and d.pose_deg.tolist() == [10.0] and d.pose_error_deg == 4.5 and d.true_class == "cup_a"
    e = cv.EpisodeStart.from_msg(cv.EpisodeStart(1, 42, "train", h).to_msg())
    assert (e.episode, e.seed, e.mode) == (1, 42, "train")
    n = cv.NodeError.from_msg(cv.NodeError("feature_extractor", "bad image", h).to_msg())
    assert n.node == "feature_extractor" and cv.stamp_to_ns(n.header) == STAMP


def test_travel_report_round_trip_and_errors():
    h = cv.make_header(STAMP)
    t = cv.TravelReport.from_msg(cv.TravelReport(1.25, 0.5, h).to_msg())
    assert (t.joint_rad, t.duration_s, cv.stamp_to_ns(t.header)) == (1.25, 0.5, STAMP)
    for bad, field in ((cv.TravelReport(-0.1, 0.5, h), "joint_rad"), (cv.TravelReport(1.0, float("nan"), h), "duration_s")):
        with pytest.raises(ConversionError, match=field):
            bad.to_msg()
    with pytest.raises(ConversionError, match="travel needs 'duration_s'"):
        cv.TravelReport.from_msg(String(data=json.dumps({"header": cv.header_to_dict(h), "joint_rad": 1.0})))


def test_json_payload_errors():
    h = cv.make_header(STAMP)
    with pytest.raises(ConversionError, match="level"):
        cv.Status("warn", "x").to_msg()
    with pytest.raises(ConversionError, match="reason"):
        cv.Verdict(True, "", "a", 0, 0.5, 1, h).to_msg()
    with pytest.raises(ConversionError, match="certainty"):
        cv.Verdict(False, "", "a", 0, 1.5, 1, h).to_msg()
    with pytest.raises(ConversionError, match="views"):
        cv.Decision(0, "a", 0, 0.9, 0, "certainty").to_msg()
    with pytest.raises(ConversionError, match="mode"):
        cv.EpisodeStart(0, 1, "play").to_msg()
    with pytest.raises(ConversionError) as e:
        cv.Verdict.from_msg(String(data='{"done": "yes"}'))
    assert e.value.field == "done"
    with pytest.raises(ConversionError, match="certainty.*finite|NaN"):
        cv.Decision.from_msg(String(data='{"episode": 0, "class": "a", "class_index": 0, "certainty": NaN, '
                                         '"views": 1, "reason": "certainty", "header": {"stamp": {"sec": 0, '
                                         '"nanosec": 0}}}'))


def test_stamp_of_any_graph_message():
    h = cv.make_header(STAMP)
    assert cv.stamp_of(cv.image_to_msg(np.zeros((2, 2), dtype=np.uint8), h)) == STAMP
    assert cv.stamp_of(cv.Verdict(False, "", "a", 0, 0.5, 1, h).to_msg()) == STAMP
    with pytest.raises(ConversionError, match="header"):
        cv.stamp_of(String(data='{"x": 1}'))
    with pytest.raises(ConversionError, match="header"):
        cv.stamp_of(cv.class_probabilities_to_msg(["a"], [1.0]))



# ------------------------------------------------------------------------------------------ the one field reader
def test_fields_load_refuses_what_is_not_a_json_object():
    for raw, why in [("not json", "must be a JSON object: Expecting value"), ("[1]", "must be a JSON object, got list"),
                     ("null", "must be a JSON object, got NoneType")]:
        with pytest.raises(ConversionError, match=f"data: thing {why}") as e:
            Fields.load(String(data=raw), "thing")
        assert e.value.field == "data"
    assert Fields.load(String(data='{"a": 1}'), "thing").data == {"a": 1}


def test_fields_get_types_defaults_and_bools():
    f = Fields({"n": 3, "b": True, "s": "x", "none": None, "x": 1.5, "nan": float("nan"), "p": [10, 20.5]}, "thing")
    assert f.get("n", int) == 3 and f.get("b", bool) is True and f.get("s", str) == "x"
    assert f.get("none", int, None) is None and f.get("absent", str, "d") == "d"
    with pytest.raises(ConversionError, match="absent: thing needs 'absent'"):
        f.get("absent", int)
    with pytest.raises(ConversionError, match="none: thing needs 'none'"):
        f.get("none", int)  # JSON null counts as absent
    with pytest.raises(ConversionError, match=r"b: thing 'b' has the wrong type: got True"):
        f.get("b", int)  # a bool is no int
    with pytest.raises(ConversionError, match=r"b: thing 'b' has the wrong type"):
        f.number("b")
    assert f.number("n") == 3.0 and isinstance(f.number("n"), float) and f.number("absent", None) is None
    with pytest.raises(ConversionError, match="nan: thing 'nan' must be finite, got nan"):
        f.number("nan")
    assert f.pose("p").tolist() == [10.0, 20.5] and f.pose("absent", None) is None
    with pytest.raises(ConversionError, match=r"s: thing 's' has the wrong type"):
        f.pose("s")
    with pytest.raises(ConversionError, match=r"thing 'q' must be a list of 1 or 2 numbers \(degrees\)"):
        Fields({"q": [1, 2, 3]}, "thing").pose("q")
    with pytest.raises(ConversionError, match=r"q: must be finite"):
        Fields({"q": [float("inf")]}, "thing").pose("q")


def test_fields_headers_required_and_optional():
    h = cv.header_to_dict(cv.make_header(STAMP, frames.OBJECT))
    assert cv.stamp_to_ns(Fields({"header": h}, "thing").header()) == STAMP
    assert cv.stamp_to_ns(Fields({}, "thing").optional_header()) == 0
    with pytest.raises(ConversionError, match="header: thing needs 'header'"):
        Fields({}, "thing").header()
    with pytest.raises(ConversionError, match="header: expected"):
        Fields({"header": None}, "thing").optional_header()  # present but null: refused, not defaulted


def test_dump_is_sorted_and_refuses_nan():
    assert dump({"b": 1, "a": [0.5]}).data == '{"a": [0.5], "b": 1}'
    with pytest.raises(ConversionError, match=r"data: cannot encode as JSON \(NaN or inf\?\)"):
        dump({"a": float("nan")})
    with pytest.raises(ConversionError, match="data: cannot encode"):
        cv.Status("info", "x", extra={"v": float("inf")}).to_msg()


def test_payloads_round_trip_numpy_values():
    req = cv.ResetRequest.from_msg(cv.ResetRequest("a", [5.0], np.int64(3)).to_msg())
    assert req.seed == 3 and isinstance(req.pose_deg, np.ndarray)


@pytest.mark.parametrize("data, words", [
    ("{\"a\": " + "9" * 5000 + "}", "must be a JSON object"),  # int conversion limit: ValueError, not JSONDecodeError
    ("[" * 100_000 + "]" * 100_000, "nested too deeply"),  # RecursionError
    ("\"" + "x" * 1_000_001 + "\"", "at most"),
])
def test_hostile_json_is_a_conversion_error_naming_data(data, words):
    """One message must not crash a node: every JSON failure is a ConversionError on 'data' (issue 20, case 1)."""
    from std_msgs.msg import String

    with pytest.raises(cv.ConversionError, match=words) as err:
        cv.EpisodeStart.from_msg(String(data=data))
    assert err.value.field == "data"

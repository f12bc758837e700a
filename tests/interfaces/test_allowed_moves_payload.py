"""avr/allowed_moves: the topic in the contract table and the AllowedMoves payload, both directions."""
from __future__ import annotations

import json

import pytest
from std_msgs.msg import String

from avr_interfaces import conversions as cv
from avr_interfaces import qos, topics


def test_the_topic_is_a_reliable_step_topic_before_the_image():
    t = topics.topic("allowed_moves")
    assert t is topics.ALLOWED_MOVES and t.name == "avr/allowed_moves" and t.type_name == "std_msgs/msg/String"
    assert t.qos is qos.LOCKSTEP and "viewpoint_policy" in t.subscribers
    assert {"simulator", "viewpoint_driver"} <= set(t.publishers)
    assert t in topics.TOPICS


def test_allowed_moves_round_trip_with_the_capture_stamp():
    two = cv.AllowedMoves([(-180.0, -150.0), (120.0, 180.0)], (-10.0, 20.0), cv.make_header(12_345))
    back = cv.AllowedMoves.from_msg(two.to_msg())
    assert back.azimuth_deg == [(-180.0, -150.0), (120.0, 180.0)] and back.elevation_deg == (-10.0, 20.0)
    assert cv.stamp_to_ns(back.header) == 12_345 and cv.stamp_of(two.to_msg()) == 12_345
    one = cv.AllowedMoves.from_dict({"azimuth_deg": [[-45, 45]], "elevation_deg": None}, cv.make_header(7))
    assert json.loads(one.to_msg().data)["elevation_deg"] is None
    assert cv.AllowedMoves.from_msg(one.to_msg()).to_dict() == {"azimuth_deg": [[-45.0, 45.0]], "elevation_deg": None}


@pytest.mark.parametrize("data, field", [
    ('{"header": {"stamp": {"sec": 0, "nanosec": 1}}, "azimuth_deg": []}', "azimuth_deg"),
    ('{"header": {"stamp": {"sec": 0, "nanosec": 1}}, "azimuth_deg": [[0, 200]]}', "azimuth_deg"),
    ('{"header": {"stamp": {"sec": 0, "nanosec": 1}}, "azimuth_deg": [[10, 0]]}', "azimuth_deg"),
    ('{"header": {"stamp": {"sec": 0, "nanosec": 1}}, "azimuth_deg": [["a", 0]]}', "azimuth_deg"),
    ('{"header": {"stamp": {"sec": 0, "nanosec": 1}}, "azimuth_deg": [[0, 1]], "elevation_deg": [5]}', "elevation_deg"),
    ('{"azimuth_deg": [[0, 1]]}', "header"),
    ('[1, 2]', "data"),
])
def test_a_bad_payload_names_its_field(data, field):
    with pytest.raises(cv.ConversionError) as err:
        cv.AllowedMoves.from_msg(String(data=data))
    assert err.value.field == field, str(err.value)

"""``feature_extractor``: camera image -> observed features (core ``features``), same header.

Subscribes ``avr/image``; publishes ``avr/features`` (and ``avr/errors`` when an image cannot be used).
"""
from __future__ import annotations

from typing import Any

from rclpy.node import Node
from sensor_msgs.msg import Image

from avr_interfaces import conversions as cv
from avr_interfaces import topics

from . import components
from .common import ErrorReporter, StampBook, declare, describe, precision_param, run_single, scenario_param


class FeatureExtractorNode(Node):
    def __init__(self, parts: components.Components | None = None, **node_kwargs: Any) -> None:
        super().__init__("feature_extractor", **node_kwargs)
        self.params = declare(self, [scenario_param(), precision_param()])
        self.parts = parts if parts is not None else components.load(self.params["scenario"])
        self.errors = ErrorReporter(self)
        self.seen = StampBook()
        self.pub = topics.create_publisher(self, topics.FEATURES)
        self.sub = topics.create_subscription(self, topics.IMAGE, self.on_image)

    def on_image(self, msg: Image) -> None:
        if not self.seen.first_time(cv.stamp_to_ns(msg.header)):
            self.errors.drop("duplicate", f"duplicate image for stamp {cv.stamp_to_ns(msg.header)} ignored")
            return
        try:
            image = cv.msg_to_image(msg)
            observed = self.parts.extractor.observe(image)
            out = cv.features_to_msg(observed, msg.header, precision=self.params["wire_precision"])
        except Exception as err:  # bad input (ConversionError, the core's ValueErrors) or anything unforeseen
            self.errors.report(msg.header, f"cannot extract features from the image: {describe(err)}")
            return
        self.pub.publish(out)


def main(args: list[str] | None = None) -> None:
    run_single(FeatureExtractorNode, args)


if __name__ == "__main__":
    main()

"""``feature_extractor``: camera image -> observed features (core ``features``), same header.

Subscribes ``avr/image`` (and ``avr/episode``: the images of an episode it refuses are dropped); publishes
``avr/features`` in the image's (camera optical) frame, and ``avr/errors`` when an image cannot be used.
"""
from __future__ import annotations

from sensor_msgs.msg import Image

from avr_interfaces import conversions as cv
from avr_interfaces import topics

from .base import RecognitionNode
from .common import describe, precision_param, run_single


class FeatureExtractorNode(RecognitionNode):
    role = "feature_extractor"
    extra_params = (precision_param(),)
    announced_params = ("wire_precision",)

    def setup(self) -> None:
        self.pub = topics.create_publisher(self, topics.FEATURES)
        self.sub = topics.create_subscription(self, topics.IMAGE, self.on_image)

    def on_image(self, msg: Image) -> None:
        stamp = cv.stamp_to_ns(msg.header)
        if self.refused(stamp):
            return
        if not self.seen.first_time(stamp):
            self.errors.drop("duplicate", f"duplicate image for stamp {stamp} ignored")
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

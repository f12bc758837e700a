"""``feature_extractor``: camera image -> observed features (core ``features``), same header.

Subscribes ``avr/image`` (and ``avr/episode``: the images of an episode it refuses are dropped); publishes
``avr/features`` in the image's (camera optical) frame, and ``avr/errors`` when an image cannot be used.
"""
from __future__ import annotations

from sensor_msgs.msg import Image

from avr_interfaces import conversions as cv
from avr_interfaces import topics

from .base import RecognitionNode
from .common import precision_param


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
        out = self.attempt(msg.header, "extract features from the image", lambda: cv.features_to_msg(
            self.parts.extractor.observe(cv.msg_to_image(msg)), msg.header, precision=self.params["wire_precision"]))
        if out is not None:
            self.pub.publish(out)  # in the image's frame (camera optical), with its stamp


main = FeatureExtractorNode.main  # the entry point (setup.py)

if __name__ == "__main__":
    main()

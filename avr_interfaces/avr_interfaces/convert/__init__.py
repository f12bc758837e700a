"""Core values <-> standard messages, one module per message family (all re-exported by ``conversions``).

- :mod:`.checks`: :class:`ConversionError` and the checks every family shares (finite values, class names,
  pose vectors, precisions, sums to one);
- :mod:`.stamps`: ``builtin_interfaces/Time`` / ``std_msgs/Header`` and integer nanoseconds;
- :mod:`.image`: camera images as ``sensor_msgs/Image`` (mono8, rgb8, bgr8);
- :mod:`.features`: feature vectors and wavelet blocks as ``sensor_msgs/Image`` (32FC1/2, 64FC1/2);
- :mod:`.geometry`: moves (``Vector3Stamped``) and viewpoints as camera poses (``PoseStamped``);
- :mod:`.joints`: arm joint positions (``sensor_msgs/JointState``);
- :mod:`.belief`: the particle set as ``sensor_msgs/PointCloud2`` and :class:`~.belief.BeliefData`;
- :mod:`.classes`: p(class) as ``std_msgs/Float32MultiArray``.
- :mod:`.allowed_moves`: the allowed moves of a capture (``avr/allowed_moves``, JSON in ``std_msgs/String``).

The JSON payloads carried in ``std_msgs/String`` are in :mod:`avr_interfaces.payloads`.
"""

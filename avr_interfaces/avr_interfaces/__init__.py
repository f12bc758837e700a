"""avr_interfaces: the graph contract of avr.

- :mod:`avr_interfaces.topics`: every topic name, message type, QoS, publisher/subscribers and meaning;
- :mod:`avr_interfaces.qos`: the QoS profiles (``LOCKSTEP``, ``LATCHED``);
- :mod:`avr_interfaces.frames`: the coordinate frames;
- :mod:`avr_interfaces.conversions`: core values <-> messages, validated (``ConversionError``): the facade
  every node imports, re-exporting :mod:`avr_interfaces.convert` (one module per message family) and
  :mod:`avr_interfaces.payloads` (the JSON payloads of std_msgs/String topics).

This package never imports ``avr_nodes`` (``avr_nodes`` depends on it). See ``docs/graph.md`` for the node graph.
"""

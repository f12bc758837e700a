"""avr_interfaces: the graph contract of avr.

- :mod:`avr_interfaces.topics`: every topic name, message type, QoS, publisher/subscribers and meaning;
- :mod:`avr_interfaces.qos`: the QoS profiles (``LOCKSTEP``, ``LATCHED``);
- :mod:`avr_interfaces.frames`: the coordinate frames;
- :mod:`avr_interfaces.conversions`: core values <-> messages, validated (``ConversionError``).

See ``docs/graph.md`` for the node graph.
"""

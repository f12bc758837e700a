"""Shared test support (no tests here): the ROS test environment, synthetic views, node and probe harnesses."""

#!/usr/bin/env python3
"""Write requirements/lock.txt from the current venv: every distribution pip installed, pinned.

The ROS 2 wheels embed egg-info distributions of their own (rclpy, std_msgs, rosidl_*, ...): those
are not packages on the index, so pinning them would make the lock uninstallable. Only
distributions with an INSTALLER record (what pip installed) are pinned. Run with the venv's python.
"""
from __future__ import annotations

import importlib.metadata as md
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SKIP = {"pip", "wheel"}

pins = {}
for dist in md.distributions():
    name = dist.metadata["Name"]
    if name and name.lower() not in SKIP and dist.read_text("INSTALLER") is not None:
        pins[name.lower()] = f"{name}=={dist.version}"
out = ROOT / "requirements" / "lock.txt"
out.write_text("".join(line + "\n" for _, line in sorted(pins.items())))
print(f"wrote {out} ({len(pins)} pins)")

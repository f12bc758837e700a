"""What owning a pybullet client means for the simulator and the model-view renderer. ROS-free.

A :class:`PybulletClientOwner` disconnects its DIRECT client on ``close()``, on leaving a ``with`` block and
(best effort) when it is garbage collected; ``close()`` is the contract, and closing twice is harmless.
"""
from __future__ import annotations

from typing import Self

import pybullet as p


class PybulletClientOwner:
    """A mixin for classes that keep their pybullet client id in ``self.client`` (-1 once closed)."""

    client: int

    def close(self) -> None:
        client = getattr(self, "client", None)  # None: the constructor failed before connecting
        if client is not None and client >= 0:
            try:
                p.disconnect(client)
            except p.error:
                pass
            self.client = -1

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # best effort; close() is the contract
        try:
            self.close()
        except Exception:
            pass

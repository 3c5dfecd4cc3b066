"""A CAN link inside one process that delivers each frame synchronously, for the lock-step bench.

python-can's `virtual` bus hands frames to other threads' queues, so an SDO exchange or a TPDO completes
whenever the scheduler runs the receiving thread: fine against wall time, but under a simulated clock that
only moves when the host waits, every frame must have been handled before time moves on. A LoopbackBus
pair calls the other side's canopen Network from inside `send`, so an SDO request is answered (and a TPDO
decoded) before `send` returns. Everything above the bus (canopen, CanOpenJointBus, the emulated drives'
object dictionaries) is the same code as on a real or virtual bus.
"""

from __future__ import annotations

import time

import can
import canopen


class LoopbackBus(can.BusABC):
    """One end of the link; `connect(a, b)` joins two ends' networks."""

    def __init__(self, channel: str, **kwargs: object) -> None:
        self.channel_info = f"loopback:{channel}"
        self.peer: canopen.Network | None = None  # the network on the other end
        self.sent = 0
        super().__init__(channel=channel, **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent += 1
        if self.peer is not None:  # nobody on the other end yet: the frame is lost, as on an open bus
            self.peer.notify(msg.arbitration_id, bytes(msg.data), msg.timestamp or 0.0)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        """Nothing is ever queued (frames are delivered in send): a Notifier polling here just idles."""
        time.sleep(0.05 if timeout is None else min(timeout, 0.05))
        return None, False


def connect(a: canopen.Network, b: canopen.Network) -> None:
    """Deliver what either network sends to the other."""
    if not (isinstance(a.bus, LoopbackBus) and isinstance(b.bus, LoopbackBus)):
        raise TypeError("both networks must sit on a LoopbackBus")
    a.bus.peer, b.bus.peer = b, a

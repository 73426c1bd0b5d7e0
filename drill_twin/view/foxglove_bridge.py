"""The Foxglove WebSocket server of the view (foxglove-sdk; no rclpy here).

One channel per ROS topic, named as on the graph (``/rig1/dmm/bit_speed``), message
encoding ``cdr`` (the ROS 2 bytes as received, untouched), schema ``ros2msg`` (the
message definition text, from rosbags' Kilted typestore, as rosbag2 writes it in MCAP),
so the Foxglove app's Plot, Raw Messages and Diagnostics panels decode it as they do a
ROS 2 bag.

Protocol: the foxglove-sdk server speaks the Foxglove WebSocket protocol (serverInfo,
advertise, subscribe, binary messageData) under its current subprotocol name
``foxglove.sdk.v1``; it is the ``foxglove.websocket.v1`` message set renamed. A client
that offers only the old name is refused at the handshake (HTTP 400): current Foxglove
apps offer the new one.

Read-only: the server advertises no capability (no client publishing, no services, no
parameters), so a client can only watch.
"""

from __future__ import annotations

import threading
from typing import Any

from ..errors import DrillTwinError
from ..io.mcapwrite import msgdef_for

__all__ = ["FoxgloveBridge", "SUBPROTOCOL"]

SUBPROTOCOL = "foxglove.sdk.v1"


class FoxgloveBridge:
    """A Foxglove WebSocket server on ``host:port`` (0: any free port) with one channel per topic."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, name: str = "drill_twin view",
                 max_rate_hz: float = 200.0, burst: int = 50) -> None:
        try:
            import foxglove
        except ImportError as err:  # pragma: no cover - pinned in requirements.txt
            raise DrillTwinError("the Foxglove server needs the foxglove-sdk package: "
                                 "pip install -c constraints.txt foxglove-sdk") from err
        self._fg = foxglove
        foxglove.set_log_level("WARN")
        self._ctx = foxglove.Context()
        self._channels: dict[str, Any] = {}
        self._lock = threading.Lock()
        if max_rate_hz < 0 or burst < 1:
            raise DrillTwinError(f"max_rate_hz must be >= 0 (0: no cap), got {max_rate_hz}; burst >= 1, got {burst}")
        self.max_rate_hz, self.burst = float(max_rate_hz), float(burst)
        self._bucket: dict[str, list[float]] = {}  # topic -> [tokens, last log time ns]
        self.thinned = 0  # messages not forwarded by the rate cap
        self.last_log_ns: dict[str, int] = {}  # topic -> log time of the newest message handed to log()
        try:
            self._server = foxglove.start_server(name=name, host=host, port=int(port), capabilities=[],
                                                 supported_encodings=["cdr"], context=self._ctx)
        except Exception as err:  # the SDK raises its own error type for a port in use
            raise DrillTwinError(f"cannot start the Foxglove WebSocket server on {host}:{port}: {err} "
                                 f"(choose another --foxglove-port)") from err
        self.host = host

    @property
    def port(self) -> int:
        return int(self._server.port)

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def add_topic(self, topic: str, msgtype: str) -> bool:
        """Advertise ``topic`` (a ROS 2 type name); False (not advertised) for a type without a definition."""
        with self._lock:
            if topic in self._channels:
                return True
            try:
                text, _ = msgdef_for(msgtype)
            except DrillTwinError:
                return False
            schema = self._fg.Schema(name=msgtype, encoding="ros2msg", data=text.encode())
            self._channels[topic] = self._fg.Channel(topic, schema=schema, message_encoding="cdr",
                                                     context=self._ctx)
            return True

    def topics(self) -> list[str]:
        with self._lock:
            return sorted(self._channels)

    def wants(self, topic: str) -> bool:
        """Whether a client is subscribed to ``topic`` now."""
        ch = self._channels.get(topic)
        return ch is not None and ch.has_sinks()

    def log(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Forward one message (CDR bytes as received) to the subscribed clients.

        Rate cap (a token bucket per topic, ``max_rate_hz`` a second, bursts of ``burst``):
        a twin at real time (50 and 100 Hz streams, catch-up bursts of a few samples) is
        forwarded whole; a lock-step twin running many times faster than real time is
        thinned evenly to about ``max_rate_hz`` per topic, as no screen shows more.
        """
        ch = self._channels.get(topic)
        if ch is None or not ch.has_sinks():
            return
        self.last_log_ns[topic] = log_time_ns
        if self.max_rate_hz > 0:
            b = self._bucket.get(topic)
            if b is None:
                b = self._bucket[topic] = [self.burst, float(log_time_ns)]
            b[0] = min(self.burst, b[0] + (log_time_ns - b[1]) * 1e-9 * self.max_rate_hz)
            b[1] = float(log_time_ns)
            if b[0] < 1.0:
                self.thinned += 1
                return
            b[0] -= 1.0
        ch.log(bytes(data), log_time=log_time_ns)

    def stop(self) -> None:
        self._server.stop()

"""A minimal client of Foxglove's WebSocket protocol (foxglove.sdk.v1, formerly
foxglove.websocket.v1): it reads a server's channel advertisements, subscribes to every channel
and decodes the CDR messages with mcap-ros2-support from the advertised ros2msg schemas. The
tests and ``make bench`` (the live view's latency, from another process) use it:

    python -m continuum_drake.tools.foxglove_probe ws://127.0.0.1:8765 --seconds 10 --out f.json
"""

import argparse
import json
import struct
import time
from typing import Any, Optional

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
"""The protocol's names, newest first (foxglove-sdk serves foxglove.sdk.v1)."""


def receive(url: str, seconds: float, wanted: int = 1) -> tuple[dict, dict]:
    """({topic: channel advertisement}, {topic: [(log time [ns], receipt wall time [ns],
    decoded message)]}) of ``seconds`` of listening to ``url``, or until every channel has
    ``wanted`` messages (0: listen the whole time). The messages are decoded after listening,
    so the receipt times measure the link, not this client's decoding."""
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory
    from websockets.sync.client import connect

    factory = DecoderFactory()
    channels, decoders, by_subscription, raw = {}, {}, {}, {}
    with connect(url, subprotocols=SUBPROTOCOLS, open_timeout=10) as socket:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            try:
                frame = socket.recv(timeout=max(0.01, deadline - time.monotonic()))
            except TimeoutError:
                break
            now = time.time_ns()
            if isinstance(frame, str):
                message = json.loads(frame)
                if message.get("op") != "advertise":
                    continue
                subscriptions = []
                for channel in message["channels"]:
                    cid = channel["id"]
                    channels[channel["topic"]] = channel
                    schema = Schema(
                        id=cid,
                        name=channel["schemaName"],
                        encoding=channel.get("schemaEncoding", "ros2msg"),
                        data=channel["schema"].encode(),
                    )
                    decoders[cid] = factory.decoder_for(channel["encoding"], schema)
                    by_subscription[cid] = channel
                    subscriptions.append({"id": cid, "channelId": cid})
                socket.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
                continue
            if frame[0] != 0x01:  # message data
                continue
            subscription, log_time = struct.unpack_from("<IQ", frame, 1)
            topic = by_subscription[subscription]["topic"]
            raw.setdefault(topic, []).append((log_time, now, subscription, frame[13:]))
            if wanted and channels and all(len(raw.get(t, [])) >= wanted for t in channels):
                break
    received = {
        topic: [(log, now, decoders[sub](data)) for log, now, sub, data in frames]
        for topic, frames in raw.items()
    }
    return channels, received


def free_port() -> int:
    """A TCP port on loopback that nothing listens on now."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def receive_when_up(url: str, seconds: float, wanted: int, process: Any) -> tuple[dict, dict]:
    """``receive`` once the server of ``process`` (a ``subprocess.Popen``) accepts, trying for
    up to ``seconds``."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and process.poll() is None:
        try:
            return receive(url, seconds=max(1.0, deadline - time.monotonic()), wanted=wanted)
        except OSError:
            time.sleep(0.5)  # still starting
    return {}, {}


def main(argv: Optional[list[str]] = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("url")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--out", required=True, help="JSON: per topic, log and receipt times")
    args = parser.parse_args(argv)
    channels, received = receive(args.url, args.seconds, wanted=0)
    times = {t: [[log, now] for log, now, _ in messages] for t, messages in received.items()}
    with open(args.out, "w") as stream:
        json.dump({"topics": sorted(channels), "times": times}, stream)


if __name__ == "__main__":
    main()

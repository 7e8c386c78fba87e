"""Two independent readers of a rosbag2 folder for the tests: rosbags (its rosbag2 reader and
type system) and mcap with mcap-ros2-support (file by file)."""

import glob
import os
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader


def read_with_rosbags(directory):
    """{topic: [(log time, message)]} and {topic: type} by rosbags."""
    out, types = {}, {}
    with AnyReader([Path(directory)]) as reader:
        for connection in reader.connections:
            types[connection.topic] = connection.msgtype
        for connection, t, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            out.setdefault(connection.topic, []).append((t, message))
    return out, types


def read_with_mcap(directory):
    """{topic: [(log time, message)]} and {topic: schema name} by mcap, file by file."""
    out, types = {}, {}
    for path in sorted(glob.glob(os.path.join(directory, "*.mcap"))):
        with open(path, "rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for schema, channel, message, decoded in reader.iter_decoded_messages():
                types[channel.topic] = schema.name
                out.setdefault(channel.topic, []).append((message.log_time, decoded))
    return out, types

#!/usr/bin/env python3
"""Reads a results bag with the Python `rosbags` package and prints its messages as JSON.

A third-party check that our bag is a valid rosbag2: AnyReader opens the directory, builds its
types only from the `ros2msg` schema embedded in the bag (no type store of ours is given), and
decodes every message.

Usage: read_results_bag.py BAG_DIR   (prints one JSON document on stdout)
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from rosbags.highlevel import AnyReader


def plain(value: object) -> object:
    """Decoded message -> JSON-able data; NaN becomes null (JSON has no NaN)."""
    if isinstance(value, float):
        return None if math.isnan(value) else value
    if isinstance(value, (int, str, bool)) or value is None:
        return value
    if hasattr(value, 'tolist'):
        return plain(value.tolist())
    if isinstance(value, (list, tuple)):
        return [plain(item) for item in value]
    fields = getattr(value, '__dataclass_fields__', None)
    if fields is not None:
        return {name: plain(getattr(value, name)) for name in fields}
    raise TypeError(f'cannot convert {type(value).__name__}')


def main() -> None:
    bag = Path(sys.argv[1])
    out = {'connections': [], 'messages': []}
    with AnyReader([bag]) as reader:
        for connection in reader.connections:
            out['connections'].append(
                {
                    'topic': connection.topic,
                    'msgtype': connection.msgtype,
                    'msgcount': connection.msgcount,
                }
            )
        for connection, timestamp, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            out['messages'].append(
                {'topic': connection.topic, 'timestamp': timestamp, 'message': plain(message)}
            )
    json.dump(out, sys.stdout)


if __name__ == '__main__':
    main()

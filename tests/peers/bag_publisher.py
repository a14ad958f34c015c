"""rclpy peer that plays a rosbag2 into a running `fiber-ends node`, like `ros2 bag play`.

The bag is read with the `rosbags` package (not with our reader); every message of the image
topic is published with its recorded payload (deserialized by rclpy from the stored CDR) and the
next one is sent once the node's FiberEndpoints for it has arrived, so no frame is dropped.
Prints one JSON line per result ({"event": "result", "stamp": [sec, nanosec], "fibers": ...})
and exits 0 when every frame got its result, 1 on timeout.

Usage: bag_publisher.py BAG --topic /camera/image_raw [--timeout S]
"""

import argparse
import json
import math
import sys
import time
from pathlib import Path

import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import CompressedImage, Image

from fiber_ends_msgs.msg import FiberEndpoints


def emit(**fields):
    print(json.dumps(fields), flush=True)


def number(x):
    return None if isinstance(x, float) and math.isnan(x) else x


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("bag", type=Path)
    parser.add_argument("--topic", default="/camera/image_raw")
    parser.add_argument("--timeout", type=float, default=60.0)
    args = parser.parse_args()

    frames = []
    with AnyReader([args.bag]) as reader:
        connections = [c for c in reader.connections if c.topic == args.topic]
        if not connections:
            emit(event="error", reason=f"no topic {args.topic} in {args.bag}")
            return 1
        msgtype = connections[0].msgtype
        for _, timestamp, raw in reader.messages(connections=connections):
            frames.append((timestamp, bytes(raw)))
    ros_type = CompressedImage if msgtype.endswith("CompressedImage") else Image

    rclpy.init()
    node = rclpy.create_node("bag_publisher")
    publisher = node.create_publisher(
        ros_type,
        args.topic,
        QoSProfile(
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
            history=HistoryPolicy.KEEP_LAST,
            depth=10,
        ),
    )
    results = []
    node.create_subscription(
        FiberEndpoints,
        "/fiber_ends/endpoints",
        results.append,
        QoSProfile(
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
            history=HistoryPolicy.KEEP_LAST,
            depth=10,
        ),
    )
    deadline = time.monotonic() + args.timeout
    for timestamp, raw in frames:
        message = deserialize_message(raw, ros_type)
        stamp = (message.header.stamp.sec, message.header.stamp.nanosec)
        got = None
        next_send = 0.0
        while got is None:
            if time.monotonic() > deadline:
                emit(event="timeout", stamp=list(stamp))
                return 1
            # Resent until answered: the first copies may go out before discovery completes.
            if time.monotonic() >= next_send:
                publisher.publish(message)
                next_send = time.monotonic() + 1.0
            rclpy.spin_once(node, timeout_sec=0.05)
            for result in results:
                if (result.header.stamp.sec, result.header.stamp.nanosec) == stamp:
                    got = result
        emit(
            event="result",
            bag_time_ns=timestamp,
            stamp=list(stamp),
            fibers=[
                {
                    "id": f.id,
                    "end_count": f.end_count,
                    "ends_px": [[number(p.x), number(p.y)] for p in f.ends_px],
                }
                for f in got.fibers
            ],
        )
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())

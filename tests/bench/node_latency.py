"""Latency benchmark of `fiber-ends node` (run through node_latency.sh).

Publishes 1600x1200 mono8 frames at a fixed rate and records, for every frame,
the time from publish to the FiberEndpoints with the same stamp arriving at
this (rclpy) subscriber. Prints a JSON summary: p50/p90/p99/max latency in ms,
frames published, answered, dropped (never answered), and the node's own drop
counter.
"""

import argparse
import json
import statistics
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image

from fiber_ends_msgs.msg import FiberEndpoints


def percentile(sorted_values, q):
    if not sorted_values:
        return None
    k = min(len(sorted_values) - 1, max(0, round(q / 100.0 * (len(sorted_values) - 1))))
    return sorted_values[k]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--image", required=True, help="raw mono8 bytes, width*height of them")
    p.add_argument("--width", type=int, default=1600)
    p.add_argument("--height", type=int, default=1200)
    p.add_argument("--frames", type=int, default=300)
    p.add_argument("--fps", type=float, default=15.0)
    p.add_argument("--qos", choices=["reliable", "best_effort"], default="best_effort")
    p.add_argument("--warmup", type=float, default=3.0, help="seconds to wait for discovery")
    args = p.parse_args()

    rclpy.init()
    node = Node("fiber_ends_latency_bench")
    image_qos = QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE if args.qos == "reliable" else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST, depth=1)
    result_qos = QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
        history=HistoryPolicy.KEEP_LAST, depth=1)
    pub = node.create_publisher(Image, "/camera/image_raw", image_qos)

    published = {}  # stamp sec -> monotonic publish time
    answered = {}   # stamp sec -> latency seconds
    processing = {}
    node_dropped = [0]

    def on_result(msg):
        now = time.monotonic()
        sec = msg.header.stamp.sec
        if sec in published and sec not in answered:
            answered[sec] = now - published[sec]
            processing[sec] = msg.processing_time.sec + msg.processing_time.nanosec * 1e-9
            node_dropped[0] = msg.frames_dropped

    node.create_subscription(FiberEndpoints, "/fiber_ends/endpoints", on_result, result_qos)

    # Wait for the node's subscription, then let discovery settle.
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    if pub.get_subscription_count() == 0:
        print(json.dumps({"error": "the node's image subscription never appeared"}))
        return 1
    end = time.monotonic() + args.warmup
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)

    msg = Image()
    msg.width, msg.height, msg.encoding, msg.step = args.width, args.height, "mono8", args.width
    msg.header.frame_id = "camera"
    with open(args.image, "rb") as f:
        msg.data = f.read()

    period = 1.0 / args.fps
    start = time.monotonic()
    late_publishes = 0
    for i in range(args.frames):
        due = start + i * period
        while True:
            remaining = due - time.monotonic()
            if remaining <= 0:
                break
            rclpy.spin_once(node, timeout_sec=min(remaining, 0.005))
        if time.monotonic() - due > period / 2:
            late_publishes += 1
        msg.header.stamp.sec = 100000 + i
        msg.header.stamp.nanosec = 0
        published[100000 + i] = time.monotonic()
        pub.publish(msg)
        rclpy.spin_once(node, timeout_sec=0)
    elapsed = time.monotonic() - start
    # Drain: results still coming in, until none arrived for 15 s (60 s at most).
    end = time.monotonic() + 60.0
    last_count, last_change = len(answered), time.monotonic()
    while time.monotonic() < end and time.monotonic() - last_change < 15.0:
        rclpy.spin_once(node, timeout_sec=0.05)
        if len(answered) != last_count:
            last_count, last_change = len(answered), time.monotonic()

    lat = sorted(v * 1000.0 for v in answered.values())
    proc = sorted(v * 1000.0 for v in processing.values())
    summary = {
        "frames_published": len(published),
        "publish_rate_fps": round(len(published) / elapsed, 2),
        "late_publishes": late_publishes,
        "qos": args.qos,
        "answered": len(answered),
        "dropped": len(published) - len(answered),
        "node_frames_dropped": node_dropped[0],
        "latency_ms": {
            "p50": percentile(lat, 50), "p90": percentile(lat, 90),
            "p99": percentile(lat, 99), "max": lat[-1] if lat else None,
            "mean": statistics.fmean(lat) if lat else None,
        },
        "node_processing_ms": {"p50": percentile(proc, 50), "p99": percentile(proc, 99)},
    }
    print(json.dumps(summary, indent=2))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

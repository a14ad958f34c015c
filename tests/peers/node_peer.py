"""rclpy peer of tests/ros_node.rs: talks to a running `fiber-ends node`.

Every subcommand prints JSON lines on stdout ({"event": ...}) and exits 0 when
it got what it waited for, 1 on timeout. Images come as a raw frame file made
by the Rust test: a JSON spec {"width", "height", "encoding", "step",
"is_bigendian", "data_file"} with the pixel bytes in data_file.

  roundtrip SPEC --qos reliable|best_effort [--frames N] [--timeout S]
      publish the image (a new stamp each time, every 0.3 s) until a
      FiberEndpoints with the stamp of a published frame arrives; print it.
  listen [--timeout S]
      subscribe /fiber_ends/endpoints (reliable, transient local) and print
      the first message.
  pixel_to_stage REQUESTS_JSON
      call /fiber_ends/pixel_to_stage with each request of the list; print responses.
  params NODE_NAME
      list, get, set (valid and invalid) through the parameter services.
  malformed SPEC
      publish each malformed frame once, then the good frame until its result arrives.
"""

import argparse
import json
import math
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image
from geometry_msgs.msg import Point

from fiber_ends_msgs.msg import FiberEndpoints
from fiber_ends_msgs.srv import PixelToStage


def emit(**kw):
    print(json.dumps(kw, allow_nan=True), flush=True)


def nan_to_none(x):
    return None if isinstance(x, float) and math.isnan(x) else x


def xyz(v):
    return [nan_to_none(v.x), nan_to_none(v.y), nan_to_none(v.z)]


def endpoints_json(msg):
    return {
        "stamp": [msg.header.stamp.sec, msg.header.stamp.nanosec],
        "frame_id": msg.header.frame_id,
        "image_frame_id": msg.image_frame_id,
        "image_width": msg.image_width,
        "image_height": msg.image_height,
        "frames_received": msg.frames_received,
        "frames_dropped": msg.frames_dropped,
        "fibers": [
            {
                "id": f.id,
                "end_count": f.end_count,
                "flags": f.flags,
                "ends_px": [[nan_to_none(p.x), nan_to_none(p.y), p.z] for p in f.ends_px],
                "ends": [[nan_to_none(p.x), nan_to_none(p.y), nan_to_none(p.z)] for p in f.ends],
                "border_ends": [bool(b) for b in f.border_ends],
                "grasp_points": [
                    {
                        "position": xyz(g.position),
                        "position_px": xyz(g.position_px),
                        "direction": xyz(g.direction),
                        "direction_px": xyz(g.direction_px),
                        "graspable": g.graspable,
                    }
                    for g in f.grasp_points
                ],
                **{name: nan_to_none(getattr(f, name)) for name in (
                    "contour_length_px", "contour_length", "end_to_end_px", "end_to_end",
                    "mean_width_px", "mean_width", "curl_index")},
                "width_profile_px": [float(w) for w in f.width_profile_px],
                "width_profile": [float(w) for w in f.width_profile],
                "kink_count": f.kink_count,
            }
            for f in msg.fibers
        ],
    }


def endpoints_qos():
    return QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
        history=HistoryPolicy.KEEP_LAST,
        depth=1,
    )


def image_qos(kind):
    return QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE if kind == "reliable" else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE,
        history=HistoryPolicy.KEEP_LAST,
        depth=1,
    )


def load_frame(spec_path):
    with open(spec_path) as f:
        spec = json.load(f)
    msg = Image()
    msg.width = spec["width"]
    msg.height = spec["height"]
    msg.encoding = spec["encoding"]
    msg.step = spec["step"]
    msg.is_bigendian = spec.get("is_bigendian", 0)
    msg.header.frame_id = spec.get("frame_id", "camera")
    with open(spec["data_file"], "rb") as f:
        msg.data = f.read()
    return msg


class Collector:
    def __init__(self, node, qos=None):
        self.messages = []
        node.create_subscription(FiberEndpoints, "/fiber_ends/endpoints",
                                 self.messages.append, qos or endpoints_qos())


def spin_until(node, done, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        if done():
            return True
    return False


def roundtrip(node, args):
    if args.compressed:
        from sensor_msgs.msg import CompressedImage

        frame = CompressedImage()
        frame.format = args.compressed_format
        with open(args.spec, "rb") as f:
            frame.data = f.read()
        frame.header.frame_id = "camera"
        pub = node.create_publisher(CompressedImage, args.topic + "/compressed", image_qos(args.qos))
    else:
        frame = load_frame(args.spec)
        pub = node.create_publisher(Image, args.topic, image_qos(args.qos))
    results = Collector(node)
    debug_images = []
    if args.debug_image:
        node.create_subscription(Image, "/fiber_ends/debug_image", debug_images.append,
                                 image_qos("reliable"))
    sent = set()
    deadline = time.monotonic() + args.timeout
    seq = 0
    next_send = 0.0
    answered_at = None
    while time.monotonic() < deadline:
        now = time.monotonic()
        answered = any((m.header.stamp.sec, m.header.stamp.nanosec) in sent for m in results.messages)
        if answered and answered_at is None:
            answered_at = now
        # Once a frame is answered, publish only one frame per 10 s: a big reliable
        # debug image then gets the idle time it needs to be repaired and delivered.
        paused = answered_at is not None and now - answered_at < 10.0
        if now >= next_send and seq < args.frames and not paused:
            answered_at = None
            frame.header.stamp.sec = args.stamp_sec + seq
            frame.header.stamp.nanosec = 123456789
            pub.publish(frame)
            sent.add((frame.header.stamp.sec, frame.header.stamp.nanosec))
            emit(event="published", stamp=[frame.header.stamp.sec, frame.header.stamp.nanosec])
            seq += 1
            next_send = now + args.period
        rclpy.spin_once(node, timeout_sec=0.05)
        debug_stamps = {(d.header.stamp.sec, d.header.stamp.nanosec): d for d in debug_images}
        for m in results.messages:
            stamp = (m.header.stamp.sec, m.header.stamp.nanosec)
            if stamp not in sent:
                continue
            if not args.debug_image:
                emit(event="result", **endpoints_json(m))
                return 0
            # With --debug-image, wait for a frame answered on both topics (a
            # subscription matched late may miss the first debug image).
            if stamp in debug_stamps:
                d = debug_stamps[stamp]
                emit(event="result", **endpoints_json(m))
                emit(event="debug_image", width=d.width, height=d.height, encoding=d.encoding,
                     step=d.step, size=len(d.data))
                return 0
    emit(event="timeout", published=seq)
    return 1


def listen(node, args):
    results = Collector(node)
    if spin_until(node, lambda: results.messages, args.timeout):
        # Transient local depth 1 should deliver exactly one (the latest) message;
        # collect a little longer to see whether more arrive.
        spin_until(node, lambda: False, 2.0)
        for m in results.messages:
            emit(event="result", **endpoints_json(m))
        return 0
    emit(event="timeout")
    return 1


def pixel_to_stage(node, args):
    client = node.create_client(PixelToStage, "/fiber_ends/pixel_to_stage")
    if not client.wait_for_service(timeout_sec=args.timeout):
        emit(event="timeout", what="service")
        return 1
    with open(args.requests) as f:
        requests = json.load(f)
    for r in requests:
        req = PixelToStage.Request()
        req.pixels = [Point(x=float(x), y=float(y), z=0.0) for x, y in r["pixels"]]
        req.target_frame = r["target_frame"]
        future = client.call_async(req)
        rclpy.spin_until_future_complete(node, future, timeout_sec=args.timeout)
        if not future.done():
            emit(event="timeout", what="response")
            return 1
        resp = future.result()
        emit(event="response", success=resp.success, message=resp.message,
             frame_id=resp.frame_id, points=[[p.x, p.y, p.z] for p in resp.points])
    return 0


def plain(parameter_value):
    """A ParameterValue message as a JSON-able Python value."""
    from rclpy.parameter import parameter_value_to_python

    value = parameter_value_to_python(parameter_value)
    return value if isinstance(value, (bool, int, float, str, type(None))) else list(value)


def params(node, args):
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(node, args.node_name)
    if not client.wait_for_services(timeout_sec=args.timeout):
        emit(event="timeout", what="parameter services")
        return 1

    def call(future):
        rclpy.spin_until_future_complete(node, future, timeout_sec=args.timeout)
        if not future.done():
            raise TimeoutError("parameter service did not answer")
        return future.result()

    listed = call(client.list_parameters([], 0))
    emit(event="list", names=sorted(listed.result.names))
    names = ["detector.min_major_axis_ratio", "meters_per_pixel", "detector.polarity",
             "detector.graph.grasp_offset_px"]
    got = call(client.get_parameters(names))
    emit(event="get", values={n: plain(v) for n, v in zip(names, got.values)})
    # What `ros2 param dump` asks for: every value in one reply, many datagrams long.
    everything = call(client.get_parameters(sorted(listed.result.names)))
    emit(event="get_all", values=dict(zip(sorted(listed.result.names),
                                          (plain(v) for v in everything.values))))
    for name, value in json.loads(args.sets):
        result = call(client.set_parameters([Parameter(name, value=value)]))
        r = result.results[0]
        emit(event="set", name=name, value=value, successful=r.successful, reason=r.reason)
    got = call(client.get_parameters([n for n, _ in json.loads(args.sets)]))
    emit(event="after", values=[plain(v) for v in got.values])
    return 0


def publish_until_answered(node, pub, frame, results, first_sec, timeout):
    """Publish `frame` stamped first_sec, first_sec + 1, ... until the node answers one."""
    deadline = time.monotonic() + timeout
    sent = set()

    def answered():
        return [m for m in results.messages
                if (m.header.stamp.sec, m.header.stamp.nanosec) in sent]

    while time.monotonic() < deadline:
        frame.header.stamp.sec = first_sec + len(sent)
        frame.header.stamp.nanosec = 1
        sent.add((frame.header.stamp.sec, 1))
        pub.publish(frame)
        if spin_until(node, lambda: answered(), 1.0):
            return answered()[0]
    return None


def malformed(node, args):
    from rcl_interfaces.msg import Log

    good = load_frame(args.spec)
    pub = node.create_publisher(Image, args.topic, image_qos("reliable"))
    results = Collector(node)
    logs = []
    node.create_subscription(Log, "/rosout", logs.append, QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
        history=HistoryPolicy.KEEP_LAST, depth=1000))
    if not spin_until(node, lambda: pub.get_subscription_count() > 0, args.timeout):
        emit(event="timeout", what="node subscription")
        return 1

    def bad(**changes):
        m = Image()
        m.header.frame_id = "bad"
        m.width, m.height, m.encoding, m.step = 4, 4, "mono8", 4
        m.data = bytes(16)
        for k, v in changes.items():
            setattr(m, k, v)
        return m

    # Our publisher seeing the node's reader does not mean the node's reader has
    # matched us yet, and a frame sent before that is lost. One answered good
    # frame proves the path, so every bad frame below reaches the node.
    if publish_until_answered(node, pub, good, results, 100, args.timeout) is None:
        emit(event="timeout", what="warm-up frame result")
        return 1

    cases = [
        ("unknown_encoding", bad(encoding="yuv422_weird")),
        ("step_times_height_exceeds_data", bad(step=8, data=bytes(16))),
        ("empty_0x0", bad(width=0, height=0, step=0, data=b"")),
        ("declared_100000x100000", bad(width=100000, height=100000, step=100000, data=bytes(64))),
    ]
    for i, (name, m) in enumerate(cases):
        m.header.stamp.sec = 500 + i
        pub.publish(m)
        emit(event="published_bad", case=name, stamp=[m.header.stamp.sec, 0])
        # One at a time, so the newest-frame-wins mailbox never drops a bad frame.
        spin_until(node, lambda: False, 0.7)
    result = publish_until_answered(node, pub, good, results, 900, args.timeout)
    if result is None:
        emit(event="timeout", what="good frame result")
        return 1
    emit(event="result", **endpoints_json(result))
    spin_until(node, lambda: False, 1.0)
    emit(event="rosout", logs=[{"level": m.level, "name": m.name, "msg": m.msg}
                               for m in logs if m.name != node.get_name()])
    return 0


def main():
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("roundtrip")
    r.add_argument("spec")
    r.add_argument("--qos", choices=["reliable", "best_effort"], default="reliable")
    r.add_argument("--topic", default="/camera/image_raw")
    r.add_argument("--frames", type=int, default=100)
    r.add_argument("--period", type=float, default=0.3)
    r.add_argument("--stamp-sec", type=int, default=1000)
    r.add_argument("--timeout", type=float, default=40.0)
    r.add_argument("--compressed", action="store_true",
                   help="SPEC is a png/jpeg file sent as CompressedImage on <topic>/compressed")
    r.add_argument("--compressed-format", default="png")
    r.add_argument("--debug-image", action="store_true",
                   help="also wait for the debug image of the answered frame")
    s = sub.add_parser("listen")
    s.add_argument("--timeout", type=float, default=20.0)
    s = sub.add_parser("pixel_to_stage")
    s.add_argument("requests")
    s.add_argument("--timeout", type=float, default=20.0)
    s = sub.add_parser("params")
    s.add_argument("node_name")
    s.add_argument("--sets", default="[]", help="JSON list of [name, value]")
    s.add_argument("--timeout", type=float, default=20.0)
    s = sub.add_parser("malformed")
    s.add_argument("spec")
    s.add_argument("--topic", default="/camera/image_raw")
    s.add_argument("--timeout", type=float, default=40.0)
    args = p.parse_args()

    rclpy.init()
    node = Node("fiber_ends_test_peer")
    try:
        code = {"roundtrip": roundtrip, "listen": listen, "pixel_to_stage": pixel_to_stage,
                "params": params, "malformed": malformed}[args.cmd](node, args)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(code)


if __name__ == "__main__":
    main()

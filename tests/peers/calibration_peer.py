"""rclpy peer of tests/ros_calibration.rs: drives a running `fiber-ends node`
through a list of steps in one process and prints one JSON line per step.

  steps SPEC STEPS_JSON [--timeout S]

SPEC is a raw frame file as in node_peer.py ({"width", "height", "encoding",
"step", "data_file"}). STEPS_JSON is a list of steps:

  {"do": "frame", "expect_table": [x, y, z] (optional)}
      publish the image with a fresh stamp (again every 0.3 s) until a
      FiberEndpoints with one of the published stamps (and, if given, that
      table_position) arrives; print it as {"event": "result", ...}.
  {"do": "set", "pixels": [[x, y]...], "table_points": [[x, y]...],
   "model": M, "name": N, "persist": bool}
      call /fiber_ends/set_calibration; print the response.
  {"do": "get", "name": N}
      call /fiber_ends/get_calibration; print the response.
  {"do": "table", "topic": T, "point": [x, y, z]}
      from now on publish this geometry_msgs/PointStamped on T every 0.1 s.
  {"do": "param", "name": N, "value": V}
      set one parameter through the node's parameter services; print the result.
"""

import argparse
import json
import math
import sys
import time

import rclpy
from geometry_msgs.msg import Point, PointStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image

from fiber_ends_msgs.msg import FiberEndpoints
from fiber_ends_msgs.srv import GetCalibration, SetCalibration

NODE_NAME = "/fiber_ends"


def emit(**kw):
    print(json.dumps(kw), flush=True)


def finite(x):
    return None if isinstance(x, float) and (math.isnan(x) or math.isinf(x)) else x


def point(p):
    return [finite(p.x), finite(p.y), finite(p.z)]


def load_frame(spec_path):
    with open(spec_path) as f:
        spec = json.load(f)
    msg = Image()
    msg.width = spec["width"]
    msg.height = spec["height"]
    msg.encoding = spec["encoding"]
    msg.step = spec["step"]
    msg.header.frame_id = "camera"
    with open(spec["data_file"], "rb") as f:
        msg.data = f.read()
    return msg


class Peer:
    def __init__(self, node, frame, timeout):
        self.node = node
        self.frame = frame
        self.timeout = timeout
        self.stamp = 2000
        self.table = None  # (publisher, message)
        self.results = []
        qos = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         history=HistoryPolicy.KEEP_LAST, depth=1)
        node.create_subscription(FiberEndpoints, "/fiber_ends/endpoints", self.results.append, qos)
        self.images = node.create_publisher(Image, "/camera/image_raw", QoSProfile(
            reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
            history=HistoryPolicy.KEEP_LAST, depth=1))
        self.set_client = node.create_client(SetCalibration, "/fiber_ends/set_calibration")
        self.get_client = node.create_client(GetCalibration, "/fiber_ends/get_calibration")
        self.last_table = 0.0

    def spin(self, seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.publish_table()
            rclpy.spin_once(self.node, timeout_sec=0.02)

    def publish_table(self):
        if self.table and time.monotonic() - self.last_table >= 0.1:
            publisher, message = self.table
            message.header.stamp = self.node.get_clock().now().to_msg()
            publisher.publish(message)
            self.last_table = time.monotonic()

    def call(self, client, request):
        if not client.wait_for_service(timeout_sec=self.timeout):
            raise TimeoutError("service not available")
        future = client.call_async(request)
        deadline = time.monotonic() + self.timeout
        while not future.done() and time.monotonic() < deadline:
            self.spin(0.05)
        if not future.done():
            raise TimeoutError("no response")
        return future.result()

    def frame_step(self, step):
        expect = step.get("expect_table")
        sent = set()
        deadline = time.monotonic() + self.timeout
        next_send = 0.0
        while time.monotonic() < deadline:
            if time.monotonic() >= next_send:
                self.stamp += 1
                self.frame.header.stamp.sec = self.stamp
                self.frame.header.stamp.nanosec = 0
                self.images.publish(self.frame)
                sent.add(self.stamp)
                next_send = time.monotonic() + 0.3
            self.spin(0.05)
            for m in self.results:
                if m.header.stamp.sec not in sent:
                    continue
                table = [m.table_position.x, m.table_position.y, m.table_position.z]
                if expect is not None and any(abs(a - b) > 1e-12 for a, b in zip(table, expect)):
                    continue
                emit(event="result", stamp=m.header.stamp.sec, frame_id=m.header.frame_id,
                     calibration_name=m.calibration_name, table_position=table,
                     fibers=[{"ends": [point(p) for p in f.ends],
                              "ends_px": [point(p) for p in f.ends_px],
                              "end_count": f.end_count} for f in m.fibers])
                self.results.clear()
                return True
        emit(event="timeout", step=step)
        return False

    def set_step(self, step):
        req = SetCalibration.Request()
        req.pixels = [Point(x=float(x), y=float(y), z=0.0) for x, y in step["pixels"]]
        req.table_points = [Point(x=float(x), y=float(y), z=0.0) for x, y in step["table_points"]]
        req.model = step["model"]
        req.name = step["name"]
        req.persist = step["persist"]
        r = self.call(self.set_client, req)
        emit(event="set", success=r.success, message=r.message,
             rms_px=finite(r.rms_residual_px), max_px=finite(r.max_residual_px),
             rms_um=finite(r.rms_residual_um), max_um=finite(r.max_residual_um),
             outliers=list(r.outliers))
        return True

    def get_step(self, step):
        req = GetCalibration.Request()
        req.name = step.get("name", "")
        r = self.call(self.get_client, req)
        emit(event="get", success=r.success, message=r.message, name=r.name, model=r.model,
             pixel_to_table=[finite(v) for v in r.pixel_to_table], table_z=finite(r.table_z),
             gripper_frames=list(r.gripper_frames), available=list(r.available),
             rms_px=finite(r.rms_residual_px))
        return True

    def table_step(self, step):
        msg = PointStamped()
        msg.header.frame_id = "xy_table_controller"
        x, y, z = step["point"]
        msg.point = Point(x=float(x), y=float(y), z=float(z))
        publisher = self.table[0] if self.table else self.node.create_publisher(
            PointStamped, step["topic"], 10)
        self.table = (publisher, msg)
        self.last_table = 0.0
        self.spin(0.5)
        emit(event="table", point=[x, y, z])
        return True

    def parameter_call(self, make_future):
        from rclpy.parameter_client import AsyncParameterClient

        client = AsyncParameterClient(self.node, NODE_NAME)
        if not client.wait_for_services(timeout_sec=self.timeout):
            raise TimeoutError("parameter services not available")
        future = make_future(client)
        deadline = time.monotonic() + self.timeout
        while not future.done() and time.monotonic() < deadline:
            self.spin(0.05)
        if not future.done():
            raise TimeoutError("parameter service did not answer")
        return future.result()

    def param_step(self, step):
        result = self.parameter_call(
            lambda c: c.set_parameters([Parameter(step["name"], value=step["value"])]))
        r = result.results[0]
        emit(event="param", name=step["name"], successful=r.successful, reason=r.reason)
        return True

    def param_get_step(self, step):
        from rclpy.parameter import parameter_value_to_python

        result = self.parameter_call(lambda c: c.get_parameters(step["names"]))
        values = [parameter_value_to_python(v) for v in result.values]
        emit(event="param_get", values=dict(zip(step["names"], values)))
        return True


def main():
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("steps")
    s.add_argument("spec")
    s.add_argument("steps")
    s.add_argument("--timeout", type=float, default=40.0)
    args = p.parse_args()

    rclpy.init()
    node = Node("fiber_ends_calibration_peer")
    code = 0
    try:
        peer = Peer(node, load_frame(args.spec), args.timeout)
        with open(args.steps) as f:
            steps = json.load(f)
        handlers = {"frame": peer.frame_step, "set": peer.set_step, "get": peer.get_step,
                    "table": peer.table_step, "param": peer.param_step,
                    "param_get": peer.param_get_step}
        for step in steps:
            if not handlers[step["do"]](step):
                code = 1
                break
    except TimeoutError as e:
        emit(event="timeout", what=str(e))
        code = 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(code)


if __name__ == "__main__":
    main()

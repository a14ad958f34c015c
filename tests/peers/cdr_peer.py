"""CDR oracle for tests/ros_serialization.rs: rclpy's own (de)serialization.

Reads a JSON list of cases from the file named by argv[1], each
  {"type": "fiber_ends_msgs/msg/FiberEndpoints" | "pkg/srv/Name_Request" | ...,
   "fields": {...},           # the message as our Rust side sees it (serde_json)
   "cdr_hex": "..."}          # the bytes our Rust side serialized
and writes to stdout a JSON list, one entry per case:
  {"cdr_hex": <rclpy.serialization.serialize_message of `fields`>,
   "decoded": <rclpy.serialization.deserialize_message of our bytes, as JSON>}
"""

import array
import importlib
import json
import sys

import numpy
from rclpy.serialization import deserialize_message, serialize_message
from rosidl_parser.definition import AbstractSequence, Array, NamespacedType


def message_class(type_name):
    package, kind, name = type_name.split("/")
    module = importlib.import_module(f"{package}.{kind}")
    if kind == "srv":
        service, part = name.rsplit("_", 1)
        return getattr(getattr(module, service), part)
    return getattr(module, name)


def namespaced_class(t):
    module = importlib.import_module(".".join(t.namespaces))
    return getattr(module, t.name)


def build(cls, fields):
    msg = cls()
    for (name, _), slot in zip(msg.get_fields_and_field_types().items(), cls.SLOT_TYPES):
        if name not in fields:
            raise KeyError(f"{cls.__name__}.{name} missing from the Rust side's JSON")
        value = fields[name]
        if isinstance(slot, NamespacedType):
            value = build(namespaced_class(slot), value)
        elif isinstance(slot, (Array, AbstractSequence)) and isinstance(slot.value_type, NamespacedType):
            element = namespaced_class(slot.value_type)
            value = [build(element, v) for v in value]
        setattr(msg, name, value)
    extra = set(fields) - set(msg.get_fields_and_field_types())
    if extra:
        raise KeyError(f"{cls.__name__} has no fields {sorted(extra)}")
    return msg


def to_json(value):
    if hasattr(value, "get_fields_and_field_types"):
        return {name: to_json(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if isinstance(value, (list, tuple, array.array, numpy.ndarray)):
        return [to_json(v) for v in value]
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, numpy.generic):
        return value.item()
    return value


def main():
    with open(sys.argv[1]) as f:
        cases = json.load(f)
    out = []
    for case in cases:
        cls = message_class(case["type"])
        ours = build(cls, case["fields"])
        decoded = deserialize_message(bytes.fromhex(case["cdr_hex"]), cls)
        out.append({"cdr_hex": serialize_message(ours).hex(), "decoded": to_json(decoded)})
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()

"""Protobuf encoding of fixed-layout messages for a whole block of rows at once, with numpy.

The 1 kHz messages (joint states, frame transforms) always carry the same fields with the
same constant strings, so every message of a channel has the same byte layout: only the
doubles and the timestamp change. A `Layout` is that layout as a numpy structured dtype;
`Layout.pack` writes n messages with one assignment per field, and `split` cuts the buffer
into one `bytes` per message. Encoding 1000 messages costs about as much as encoding one
with the protobuf runtime (measured: ~1 us/step for both channels against ~23 us/step for
the upb runtime or ~14 us/step for foxglove-sdk's typed messages; benchmarks/bench_logging.py).

The wire format is standard protobuf: doubles as fixed64 (wire type 1), sub-messages and
strings length-delimited with their constant lengths, and the two varints of a
`google.protobuf.Timestamp` written as 5-byte varints (continuation bits set on the first
four bytes). Overlong varints are valid protobuf and every decoder reads them (upb, prost,
protobufjs as used by Foxglove; tests/test_logs.py decodes with the protobuf runtime).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

F64, VARINT5 = "f8", "v5"


@dataclass(frozen=True)
class Slot:
    """A variable field of the layout: `name` is filled from pack()'s values (the same
    name may appear several times, e.g. the timestamp of every transform). count > 1:
    that many doubles back to back (the payload of a packed repeated double)."""

    name: str
    kind: str  # F64 or VARINT5
    count: int = 1

    @property
    def nbytes(self) -> int:
        return 8 * self.count if self.kind == F64 else 5


Part = bytes | Slot


def varint(v: int) -> bytes:
    out = bytearray()
    while True:
        b = v & 0x7F
        v >>= 7
        if v:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def _tag(field: int, wire: int) -> bytes:
    return varint((field << 3) | wire)


def size(parts: Sequence[Part]) -> int:
    return sum(len(p) if isinstance(p, bytes) else p.nbytes for p in parts)


def double(field: int, slot: str) -> list[Part]:
    return [_tag(field, 1), Slot(slot, F64)]


def packed_doubles(field: int, slot: str, count: int) -> list[Part]:
    """A `repeated double` of a fixed length, packed (wire type 2)."""
    return [_tag(field, 2) + varint(8 * count), Slot(slot, F64, count)]


def uvarint5(field: int, slot: str) -> list[Part]:
    """An integer field (int32/int64/uint*, values >= 0 and < 2**35) as a 5-byte varint."""
    return [_tag(field, 0), Slot(slot, VARINT5)]


def string(field: int, s: str) -> list[Part]:
    b = s.encode()
    return [_tag(field, 2) + varint(len(b)) + b]


def message(field: int, parts: Sequence[Part]) -> list[Part]:
    return [_tag(field, 2) + varint(size(parts)), *parts]


def timestamp(field: int) -> list[Part]:
    """google.protobuf.Timestamp from the slots "sec" and "nsec"."""
    return message(field, [*uvarint5(1, "sec"), *uvarint5(2, "nsec")])


def varint5(values: np.ndarray) -> np.ndarray:
    """Non-negative integers < 2**35 -> (..., 5) uint8, 5-byte varints."""
    v = np.asarray(values, dtype=np.uint64)
    if v.size and int(v.max()) >= 1 << 35:
        raise ValueError("value too large for a 5-byte varint")
    out = np.empty((*v.shape, 5), dtype=np.uint8)
    for k in range(5):
        out[..., k] = (v >> np.uint64(7 * k)) & np.uint64(0x7F)
    out[..., :4] |= 0x80
    return out


class Layout:
    """The byte layout of one message kind built from parts (constants and slots)."""

    def __init__(self, parts: Sequence[Part]) -> None:
        merged: list[Part] = []
        for p in parts:
            if isinstance(p, bytes) and merged and isinstance(merged[-1], bytes):
                merged[-1] = merged[-1] + p
            else:
                merged.append(p)
        fields: list[tuple] = []
        consts: dict[str, bytes] = {}
        self.slots: dict[str, list[tuple[str, str]]] = {}
        for i, p in enumerate(merged):
            name = f"f{i}"
            if isinstance(p, bytes):
                fields.append((name, "u1", (len(p),)))
                consts[name] = p
            elif p.kind == F64:
                fields.append((name, "<f8") if p.count == 1 else (name, "<f8", (p.count,)))
                self.slots.setdefault(p.name, []).append((name, F64))
            else:
                fields.append((name, "u1", (5,)))
                self.slots.setdefault(p.name, []).append((name, VARINT5))
        self.dtype = np.dtype(fields)  # packed: no alignment padding
        self.itemsize = self.dtype.itemsize
        self._template = np.zeros((), dtype=self.dtype)
        for name, b in consts.items():
            self._template[name] = np.frombuffer(b, dtype=np.uint8)

    def fill_constants(self, arr: np.ndarray) -> None:
        """Write the constant bytes (tags, lengths, strings) into arr."""
        arr[...] = self._template

    def fill(
        self, arr: np.ndarray, values: Mapping[str, np.ndarray], constants: bool = True
    ) -> None:
        """Encode len(arr) messages into arr (of this dtype, or a view of a field that has
        it); values: slot name -> (len(arr),) array. constants=False: arr already holds
        them (a copy of an array filled by fill_constants)."""
        if constants:
            arr[...] = self._template
        for slot, targets in self.slots.items():
            v = values[slot]
            enc = varint5(v) if targets[0][1] == VARINT5 else None
            for name, kind in targets:
                arr[name] = enc if kind == VARINT5 else v

    def pack(self, n: int, values: Mapping[str, np.ndarray]) -> bytes:
        """n messages, back to back; values: slot name -> (n,) array."""
        arr = np.empty(n, dtype=self.dtype)
        self.fill(arr, values)
        return arr.tobytes()

    def split(self, buf: bytes) -> list[bytes]:
        L = self.itemsize
        return [buf[i : i + L] for i in range(0, len(buf), L)]


def timestamp_values(ns: np.ndarray) -> dict[str, np.ndarray]:
    """Slots "sec" and "nsec" of nanosecond times."""
    ns = np.asarray(ns, dtype=np.int64)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


# --- the project's own schema: hydraulic joint states ------------------------------------


def joint_fields(plant: Any) -> tuple[tuple[str, str], ...]:
    """The per-joint fields of a plant's joint-state messages: position, velocity, the
    command, the plant's channels, the actuator force."""
    return (
        ("position", "joint angle (rad)"),
        ("velocity", "joint velocity (rad/s)"),
        plant.command,
        *((c.name, c.doc) for c in plant.channels),
        ("actuator_force", plant.force_doc),
    )


def joint_states_layout(joints: Sequence[str], fields: Sequence[tuple[str, str]]) -> Layout:
    """A plant's joint-state message (e.g. rimp.HydraulicJointStates), one entry per joint;
    slots "{field}{j}" for joint index j, plus "sec"/"nsec"."""
    parts: list[Part] = [*timestamp(1)]
    for j, name in enumerate(joints):
        body: list[Part] = [*string(1, name)]
        for k, (field, _) in enumerate(fields):
            body += double(2 + k, f"{field}{j}")
        parts += message(2, body)
    return Layout(parts)


def _proto_file(name: str) -> tuple[Any, Any]:
    """A FileDescriptorSet holding google.protobuf.Timestamp and a new proto3 file `name`
    of package rimp that depends on it; returns (set, file)."""
    from google.protobuf import descriptor_pb2, timestamp_pb2

    fds = descriptor_pb2.FileDescriptorSet()
    ts = fds.file.add()
    timestamp_pb2.DESCRIPTOR.CopyToProto(ts)
    f = fds.file.add()
    f.name = name
    f.package = "rimp"
    f.syntax = "proto3"
    f.dependency.append(ts.name)
    return fds, f


@functools.cache
def joint_states_schema(name: str, fields: Sequence[tuple[str, str]]) -> bytes:
    """FileDescriptorSet (serialised) of a plant's joint-state message `name` (package
    rimp, e.g. rimp.HydraulicJointStates: repeated <name without the s> joints)."""
    from google.protobuf import descriptor_pb2

    msg_name = name.split(".", 1)[1]
    fds, f = _proto_file(f"rimp/{msg_name}.proto")
    T = descriptor_pb2.FieldDescriptorProto
    joint = f.message_type.add()
    joint.name = msg_name.removesuffix("s")
    joint.field.add(name="name", number=1, type=T.TYPE_STRING, label=T.LABEL_OPTIONAL)
    for k, (field, _) in enumerate(fields):
        joint.field.add(name=field, number=2 + k, type=T.TYPE_DOUBLE, label=T.LABEL_OPTIONAL)
    msg = f.message_type.add()
    msg.name = msg_name
    msg.field.add(
        name="timestamp",
        number=1,
        type=T.TYPE_MESSAGE,
        type_name=".google.protobuf.Timestamp",
        label=T.LABEL_OPTIONAL,
    )
    msg.field.add(
        name="joints",
        number=2,
        type=T.TYPE_MESSAGE,
        type_name=f".rimp.{msg_name.removesuffix('s')}",
        label=T.LABEL_REPEATED,
    )
    return fds.SerializeToString()


# --- foxglove.FrameTransforms -------------------------------------------------------------


def frame_transforms_layout(parent: str, children: Sequence[str]) -> Layout:
    """foxglove.FrameTransforms: parent -> each child; slots "t{i}x".."t{i}z" and
    "q{i}x".."q{i}w" per child i, plus "sec"/"nsec" (shared by every transform)."""
    parts: list[Part] = []
    for i, child in enumerate(children):
        translation = [*double(1, f"t{i}x"), *double(2, f"t{i}y"), *double(3, f"t{i}z")]
        rotation = [
            *double(1, f"q{i}x"),
            *double(2, f"q{i}y"),
            *double(3, f"q{i}z"),
            *double(4, f"q{i}w"),
        ]
        tf = [
            *timestamp(1),
            *string(2, parent),
            *string(3, child),
            *message(4, translation),
            *message(5, rotation),
        ]
        parts += message(1, tf)
    return Layout(parts)


# --- the project's own schema: controller samples (low rate: the protobuf runtime) --------

CONTROLLER_SCHEMA = "rimp.ControllerSample"
#: field number of the first controller internal in rimp.ControllerJoint
INTERNALS_FIELD0 = 16


def proto_name(key: str) -> str:
    """A controller-state key as a protobuf field name."""
    name = "".join(c if c.isalnum() or c == "_" else "_" for c in key)
    return name if name and not name[0].isdigit() else f"_{name}"


def controller_layout(joints: Sequence[str], nstep: int, internals: Sequence[str]) -> Layout:
    """rimp.ControllerSample (see controller_schema) for a fixed profile length; slots
    "k", "t", "sec", "nsec", and per joint j "reference{j}", "encoder{j}",
    "error_lsb{j}", "command{j}" (the command profile, nstep values: (n, nstep), or (n,)
    when nstep = 1; its field is named for the plant's command), "{internal}{j}"."""
    parts: list[Part] = [*timestamp(1), *uvarint5(2, "k"), *double(3, "t")]
    for j, name in enumerate(joints):
        body: list[Part] = [*string(1, name)]
        for k, field in enumerate(("reference", "encoder", "error_lsb")):
            body += double(2 + k, f"{field}{j}")
        body += packed_doubles(5, f"command{j}", nstep)
        for k, key in enumerate(internals):
            body += double(INTERNALS_FIELD0 + k, f"{key}{j}")
        parts += message(4, body)
    return Layout(parts)


def controller_schema(
    internals: Sequence[str], command: str = "valve_current"
) -> tuple[bytes, Any]:
    return _controller_schema(tuple(internals), command)


@functools.cache
def _controller_schema(internals: tuple[str, ...], command: str) -> tuple[bytes, Any]:
    """rimp.ControllerSample for a law with these state keys (one double field each in
    rimp.ControllerJoint, numbered from 16): the serialised FileDescriptorSet and the
    message class.

    ControllerSample: timestamp; k (sampling instant index); t (s); joints (repeated).
    ControllerJoint: name; reference r(t_k) (rad); encoder psi(t_k) (rad); error_lsb
    (r - psi in encoder LSBs); `command` (the plant's command, e.g. valve_current: the
    interval's profile, one value per physics step after t_k); then the internals (e.g.
    kp)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    fds, f = _proto_file("rimp/ControllerSample.proto")
    T = descriptor_pb2.FieldDescriptorProto
    joint = f.message_type.add(name="ControllerJoint")
    joint.field.add(name="name", number=1, type=T.TYPE_STRING, label=T.LABEL_OPTIONAL)
    for k, name in enumerate(("reference", "encoder", "error_lsb")):
        joint.field.add(name=name, number=2 + k, type=T.TYPE_DOUBLE, label=T.LABEL_OPTIONAL)
    joint.field.add(name=command, number=5, type=T.TYPE_DOUBLE, label=T.LABEL_REPEATED)
    for k, key in enumerate(internals):
        joint.field.add(
            name=proto_name(key),
            number=INTERNALS_FIELD0 + k,
            type=T.TYPE_DOUBLE,
            label=T.LABEL_OPTIONAL,
        )
    msg = f.message_type.add(name="ControllerSample")
    msg.field.add(
        name="timestamp",
        number=1,
        type=T.TYPE_MESSAGE,
        type_name=".google.protobuf.Timestamp",
        label=T.LABEL_OPTIONAL,
    )
    msg.field.add(name="k", number=2, type=T.TYPE_UINT64, label=T.LABEL_OPTIONAL)
    msg.field.add(name="t", number=3, type=T.TYPE_DOUBLE, label=T.LABEL_OPTIONAL)
    msg.field.add(
        name="joints",
        number=4,
        type=T.TYPE_MESSAGE,
        type_name=".rimp.ControllerJoint",
        label=T.LABEL_REPEATED,
    )
    data = fds.SerializeToString()
    pool = descriptor_pool.DescriptorPool()
    for file in fds.file:
        pool.Add(file)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(CONTROLLER_SCHEMA))
    return data, cls


def message_class(schema: bytes, name: str) -> Any:
    """A protobuf message class from a serialised FileDescriptorSet (for readers, tests)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    fds = descriptor_pb2.FileDescriptorSet.FromString(schema)
    pool = descriptor_pool.DescriptorPool()
    for file in fds.file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))

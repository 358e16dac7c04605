"""Fast CDR (XCDR1, little endian) for the run's fixed-layout messages, without rclpy.

Converting between Python message objects and C costs about two thirds of a lockstep
round trip (docs/ros2-from-pypi.md). The nodes therefore publish and subscribe raw
CDR bytes and use these codecs, built from the message definitions as field lists:
``sensor_msgs/JointState``, ``arm_msgs/ControllerState`` and ``rosgraph_msgs/Clock``.

Encoding writes zeros in padding, exactly like rosbags' serializer (tests compare the
bytes with rosbags and check that rclpy deserializes them to the same values); decoding
accepts any valid CDR of the type (padding content is ignored, as Fast DDS leaves stale
memory there).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

from arm_controller.errors import ArmControllerError

_HEADER = b"\x00\x01\x00\x00"  # CDR_LE encapsulation
_U32 = struct.Struct("<I")
_TIME = struct.Struct("<iI")
_U64 = struct.Struct("<Q")
_F64 = struct.Struct("<d")

# Field kinds: time, string, uint64, float64, string[], float64[]
Schema = tuple[tuple[str, str], ...]

JOINT_STATE: Schema = (
    ("stamp", "time"), ("frame_id", "string"), ("name", "string[]"),
    ("position", "float64[]"), ("velocity", "float64[]"), ("effort", "float64[]"),
)
CONTROLLER_STATE: Schema = (
    ("stamp", "time"), ("frame_id", "string"), ("controller_type", "string"), ("step", "uint64"),
    ("dt", "float64"), ("joint_names", "string[]"), ("position", "float64[]"), ("velocity", "float64[]"),
    ("reference_position", "float64[]"), ("reference_velocity", "float64[]"),
    ("reference_acceleration", "float64[]"), ("error", "float64[]"), ("velocity_error", "float64[]"),
    ("effort", "float64[]"), ("term_names", "string[]"), ("terms", "float64[]"),
    ("nn_weight_norm", "float64"), ("nn_weights", "float64[]"),
)
# ControllerState's per-joint arrays (one value per joint each).
STATE_ARRAYS = tuple(n for n, kind in CONTROLLER_STATE if kind == "float64[]" and n not in ("terms", "nn_weights"))
CLOCK: Schema = (("stamp", "time"),)


class CdrError(ArmControllerError, ValueError):
    """Bytes that are not a valid CDR encoding of the expected type."""


def _pad(n: int, align: int) -> int:
    return (-n) % align


def encode(schema: Schema, values: dict[str, Any]) -> bytes:
    """CDR bytes of a message given as ``{field: value}``; ``stamp`` is integer ns."""
    out = bytearray(_HEADER)
    pos = 0  # offset from the end of the encapsulation header (CDR alignment origin)

    def align(n: int) -> None:
        nonlocal pos
        p = _pad(pos, n)
        if p:
            out.extend(b"\x00" * p)
            pos += p

    def string(text: str) -> None:
        nonlocal pos
        data = text.encode()
        align(4)
        out.extend(_U32.pack(len(data) + 1))
        out.extend(data)
        out.append(0)
        pos += 5 + len(data)

    for name, kind in schema:
        v = values.get(name)
        if kind == "time":
            align(4)
            sec, nsec = divmod(int(v or 0), 1_000_000_000)
            out.extend(_TIME.pack(sec, nsec))
            pos += 8
        elif kind == "string":
            string(v or "")
        elif kind == "uint64":
            align(8)
            out.extend(_U64.pack(int(v or 0)))
            pos += 8
        elif kind == "float64":
            align(8)
            out.extend(_F64.pack(float(v or 0.0)))
            pos += 8
        elif kind == "string[]":
            items: Sequence[str] = v or ()
            align(4)
            out.extend(_U32.pack(len(items)))
            pos += 4
            for item in items:
                string(item)
        else:  # float64[]
            arr: Sequence[float] = v if v is not None else ()
            align(4)
            out.extend(_U32.pack(len(arr)))
            pos += 4
            if arr:
                align(8)
                out.extend(struct.pack(f"<{len(arr)}d", *arr))
                pos += 8 * len(arr)
    return bytes(out)


def decode(schema: Schema, data: bytes) -> dict[str, Any]:
    """The fields of a CDR message (``stamp`` as integer ns, arrays as tuples)."""
    if len(data) < 4 or data[1] != 1:
        raise CdrError("not little-endian CDR (bad encapsulation header)")
    buf = memoryview(data)[4:]
    pos = 0
    out: dict[str, Any] = {}
    try:
        for name, kind in schema:
            if kind == "time":
                pos += _pad(pos, 4)
                sec, nsec = _TIME.unpack_from(buf, pos)
                out[name] = sec * 1_000_000_000 + nsec
                pos += 8
            elif kind == "string":
                pos += _pad(pos, 4)
                (n,) = _U32.unpack_from(buf, pos)
                out[name] = bytes(buf[pos + 4:pos + 3 + n]).decode()
                pos += 4 + n
            elif kind == "uint64":
                pos += _pad(pos, 8)
                (out[name],) = _U64.unpack_from(buf, pos)
                pos += 8
            elif kind == "float64":
                pos += _pad(pos, 8)
                (out[name],) = _F64.unpack_from(buf, pos)
                pos += 8
            elif kind == "string[]":
                pos += _pad(pos, 4)
                (count,) = _U32.unpack_from(buf, pos)
                pos += 4
                names = []
                for _ in range(count):
                    pos += _pad(pos, 4)
                    (n,) = _U32.unpack_from(buf, pos)
                    names.append(bytes(buf[pos + 4:pos + 3 + n]).decode())
                    pos += 4 + n
                out[name] = tuple(names)
            else:
                pos += _pad(pos, 4)
                (count,) = _U32.unpack_from(buf, pos)
                pos += 4
                if count:
                    pos += _pad(pos, 8)
                    if pos + 8 * count > len(buf):
                        raise CdrError(f"field {name!r}: {count} values run past the end")
                    out[name] = struct.unpack_from(f"<{count}d", buf, pos)
                    pos += 8 * count
                else:
                    out[name] = ()
    except struct.error as exc:
        raise CdrError(f"truncated message ({exc})") from None
    except UnicodeDecodeError as exc:  # e.g. bytes of another layout read as a string
        raise CdrError(f"not a string where the layout has one ({exc.reason})") from None
    return out


def _time_word(stamp_ns: int) -> int:
    """builtin_interfaces/Time (int32 sec, uint32 nanosec) as one little-endian uint64."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return (nsec << 32) | (sec & 0xFFFFFFFF)


def _stamp_ns(word: int) -> int:
    """The stamp (ns) of a builtin_interfaces/Time read as one little-endian uint64 (int32 sec)."""
    sec = word & 0xFFFFFFFF
    return (sec - (1 << 32) if sec >= 1 << 31 else sec) * 1_000_000_000 + (word >> 32)


class FixedLayout:
    """A precompiled ``struct`` layout of one message shape, for the per-step hot path.

    ``shape`` fixes every string (its text) and every sequence (its length); the layout
    then packs a whole message in one ``struct`` call. ``encode`` gives the same bytes as
    :func:`encode`; ``decode`` returns None for bytes of another shape (use :func:`decode`).
    """

    def __init__(self, schema: Schema, shape: dict[str, Any]) -> None:
        self.schema = schema
        fmt = "<"
        pos = 0
        self._fields: list[tuple[str, str, int]] = []  # (name, kind, count) of the packed values
        self._checks: list[tuple[int, Any]] = []  # (index in unpacked tuple, expected constant)
        self.offsets: dict[str, tuple[int, str, int]] = {}  # field -> (byte offset in message, kind, count)
        self.constants: list[tuple[int, bytes]] = []  # (byte offset, bytes) fixed by the shape
        index = 0

        def pad(n: int) -> str:
            nonlocal pos
            p = _pad(pos, n)
            pos += p
            return f"{p}x" if p else ""

        def text(value: str) -> str:
            nonlocal pos, index
            data = value.encode() + b"\x00"
            f = pad(4) + f"I{len(data)}s"
            self.constants.append((4 + pos, _U32.pack(len(data)) + data))
            self._checks += [(index, len(data)), (index + 1, data)]
            index += 2
            pos += 4 + len(data)
            return f

        for name, kind in schema:
            if kind == "time":
                fmt += pad(4) + "Q"  # sec and nanosec as one little-endian word, split on use
                self.offsets[name] = (4 + pos, kind, 1)
                self._fields.append((name, kind, 1))
                index += 1
                pos += 8
            elif kind == "string":
                fmt += text(shape.get(name, ""))
            elif kind in ("uint64", "float64"):
                fmt += pad(8) + ("Q" if kind == "uint64" else "d")
                self.offsets[name] = (4 + pos, kind, 1)
                self._fields.append((name, kind, 1))
                index += 1
                pos += 8
            elif kind == "string[]":
                items = tuple(shape.get(name, ()))
                fmt += pad(4) + "I"
                self.constants.append((4 + pos, _U32.pack(len(items))))
                self._checks.append((index, len(items)))
                index += 1
                pos += 4
                for item in items:
                    fmt += text(item)
            else:
                n = int(shape.get(name, 0))
                fmt += pad(4) + "I"
                self.constants.append((4 + pos, _U32.pack(n)))
                self._checks.append((index, n))
                index += 1
                pos += 4
                if n:
                    fmt += pad(8) + f"{n}d"
                    self.offsets[name] = (4 + pos, kind, n)
                    self._fields.append((name, kind, n))
                    index += n
                    pos += 8 * n
        self.struct = struct.Struct(fmt)
        self.size = 4 + self.struct.size
        # Template of the packed tuple: constants in place, variables filled per message.
        self._template: list[Any] = [None] * index
        for i, value in self._checks:
            self._template[i] = value
        self._slots = []
        i = 0
        for name, kind, n in self._fields:
            while self._template[i] is not None:
                i += 1
            self._slots.append((name, kind, n, i))
            i += n
        self._encode = self._compile_encoder()
        self._decode = self._compile_decoder(shape)

    def encode(self, values: dict[str, Any]) -> bytes:
        """CDR bytes of ``values`` (one struct.pack; the same bytes as :func:`encode`)."""
        data: bytes = self._encode(values)
        return data

    def _compile_encoder(self) -> Any:
        """One ``struct.pack`` call with the constants in place, as generated code (like
        ``collections.namedtuple`` does): the per-message cost is the pack and nothing else."""
        args: list[str] = []
        names: dict[str, Any] = {"_pack": self.struct.pack, "_header": _HEADER, "_time_word": _time_word}
        slots = {i: (name, kind, n) for name, kind, n, i in self._slots}
        i = 0
        while i < len(self._template):
            if i in slots:
                name, kind, n = slots[i]
                if kind == "time":
                    args.append(f"_time_word(v[{name!r}])")
                elif n == 1 and kind != "float64[]":
                    args.append(f"v[{name!r}]")
                else:
                    args.append(f"*v[{name!r}]")
                i += n
            else:
                names[f"_c{i}"] = self._template[i]
                args.append(f"_c{i}")
                i += 1
        return eval(f"lambda v: _header + _pack({', '.join(args)})", names)

    def decode(self, data: bytes) -> dict[str, Any] | None:
        """The fields of ``data`` if it has this shape (every field, as :func:`decode` gives them), else None."""
        fields: dict[str, Any] | None = self._decode(data)
        return fields

    def _compile_decoder(self, shape: dict[str, Any]) -> Any:
        """One ``struct.unpack``, one comparison of the constants and one dict, as generated code
        (like the encoder); the fields the shape fixes (strings, empty arrays) come from the shape."""
        names: dict[str, Any] = {"_unpack": self.struct.unpack_from, "_size": self.size, "_stamp": _stamp_ns,
                                 "_expected": tuple(value for _, value in self._checks)}
        got = "".join(f"row[{i}], " for i, _ in self._checks)
        slots = {name: (kind, n, i) for name, kind, n, i in self._slots}
        fields = []
        for name, kind in self.schema:
            if name not in slots:  # fixed by the shape
                names[f"_fixed_{name}"] = (shape.get(name, "") if kind == "string" else
                                     tuple(shape.get(name, ())) if kind == "string[]" else ())
                fields.append(f"{name!r}: _fixed_{name}")
                continue
            _, n, i = slots[name]
            if kind == "time":
                fields.append(f"{name!r}: _stamp(row[{i}])")
            elif n == 1 and kind != "float64[]":
                fields.append(f"{name!r}: row[{i}]")
            else:
                fields.append(f"{name!r}: row[{i}:{i + n}]")
        exec("def decode(data):\n"
             "    if len(data) != _size or data[1] != 1:\n        return None\n"
             "    row = _unpack(data, 4)\n"
             f"    if ({got}) != _expected:\n        return None\n"
             f"    return {{{', '.join(fields)}}}\n", names)
        return names["decode"]


def decode_columns(layout: FixedLayout, messages: Sequence[bytes]) -> dict[str, Any] | None:
    """Decode many messages of one layout at once into numpy columns (None if any differs).

    ``time`` fields come back as int64 ns, uint64 as uint64, floats as float64 arrays of
    shape (N,) or (N, count). Padding bytes are ignored (Fast DDS leaves stale memory
    there); the counts and strings the layout fixes are checked in every message.
    """
    import numpy as np

    size = layout.size
    if not messages or any(len(m) != size for m in messages):
        return None
    rows = np.frombuffer(b"".join(messages), dtype=np.uint8).reshape(len(messages), size)
    if not (rows[:, 1] == 1).all():
        return None
    for offset, expected in layout.constants:
        want = np.frombuffer(expected, dtype=np.uint8)
        if not (rows[:, offset:offset + len(want)] == want).all():
            return None
    out: dict[str, Any] = {}
    for name, (offset, kind, count) in layout.offsets.items():
        block = np.ascontiguousarray(rows[:, offset:offset + 8 * count])
        if kind == "time":
            pair = block.view("<i4").reshape(-1, 2).astype(np.int64)
            out[name] = pair[:, 0] * 1_000_000_000 + (pair[:, 1] & 0xFFFFFFFF)
        elif kind == "uint64":
            out[name] = block.view("<u8").reshape(-1)
        else:
            values = block.view("<f8").reshape(len(messages), count)
            out[name] = values[:, 0] if kind == "float64" else values
    return out


class ControllerStateCodec:
    """``arm_msgs/ControllerState`` for one law: its terms fixed, layouts cached per weight count."""

    def __init__(self, controller_type: str, names: Sequence[str], term_names: Sequence[str]) -> None:
        self.shape: dict[str, Any] = {"controller_type": controller_type, "joint_names": tuple(names),
                                      "term_names": tuple(term_names), "terms": len(term_names) * len(names)}
        self.shape.update({n: len(names) for n in STATE_ARRAYS})
        self._layouts: dict[int, FixedLayout] = {}

    def layout(self, weights: int) -> FixedLayout:
        """The layout of a message with ``weights`` adaptive weights."""
        layout = self._layouts.get(weights)
        if layout is None:
            layout = self._layouts[weights] = FixedLayout(CONTROLLER_STATE, {**self.shape, "nn_weights": weights})
        return layout

    def encode(self, values: dict[str, Any]) -> bytes:
        """CDR bytes of one step (``values`` as for :func:`encode`)."""
        return self.layout(len(values["nn_weights"])).encode(values)


class JointStateCodec:
    """2-joint ``sensor_msgs/JointState`` on the lockstep hot path (fixed layouts, cached)."""

    def __init__(self, names: Sequence[str]) -> None:
        self.names = tuple(names)
        self._layouts: dict[tuple[int, int, int], FixedLayout] = {}
        n = len(self.names)
        # The two shapes of a run: a full state, and an effort-only command.
        self._decoders = (self.layout(n, n, n), self.layout(0, 0, n))

    def layout(self, n1: int, n2: int, n3: int) -> FixedLayout:
        """The layout with n1 positions, n2 velocities and n3 efforts (cached)."""
        key = (n1, n2, n3)
        layout = self._layouts.get(key)
        if layout is None:
            layout = FixedLayout(JOINT_STATE, {"name": self.names, "position": n1, "velocity": n2, "effort": n3})
            self._layouts[key] = layout
        return layout

    def encode(self, stamp_ns: int, position: Sequence[float], velocity: Sequence[float],
               effort: Sequence[float]) -> bytes:
        """CDR bytes of one JointState with the codec's names."""
        return self.layout(len(position), len(velocity), len(effort)).encode(
            {"stamp": stamp_ns, "position": position, "velocity": velocity, "effort": effort}
        )

    def decode(self, data: bytes) -> dict[str, Any]:
        """Fast path for full 2-joint states with our names; any other valid CDR decodes too."""
        for layout in self._decoders:
            fast = layout.decode(data)
            if fast is not None:
                return fast
        return decode(JOINT_STATE, data)


# -- codecs added for the hardware-facing topics ------------------------------------------------
#
# ``std_msgs/Float64MultiArray`` (ros2_control's forward_command_controller with interface_name: effort) is on
# the command hot path of the free-running plant: a precompiled layout for the shape every
# controller sends (no layout dimensions, data_offset 0, one value per joint), and a general
# decoder for any valid CDR of the type. ``diagnostic_msgs/DiagnosticArray`` is rare (faults
# and a status every second): a plain encoder and decoder.

class Float64MultiArrayCodec:
    """``std_msgs/Float64MultiArray`` with ``n`` values: fast path for an empty layout."""

    def __init__(self, n: int) -> None:
        self.n = n
        # dim count (0), data_offset, data count, [pad to 8], n doubles
        self._fast = struct.Struct(f"<III{_pad(12, 8)}x{n}d" if n else "<III")
        self.size = 4 + self._fast.size

    def encode(self, data: Sequence[float]) -> bytes:
        """CDR bytes of a Float64MultiArray holding ``data`` (no dimensions)."""
        if len(data) != self.n:
            return encode_float64_multi_array(data)
        return _HEADER + self._fast.pack(0, 0, self.n, *data)

    def decode(self, data: bytes) -> dict[str, Any]:
        """``{"dim": ((label, size, stride), ...), "data_offset": int, "data": (floats)}``."""
        if len(data) == self.size and data[1] == 1:
            row = self._fast.unpack_from(data, 4)
            if row[0] == 0 and row[2] == self.n:
                return {"dim": (), "data_offset": row[1], "data": row[3:]}
        return decode_float64_multi_array(data)


def encode_float64_multi_array(data: Sequence[float], dim: Sequence[tuple[str, int, int]] = (),
                               data_offset: int = 0) -> bytes:
    """CDR of a ``std_msgs/Float64MultiArray`` (zeros in padding, like rosbags)."""
    out = bytearray(_HEADER)

    def align(n: int) -> None:
        out.extend(b"\x00" * _pad(len(out) - 4, n))

    out.extend(_U32.pack(len(dim)))
    for label, size, stride in dim:
        raw = label.encode()
        align(4)
        out.extend(_U32.pack(len(raw) + 1) + raw + b"\x00")
        align(4)
        out.extend(struct.pack("<II", size, stride))
    align(4)
    out.extend(_U32.pack(data_offset))
    out.extend(_U32.pack(len(data)))
    if len(data):
        align(8)
        out.extend(struct.pack(f"<{len(data)}d", *data))
    return bytes(out)


class _Reader:
    """Sequential CDR reader (alignment from the end of the encapsulation header)."""

    def __init__(self, data: bytes) -> None:
        if len(data) < 4 or data[1] != 1:
            raise CdrError("not little-endian CDR (bad encapsulation header)")
        self.buf = memoryview(data)[4:]
        self.pos = 0

    def _take(self, fmt: struct.Struct, align: int) -> tuple[Any, ...]:
        self.pos += _pad(self.pos, align)
        try:
            values = fmt.unpack_from(self.buf, self.pos)
        except struct.error as exc:
            raise CdrError(f"truncated message ({exc})") from None
        self.pos += fmt.size
        return values

    def u8(self) -> int:
        if self.pos >= len(self.buf):
            raise CdrError("truncated message")
        self.pos += 1
        return int(self.buf[self.pos - 1])

    def u32(self) -> int:
        return int(self._take(_U32, 4)[0])

    def time(self) -> int:
        sec, nsec = self._take(_TIME, 4)
        return int(sec) * 1_000_000_000 + int(nsec)

    def string(self) -> str:
        n = self.u32()
        if n < 1 or self.pos + n > len(self.buf):
            raise CdrError(f"string of {n} bytes runs past the end")
        text = bytes(self.buf[self.pos:self.pos + n - 1]).decode(errors="replace")
        self.pos += n
        return text

    def count(self, item_size: int) -> int:
        n = self.u32()
        if n * item_size > len(self.buf) - self.pos:
            raise CdrError(f"sequence of {n} elements runs past the end")
        return n

    def float64s(self, n: int) -> tuple[float, ...]:
        if not n:
            return ()
        return tuple(self._take(struct.Struct(f"<{n}d"), 8))


def decode_float64_multi_array(data: bytes) -> dict[str, Any]:
    """The fields of any valid ``std_msgs/Float64MultiArray`` CDR (CdrError if invalid)."""
    r = _Reader(data)
    dims = []
    for _ in range(r.count(12)):
        label = r.string()
        size, stride = r.u32(), r.u32()
        dims.append((label, size, stride))
    offset = r.u32()
    n = r.count(8)
    return {"dim": tuple(dims), "data_offset": offset, "data": r.float64s(n)}


# diagnostic_msgs/DiagnosticStatus: (level, name, message, hardware_id, ((key, value), ...))
DiagnosticStatusTuple = tuple[int, str, str, str, tuple[tuple[str, str], ...]]


def encode_diagnostic_array(stamp_ns: int, statuses: Sequence[DiagnosticStatusTuple], frame_id: str = "") -> bytes:
    """CDR of a ``diagnostic_msgs/DiagnosticArray`` (zeros in padding, like rosbags)."""
    out = bytearray(_HEADER)

    def align(n: int) -> None:
        out.extend(b"\x00" * _pad(len(out) - 4, n))

    def string(text: str) -> None:
        raw = text.encode()
        align(4)
        out.extend(_U32.pack(len(raw) + 1) + raw + b"\x00")

    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    out.extend(_TIME.pack(sec, nsec))
    string(frame_id)
    align(4)
    out.extend(_U32.pack(len(statuses)))
    for level, name, message, hardware_id, values in statuses:
        out.append(int(level) & 0xFF)
        string(name)
        string(message)
        string(hardware_id)
        align(4)
        out.extend(_U32.pack(len(values)))
        for key, value in values:
            string(key)
            string(value)
    return bytes(out)


def decode_diagnostic_array(data: bytes) -> dict[str, Any]:
    """``{"stamp": ns, "frame_id": str, "status": (DiagnosticStatusTuple, ...)}`` (CdrError if invalid)."""
    r = _Reader(data)
    stamp = r.time()
    frame_id = r.string()
    statuses = []
    for _ in range(r.count(1 + 12)):
        level = r.u8()
        name, message, hardware_id = r.string(), r.string(), r.string()
        values = tuple((r.string(), r.string()) for _ in range(r.count(10)))
        statuses.append((level, name, message, hardware_id, values))
    return {"stamp": stamp, "frame_id": frame_id, "status": tuple(statuses)}

"""The arm on the wire: ``robot_description`` and ``/tf`` as CDR bytes, for the recorder and the live view (no rclpy).

- ``robot_description`` (``std_msgs/String``): the URDF, as the plant publishes it
  (latched: transient local, as robot_state_publisher publishes and reads it);
- ``/tf`` (``tf2_msgs/TFMessage``): one ``geometry_msgs/TransformStamped`` per URDF joint,
  parent link -> child link (fixed joints included), what robot_state_publisher would
  send for the same joint state: :func:`arm_sim.links.joint_transforms` of the state's
  positions, stamped with the state's header stamp (sim time). tf2_msgs has no wheel on
  PyPI: the message is serialized by the run's typestore
  (:func:`arm_controller.bags.write.run_typestore`, which takes a ROS installation's
  definition when there is one).

:class:`ArmTransforms` turns a run's description and its ``/joint_states`` into ``/tf``
messages, at most one per ``period_ns`` of sim time (the recorder's ``tf_rate``), or one
per state handed to it (``period_ns`` 0, the live view, already decimated). States that
come before the description wait for it (at most :data:`BACKLOG`), so a bag's ``/tf``
starts with its first state whichever message DDS delivered first.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from arm_controller import arms, wire
from arm_controller.arms import Arm
from arm_controller.wire.cdr import JOINT_STATE, Schema, decode, encode
from arm_sim.links import joint_transforms, quaternion

__all__ = ["BACKLOG", "STRING", "ArmTransforms", "TfEncoder", "decode_description", "encode_description"]

STRING: Schema = (("data", "string"),)
BACKLOG = 10_000  # due states kept while no description has come (200 s of /tf at 50 Hz)


def encode_description(text: str) -> bytes:
    """CDR of the ``std_msgs/String`` holding the URDF ``text``."""
    return encode(STRING, {"data": text})


def decode_description(data: bytes) -> str:
    """The URDF text of a ``robot_description`` message (CdrError when it is not a String)."""
    return str(decode(STRING, data)["data"])


class TfEncoder:
    """``tf2_msgs/TFMessage`` CDR of an arm's URDF joints at a joint position, by ``typestore``."""

    def __init__(self, arm: Arm, typestore: Any) -> None:
        self.arm = arm
        self.typestore = typestore
        types = typestore.types
        self._message = types[wire.TF_MESSAGE_TYPE]
        self._stamped = types["geometry_msgs/msg/TransformStamped"]
        self._transform = types["geometry_msgs/msg/Transform"]
        self._vector = types["geometry_msgs/msg/Vector3"]
        self._quaternion = types["geometry_msgs/msg/Quaternion"]
        self._header = types["std_msgs/msg/Header"]
        self._time = types["builtin_interfaces/msg/Time"]
        links = arm.links
        self._frames = [(links.links[e.parent], links.links[e.child]) for e in links.edges]

    def encode(self, stamp_ns: int, q: Sequence[float]) -> bytes:
        """The CDR bytes of the transforms at position ``q`` (the chain's joint order), stamped ``stamp_ns``."""
        rotation, translation = joint_transforms(self.arm.links, self.arm.chain, np.asarray(q, dtype=float))
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        stamp = self._time(sec=sec, nanosec=nsec)
        transforms = []
        for (parent, child), r, p in zip(self._frames, rotation, translation, strict=True):
            x, y, z, w = quaternion(r)
            transforms.append(self._stamped(
                header=self._header(stamp=stamp, frame_id=parent), child_frame_id=child,
                transform=self._transform(translation=self._vector(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                                          rotation=self._quaternion(x=x, y=y, z=z, w=w))))
        message = self._message(transforms=transforms)
        return bytes(self.typestore.serialize_cdr(message, wire.TF_MESSAGE_TYPE))


class ArmTransforms:
    """``/tf`` messages from a run's ``robot_description`` and its ``/joint_states`` (see the module docstring)."""

    def __init__(self, typestore: Any, period_ns: int = 0) -> None:
        self.typestore = typestore
        self.period_ns = max(0, int(period_ns))
        self.encoder: TfEncoder | None = None
        self.next_ns = 0  # the stamp from which the next /tf is due
        self.unmatched = 0  # states whose joint names do not hold the arm's joints (no /tf for them)
        self._pending: list[tuple[int, tuple[str, ...], tuple[float, ...]]] = []
        self._order: dict[tuple[str, ...], list[int] | None] = {}

    @property
    def arm(self) -> Arm | None:
        """The arm, once its description has come."""
        return None if self.encoder is None else self.encoder.arm

    def describe(self, text: str, source: str) -> list[tuple[int, bytes]]:
        """Take the arm's URDF ``text``; the /tf messages of the states that waited for it.

        ConfigError (one line) when the URDF is not an arm :mod:`arm_controller.arms` can read."""
        self.encoder = TfEncoder(arms.from_description(text, source, key="robot_description"), self.typestore)
        self._order.clear()
        pending, self._pending = self._pending, []
        out = [(stamp, self._encode(stamp, names, q)) for stamp, names, q in pending]
        return [(stamp, data) for stamp, data in out if data is not None]

    def due(self, stamp_ns: int) -> bool:
        """Whether a state stamped ``stamp_ns`` is due for a /tf (cheap: the recorder's hot path)."""
        return stamp_ns >= self.next_ns

    def sample(self, stamp_ns: int, state: bytes) -> list[tuple[int, bytes]]:
        """The /tf of one due ``/joint_states`` message (CDR), or none yet; the next one is due a period on."""
        if self.period_ns:
            self.next_ns = (stamp_ns // self.period_ns + 1) * self.period_ns
        fields = decode(JOINT_STATE, state)
        names, q = tuple(fields["name"]), tuple(fields["position"])
        if self.encoder is None:
            if len(self._pending) < BACKLOG:
                self._pending.append((stamp_ns, names, q))
            return []
        data = self._encode(stamp_ns, names, q)
        return [] if data is None else [(stamp_ns, data)]

    def _encode(self, stamp_ns: int, names: tuple[str, ...], q: tuple[float, ...]) -> bytes | None:
        assert self.encoder is not None
        if names not in self._order:
            joints = self.encoder.arm.joint_names
            self._order[names] = [names.index(j) for j in joints] if set(joints) <= set(names) else None
        order = self._order[names]
        if order is not None and len(q) != len(names):
            order = None
        if order is None:
            self.unmatched += 1
            return None
        return self.encoder.encode(stamp_ns, [q[i] for i in order])

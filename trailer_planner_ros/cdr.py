"""Serialized (CDR) nav_msgs/Path and trajectory_msgs/JointTrajectory built from arrays.

A plan's path and trajectory have up to :data:`.conversions.MAX_SAMPLES` poses or
points. Building them as rclpy message objects costs about 13 µs of interpreter time a
pose (26 ms for a 2000-pose path, about as much again for the trajectory), and in the
planner node that time is taken from the executor's thread (one interpreter lock),
where it delays the next ``~/plan`` answer by milliseconds. Here the same messages are
written directly as the bytes a publisher sends (``Publisher.publish`` accepts
serialized bytes), a few numpy operations for all the poses at once.

Format: the encapsulation header ``00 01 00 00`` (plain CDR, little endian, as the
ROS 2 middlewares use for these types), then the fields in declaration order, each
aligned to its own size counted from the end of the header: 32-bit integers and
sequence lengths to 4 bytes, doubles to 8 (a sequence of doubles is aligned before its
first element only when it has one); strings as a 32-bit length that counts a
terminating NUL, the UTF-8 bytes and the NUL. Nothing here imports rclpy; the tests
check every builder against ``rclpy.serialization`` (lengths equal, deserialized fields
equal).
"""

from __future__ import annotations

import struct
from typing import Sequence

import numpy as np

__all__ = ['ENCAPSULATION', 'path_bytes', 'joint_trajectory_bytes']

#: Encapsulation header of plain little-endian CDR.
ENCAPSULATION = b'\x00\x01\x00\x00'
_NS_PER_S = 1_000_000_000


class _Writer:
    """Append CDR fields to a payload, tracking the offset that alignment counts from."""

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.size = 0

    def _raw(self, data: bytes) -> None:
        self.parts.append(data)
        self.size += len(data)

    def align(self, size: int) -> None:
        pad = -self.size % size
        if pad:
            self._raw(b'\x00' * pad)

    def uint32(self, value: int) -> None:
        self.align(4)
        self._raw(struct.pack('<I', value))

    def string(self, text: str) -> None:
        data = text.encode('utf-8') + b'\x00'
        self.uint32(len(data))
        self._raw(data)

    def time(self, ns: int) -> None:
        sec, nanosec = divmod(max(0, int(ns)), _NS_PER_S)
        self.align(4)
        self._raw(struct.pack('<iI', sec, nanosec))

    def header(self, stamp_ns: int, frame_id: str) -> None:
        self.time(stamp_ns)
        self.string(frame_id)

    def records(self, count: int, fields: Sequence[tuple[str, np.ndarray]]) -> None:
        """Append ``count`` records of the same fields, all at once.

        ``fields``, in order: ('bytes', uint8 array) constant bytes (alignment 1),
        ('u32', array (count,)) and ('i32', array (count,)) 32-bit integers, ('f64',
        array (count, m)) m doubles aligned to 8 (the caller writes a sequence's length
        before it). A record's padding depends on where it starts modulo 8, so the
        layout is worked out once per starting residue met.
        """
        if count == 0:
            return
        alignment = {'bytes': 1, 'u32': 4, 'i32': 4, 'f64': 8}
        widths = [data.size if kind == 'bytes' else 4 if kind != 'f64' else 8 * data.shape[1]
                  for kind, data in fields]
        # Step 1: the layout (field offsets inside the record, record size) for each
        # starting residue met, and every record's start.
        layouts: dict[int, tuple[list[int], int]] = {}
        starts = np.empty(count, dtype=np.int64)
        residues = np.empty(count, dtype=np.int64)
        start = self.size
        for k in range(count):
            residue = start % 8
            if residue not in layouts:
                offset, offsets = residue, []
                for (kind, _), width in zip(fields, widths):
                    offset += -offset % alignment[kind]
                    offsets.append(offset - residue)
                    offset += width
                layouts[residue] = (offsets, offset - residue)
            starts[k], residues[k] = start, residue
            start += layouts[residue][1]
        # Step 2: every field of every record scattered into one byte buffer, one
        # numpy assignment per field and residue.
        buffer = np.zeros(start - self.size, dtype=np.uint8)
        for residue, (offsets, _) in layouts.items():
            rows = np.nonzero(residues == residue)[0]
            base = starts[rows] - self.size
            for (kind, data), offset, width in zip(fields, offsets, widths):
                if width == 0:
                    continue
                if kind == 'bytes':
                    values = np.broadcast_to(data, (rows.size, width))
                else:
                    dtype = {'u32': '<u4', 'i32': '<i4', 'f64': '<f8'}[kind]
                    array = np.ascontiguousarray(data[rows], dtype=dtype)
                    values = array.view(np.uint8).reshape(rows.size, width)
                buffer[base[:, None] + offset + np.arange(width)[None, :]] = values
        self._raw(buffer.tobytes())

    def finish(self) -> bytes:
        return ENCAPSULATION + b''.join(self.parts)


def _split_ns(ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ns = np.maximum(np.asarray(ns, dtype=np.int64), 0)
    return ns // _NS_PER_S, ns % _NS_PER_S


def path_bytes(stamp_ns: int, frame_id: str, pose_stamps_ns: np.ndarray,
               positions: np.ndarray, yaws: np.ndarray) -> bytes:
    """Serialize a nav_msgs/Path of planar poses.

    Parameters
    ----------
    stamp_ns : int
        Stamp of the path (ns, clamped at 0 like every stamp here).
    frame_id : str
        Frame of the path and of every pose.
    pose_stamps_ns : numpy.ndarray, shape (N,)
        Stamp of each pose (integer ns).
    positions : numpy.ndarray, shape (N, 2)
        x, y in m (z is 0).
    yaws : numpy.ndarray, shape (N,)
        Heading in rad (orientation = rotation about z).

    Returns
    -------
    bytes
        What ``rclpy.serialization.serialize_message`` returns for the same Path.
    """
    xy = np.asarray(positions, dtype=float).reshape(-1, 2)
    half = 0.5 * np.asarray(yaws, dtype=float).reshape(-1)
    count = xy.shape[0]
    if half.size != count or np.size(pose_stamps_ns) != count:
        raise ValueError(f'path_bytes needs as many stamps, positions and yaws, got '
                         f'{np.size(pose_stamps_ns)}, {count} and {half.size}')
    writer = _Writer()
    writer.header(stamp_ns, frame_id)
    writer.uint32(count)
    sec, nanosec = _split_ns(pose_stamps_ns)
    frame = np.frombuffer(frame_id.encode('utf-8') + b'\x00', dtype=np.uint8)
    # Pose: position (x, y, 0), orientation (0, 0, sin(yaw/2), cos(yaw/2)).
    doubles = np.zeros((count, 7))
    doubles[:, :2] = xy
    doubles[:, 5] = np.sin(half)
    doubles[:, 6] = np.cos(half)
    writer.records(count, [('i32', sec), ('u32', nanosec),
                           ('u32', np.full(count, frame.size)), ('bytes', frame),
                           ('f64', doubles)])
    return writer.finish()


def joint_trajectory_bytes(stamp_ns: int, frame_id: str, joint_names: Sequence[str],
                           offsets_ns: np.ndarray, positions: np.ndarray,
                           velocities: np.ndarray) -> bytes:
    """Serialize a trajectory_msgs/JointTrajectory with positions and velocities.

    Parameters
    ----------
    stamp_ns : int
        Stamp of the trajectory (ns).
    frame_id : str
    joint_names : sequence of str, length m
    offsets_ns : numpy.ndarray, shape (N,)
        ``time_from_start`` of each point (integer ns).
    positions, velocities : numpy.ndarray, shape (N, m)
        Per point (accelerations and efforts are left empty).

    Returns
    -------
    bytes
        What ``rclpy.serialization.serialize_message`` returns for the same message.
    """
    names = list(joint_names)
    q = np.asarray(positions, dtype=float)
    dq = np.asarray(velocities, dtype=float)
    count = int(np.size(offsets_ns))
    if q.shape != (count, len(names)) or dq.shape != q.shape:
        raise ValueError(f'joint_trajectory_bytes needs positions and velocities of shape '
                         f'({count}, {len(names)}), got {q.shape} and {dq.shape}')
    writer = _Writer()
    writer.header(stamp_ns, frame_id)
    writer.uint32(len(names))
    for name in names:
        writer.string(name)
    writer.uint32(count)
    sec, nanosec = _split_ns(offsets_ns)
    width = np.full(count, len(names))
    none = np.zeros(count, dtype=np.int64)
    # Point: positions, velocities (length, then the doubles; a sequence of doubles is
    # aligned to 8 only when it is not empty), empty accelerations and effort,
    # time_from_start.
    point = [('u32', width), ('f64', q)] if names else [('u32', width)]
    point += [('u32', width), ('f64', dq)] if names else [('u32', width)]
    writer.records(count, point + [('u32', none), ('u32', none), ('i32', sec),
                                   ('u32', nanosec)])
    return writer.finish()

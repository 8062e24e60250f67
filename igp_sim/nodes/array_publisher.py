"""Publishing ``Float64MultiArray`` rows from one preallocated serialized message.

``ArrayPublisher`` serializes a message of N x K doubles once and gives its data section as a
writable numpy view, so a message is published as a copy of bytes into the middleware, and
pump_node's compiled loop publishes the same buffer through ``rcl_publish_serialized_message``
(``rcl_publish_address``) with no Python at all. ``layout`` is the layout every igp_sim array
topic carries (``sample`` x the channel labels).
"""

from __future__ import annotations

import array
import ctypes

import numpy as np
from rclpy.node import Node
from rclpy.qos import QoSProfile
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from igp_sim.nodes.publishing_loop import serialized_message

__all__ = ['ArrayPublisher', 'layout', 'rcl_publish_address']


def layout(channels: tuple[str, ...], n: int) -> MultiArrayLayout:
    """Layout of a message of ``n`` samples x ``len(channels)`` channels, row-major."""
    k = len(channels)
    return MultiArrayLayout(dim=[
        MultiArrayDimension(label='sample', size=n, stride=n * k),
        MultiArrayDimension(label=','.join(channels), size=k, stride=k)], data_offset=0)


class ArrayPublisher:
    """A ``Float64MultiArray`` publisher of N x K rows from one preallocated serialized message.

    The message (layout and N x K doubles) is serialized once; ``rows`` is a writable N x K
    numpy view of its data section, so publishing is a copy of the bytes into the middleware,
    with no Python message object and no conversion. Fill ``rows`` and ``publish()``, or
    ``publish(other_rows)`` to copy other rows in first.
    """

    def __init__(self, node: Node, topic: str, channels: tuple[str, ...], n: int,
                 qos: QoSProfile) -> None:
        from rclpy.serialization import deserialize_message, serialize_message

        self.publisher = node.create_publisher(Float64MultiArray, topic, qos)
        size = n * len(channels)
        template = Float64MultiArray(layout=layout(channels, n),
                                     data=array.array('d', bytes(8 * size)))
        self._buffer = bytearray(serialize_message(template))
        offset = len(self._buffer) - 8 * size  # data is the last field, 8-byte aligned
        self.rows = np.frombuffer(self._buffer, dtype='<f8', count=size,
                                  offset=offset).reshape(n, len(channels))
        self.rows[...] = np.arange(size).reshape(n, len(channels))
        check = deserialize_message(bytes(self._buffer), Float64MultiArray)
        if list(check.data) != list(range(size)) or check.layout != template.layout:
            raise RuntimeError('unexpected serialized layout of Float64MultiArray')
        #: the message as an ``rcl_serialized_message_t`` (for ``rcl_publish_serialized_message``)
        self.serialized = serialized_message(self._buffer)

    @property
    def topic_name(self) -> str:
        return self.publisher.topic_name

    def publish(self, rows: np.ndarray | None = None) -> None:
        if rows is not None and rows is not self.rows:
            self.rows[...] = rows
        self.publisher.publish(bytes(self._buffer))


def rcl_publish_address() -> int:
    """Address of ``rcl_publish_serialized_message`` in the rcl library that rclpy loaded."""
    try:
        lib = ctypes.CDLL('librcl.so')  # the one already loaded, by its soname
    except OSError:  # not on the search path: find the loaded one by its path
        with open('/proc/self/maps') as maps:
            paths = {line.split()[-1] for line in maps if line.rstrip().endswith('/librcl.so')}
        if not paths:
            raise RuntimeError('librcl.so is not loaded: is rclpy imported?') from None
        lib = ctypes.CDLL(paths.pop())
    return ctypes.cast(lib.rcl_publish_serialized_message, ctypes.c_void_p).value

"""Reading run logs back: complete files and the cut files of killed runs alike.

``read_raw`` yields the MCAP (schema, channel, message) records in file order, stopping before
the first incomplete record (``complete_length`` walks the record framing to find it);
``read_log`` decodes them from the file's own ``ros2msg`` schemas; ``repair_log`` rewrites a cut
file as a complete, chunked, indexed one (like ``mcap recover``). ``info`` builds the
``twinnav log info|repair`` commands on these.
"""

from __future__ import annotations

import io
import os
import struct
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from mcap.exceptions import EndOfFile, InvalidMagic
from mcap.opcode import Opcode
from mcap.reader import NonSeekingReader
from mcap.records import Channel, Message, Schema
from mcap.well_known import Profile
from mcap.writer import CompressionType, Writer

from twinnav import __version__
from twinnav.io import atomic_write

MCAP_MAGIC = b"\x89MCAP0\r\n"  # starts and ends every MCAP file
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length of the record's body [bytes]


def complete_length(stream: io.BufferedIOBase | io.RawIOBase | Any) -> int:
    """Bytes at the start of an MCAP file that hold only whole records (all of a complete file).

    Walks the record framing (1-byte opcode, 8-byte length) from the magic on and stops before a
    record that runs past the end of the file; after the footer it counts the closing magic.
    0 for a file shorter than the magic; ``InvalidMagic`` for a file that is not MCAP.
    """
    size = stream.seek(0, io.SEEK_END)
    stream.seek(0)
    magic = stream.read(len(MCAP_MAGIC))
    if len(magic) < len(MCAP_MAGIC):
        return 0
    if magic != MCAP_MAGIC:
        raise InvalidMagic(tuple(magic))
    position = len(MCAP_MAGIC)
    while position + _RECORD_HEAD.size <= size:
        stream.seek(position)
        opcode, length = _RECORD_HEAD.unpack(stream.read(_RECORD_HEAD.size))
        end = position + _RECORD_HEAD.size + length
        if end > size:
            break
        position = end
        if opcode == Opcode.FOOTER:
            stream.seek(position)
            if stream.read(len(MCAP_MAGIC)) == MCAP_MAGIC:
                position += len(MCAP_MAGIC)
            break
    return position


class _Prefix(io.RawIOBase):
    """The first ``end`` bytes of a binary file, read front to back."""

    def __init__(self, stream: Any, end: int):
        self._stream = stream
        self._left = end
        stream.seek(0)

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        count = min(len(buffer), self._left)
        if count <= 0:
            return 0
        data = self._stream.read(count)
        buffer[: len(data)] = data
        self._left -= len(data)
        return len(data)


def read_raw(
    path: str | os.PathLike[str], topics: Iterable[str] | None = None
) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """The (schema, channel, message) records of an MCAP file, in file order.

    Reads complete and cut files alike: it stops before the first incomplete record, so a file
    from a killed run yields every message that was fully written. ``topics`` filters.
    """
    with open(path, "rb") as stream:
        end = complete_length(stream)
        if end == 0:
            return
        prefix = io.BufferedReader(_Prefix(stream, end))
        reader = NonSeekingReader(prefix)
        wanted = None if topics is None else list(topics)
        try:
            yield from reader.iter_messages(topics=wanted, log_time_order=False)
        except EndOfFile:
            return  # a cut file: the whole records ended where the footer would have been


def read_log(
    path: str | os.PathLike[str], topics: Iterable[str] | None = None
) -> Iterator[tuple[str, int, Any]]:
    """(topic, log_time [ns], decoded message) for each message of an MCAP file, in file order.

    Messages are decoded by ``mcap_ros2`` from the file's own ``ros2msg`` schemas (attribute
    access, as in ROS: ``msg.header.stamp.sec``, ``msg.ranges``). Cut files are read up to the
    last whole record (see ``read_raw``). File order is the order they were logged.
    """
    from mcap_ros2.decoder import DecoderFactory

    factory = DecoderFactory()
    decoders: dict[int, Callable[[bytes], Any]] = {}
    for schema, channel, message in read_raw(path, topics):
        decoder = decoders.get(channel.id)
        if decoder is None:
            decoder = factory.decoder_for(channel.message_encoding, schema)
            if decoder is None:
                raise ValueError(f"{channel.topic}: not a ROS 2 CDR channel")
            decoders[channel.id] = decoder
        yield channel.topic, message.log_time, decoder(message.data)


def repair_log(
    source: str | os.PathLike[str],
    target: str | os.PathLike[str],
    *,
    chunk_size: int = 1024 * 1024,
) -> int:
    """Rewrite ``source`` (cut or complete) as a complete, chunked, indexed MCAP at ``target``.

    For a killed run's log: the result has a summary and footer, so ``make_reader`` and
    Foxglove read it by index (and past Foxglove's 1 GB limit for unindexed files). Returns the
    number of messages copied. ``target`` is written atomically (a temp file renamed over it),
    so it may be ``source`` itself.
    """
    copied = 0
    with atomic_write(target, "wb") as out:
        writer = Writer(out, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        writer.start(profile=Profile.ROS2, library=f"twinnav {__version__} (repaired)")
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for schema, channel, message in read_raw(source):
            if channel.id not in channel_ids:
                schema_id = 0
                if schema is not None:
                    if schema.id not in schema_ids:
                        schema_ids[schema.id] = writer.register_schema(
                            name=schema.name, encoding=schema.encoding, data=schema.data
                        )
                    schema_id = schema_ids[schema.id]
                channel_ids[channel.id] = writer.register_channel(
                    topic=channel.topic,
                    message_encoding=channel.message_encoding,
                    schema_id=schema_id,
                    metadata=dict(channel.metadata),
                )
            writer.add_message(
                channel_id=channel_ids[channel.id],
                log_time=message.log_time,
                data=message.data,
                publish_time=message.publish_time,
                sequence=message.sequence,
            )
            copied += 1
        writer.finish()
    return copied

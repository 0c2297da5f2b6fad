"""MCAP files of a run: written in small chunks and flushed as they go, so
that a crash leaves a file readable up to its last chunk; read back
whole, or up to the last complete record of a file cut off mid-write."""

import json
import logging

from mcap.exceptions import EndOfFile
from mcap.records import Channel, Message, Metadata
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

from cell.core.errors import CellInputError
from cell.logs.schemas import SCHEMAS, TOPICS, encode_message, log_time

_log = logging.getLogger(__name__)


class TeeLog:
    """Writes each message to several logs (a file and a live view)."""

    def __init__(self, *logs):
        self.logs = [log for log in logs if log is not None]

    def write(self, topic, time, message):
        for log in self.logs:
            log.write(topic, time, message)

    def flush(self):
        for log in self.logs:
            log.flush()


class McapLog:
    """Writes the channels of TOPICS to an MCAP file."""

    def __init__(self, path, scenario_yaml=""):
        self.path = str(path)
        self._stream = open(self.path, "wb")
        # Small chunks, flushed to the file as soon as they are complete.
        self._writer = Writer(self._stream, chunk_size=256 * 1024)
        self._writer.start(profile="", library="hrc-cell")
        self._channels = {}
        schema_ids = {}
        for name, data in SCHEMAS.items():
            schema_ids[name] = self._writer.register_schema(
                name=name, encoding="jsonschema",
                data=json.dumps(data).encode())
        for topic, (schema, _) in TOPICS.items():
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json",
                schema_id=schema_ids[schema])
        if scenario_yaml:
            self._writer.add_metadata("scenario", {"yaml": scenario_yaml})
        self._sequence = 0
        self.closed = False

    def write(self, topic, time, message):
        """One message (see encode_message)."""
        self._sequence += 1
        nanoseconds = log_time(time)
        self._writer.add_message(
            channel_id=self._channels[topic], log_time=nanoseconds,
            publish_time=nanoseconds, sequence=self._sequence,
            data=encode_message(message))

    def flush(self):
        self._stream.flush()

    def close(self):
        if not self.closed:
            self._writer.finish()
            self._stream.close()
            self.closed = True


def read_log(path):
    """All messages of an MCAP log as {topic: [(log_time_s, message)]},
    and its metadata {name: {key: value}}. A file cut off mid-write is
    read up to its last complete record; a damaged message is dropped,
    counted and logged."""
    channels = {}
    messages = {topic: [] for topic in TOPICS}
    metadata = {}
    damaged = 0
    with open(path, "rb") as stream:
        records = StreamReader(stream).records
        while True:
            try:
                record = next(records)
            except (StopIteration, EndOfFile):
                break
            except Exception as e:
                # A chunk cut in the middle does not decompress.
                if stream.tell() >= _size(stream):
                    break
                raise CellInputError(path, f"not a readable MCAP log: {e}") \
                    from None
            if isinstance(record, Channel):
                channels[record.id] = record.topic
            elif isinstance(record, Message):
                try:
                    messages.setdefault(channels[record.channel_id],
                                        []).append((record.log_time * 1e-9,
                                                    json.loads(record.data)))
                except (KeyError, ValueError):
                    # A damaged record (a flipped bit, a bad disk): its
                    # channel unknown or its JSON broken. Dropped.
                    damaged += 1
            elif isinstance(record, Metadata):
                metadata[record.name] = dict(record.metadata)
    if damaged:
        _log.warning("%s: %d damaged messages dropped", path, damaged)
    return messages, metadata


# Every complete MCAP file ends with its magic bytes (after the footer).
_MCAP_MAGIC = b"\x89MCAP0\r\n"


def log_is_complete(path):
    """Whether an MCAP file was closed properly (it ends with the footer
    and the magic); a log cut by a crash or a full disk does not."""
    with open(path, "rb") as stream:
        if _size(stream) < 2 * len(_MCAP_MAGIC):
            return False
        stream.seek(-len(_MCAP_MAGIC), 2)
        return stream.read() == _MCAP_MAGIC


def _size(stream):
    position = stream.tell()
    stream.seek(0, 2)
    size = stream.tell()
    stream.seek(position)
    return size

"""The log's channels served live to the Foxglove app over its WebSocket
protocol (foxglove-sdk): the same topics, JSON schemas and messages as the
MCAP file (recording.py), as the cell produces them."""

import json

import foxglove

from cell.core.errors import CellInputError
from cell.logs.schemas import SCHEMAS, TOPICS, encode_message, log_time


class FoxgloveLiveView:
    """A Foxglove WebSocket server on `host`:`port` (0: any free port)
    with a channel per log topic; a log (write/flush/close) for the
    McapRecorder, alone or in a recording.TeeLog."""

    def __init__(self, port=8765, host="127.0.0.1"):
        # A context of its own: the server carries only this cell's
        # channels, and two cells in one process do not mix.
        self._context = foxglove.Context()
        try:
            self._server = foxglove.start_server(
                name="hrc-cell", host=host, port=port,
                context=self._context)
        except Exception as e:      # the SDK raises its own error types
            raise CellInputError(f"{host}:{port}", f"cannot serve "
                                 f"Foxglove's WebSocket there: {e}") \
                from None
        self._channels = {
            topic: foxglove.Channel(
                topic, message_encoding="json", context=self._context,
                schema=foxglove.Schema(
                    name=schema, encoding="jsonschema",
                    data=json.dumps(SCHEMAS[schema]).encode()))
            for topic, (schema, _) in TOPICS.items()}
        self.host = host
        self.closed = False

    @property
    def port(self):
        return self._server.port

    @property
    def url(self):
        """What to open in the Foxglove app (Open connection)."""
        return f"ws://{self.host}:{self.port}"

    def write(self, topic, time, message):
        channel = self._channels[topic]
        if channel.has_sinks():     # a client subscribed to it
            channel.log(encode_message(message), log_time=log_time(time))

    def flush(self):
        pass

    def close(self):
        if not self.closed:
            self._server.stop()
            self.closed = True

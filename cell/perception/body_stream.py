"""Body frames over the network, as in the paper's cell (each Kinect on its
own PC, sending to the master PC): the wire message, a ZeroMQ PUB sender
and a SUB receiver where the newest frame wins, and CurveZMQ keys so that
only known sensors are heard.

The message is one JSON object: the documented BodyFrame schema
(docs/log-schema.md) with its times in Unix seconds (the PCs' clocks
synchronized, as the fusion's clock check needs), plus `sequence` (the
sender's frame count, to see lost frames) and `send_time` (Unix
seconds). A real Kinect v2 or Azure Kinect bridge publishing this message
is a sensor to hrc-cell.
"""

import json
import logging
import math
import os
from pathlib import Path

import zmq
import zmq.auth
from zmq.utils.monitor import recv_monitor_message

from cell.core.errors import CellInputError
from cell.core.skeleton import BodyFrame

_log = logging.getLogger(__name__)
FUSION_KEY = "fusion"
_HANDSHAKE_FAILURES = (zmq.EVENT_HANDSHAKE_FAILED_AUTH |
                       zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL |
                       zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL)


def encode_frame(frame, sequence, send_time, epoch):
    """The wire message of a BodyFrame whose times are `epoch` [Unix s]
    plus its own; non-finite joint positions go as null. A frame without
    a sample time (none sampled yet) is refused: ValueError."""
    if not math.isfinite(frame.sample_time + epoch):
        raise ValueError(f"{frame.sensor}: a frame without a sample time "
                         "cannot be sent")
    data = frame.to_dict()
    data["positions"] = [[v if math.isfinite(v) else None for v in joint]
                         for joint in data["positions"]]
    data["sample_time"] += epoch
    data["trigger_time"] += epoch
    data["sequence"] = int(sequence)
    data["send_time"] = float(send_time)
    return json.dumps(data, allow_nan=False).encode()


def decode_frame(message, epoch):
    """(BodyFrame with times less `epoch`, sequence, send_time) of a wire
    message; raises ValueError saying what is wrong with it."""
    try:
        data = json.loads(message)
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"not JSON: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"a body frame is a JSON object, not "
                         f"{type(data).__name__}")
    sequence, send_time = data.get("sequence"), data.get("send_time")
    if not isinstance(sequence, int) or isinstance(sequence, bool) or \
            sequence < 0:
        raise ValueError(f"sequence must be a count, not {sequence!r}")
    if not isinstance(send_time, (int, float)) or \
            not math.isfinite(send_time):
        raise ValueError(f"send_time must be a time, not {send_time!r}")
    frame = BodyFrame.from_dict(data)
    return (BodyFrame(frame.sensor, frame.positions, frame.tracking,
                      frame.sample_time - epoch, frame.trigger_time - epoch,
                      frame.body_tracked, frame.body_id),
            sequence, float(send_time))


def create_keys(directory, sensors):
    """CurveZMQ certificates in `directory`: fusion.key(_secret) for the
    receiving PC and NAME.key(_secret) for each sensor; returns their
    paths. Existing ones are kept (a key pair is made once)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    made = []
    for name in (FUSION_KEY, *sensors):
        secret = directory / f"{name}.key_secret"
        if not secret.exists():
            zmq.auth.create_certificates(directory, name)
            os.chmod(secret, 0o600)
        made.append(secret)
    return made


def _certificate(directory, name, secret):
    path = Path(directory) / f"{name}.key{'_secret' if secret else ''}"
    if not path.is_file():
        raise CellInputError(str(path), f"no CurveZMQ key for {name!r} "
                             "(make the keys with `hrc-cell keys DIR`)")
    try:
        public, private = zmq.auth.load_certificate(path)
    except (OSError, ValueError) as e:
        raise CellInputError(str(path), f"not a CurveZMQ key: {e}") from None
    if secret and private is None:
        raise CellInputError(str(path), "holds no secret key")
    return public, private


def _check_endpoint(endpoint):
    if not isinstance(endpoint, str) or not endpoint.startswith("tcp://") \
            or ":" not in endpoint[len("tcp://"):]:
        raise CellInputError(str(endpoint), "an endpoint is "
                             "tcp://HOST:PORT")


class FramePublisher:
    """A sensor's sender: a ZeroMQ PUB socket bound at `endpoint`; with
    `keys` (a directory of create_keys), a CurveZMQ server with the
    sensor's key that lets only the keys in that directory subscribe."""

    def __init__(self, endpoint, sensor, keys=None):
        _check_endpoint(endpoint)
        self.sensor = sensor
        self.sent = 0
        self._authenticator = None
        # A context of its own: ZeroMQ allows one authenticator in each.
        self._context = zmq.Context()
        self._socket = self._context.socket(zmq.PUB)
        # Only the newest frame waits to go out to a slow subscriber (a PUB
        # socket with a full queue would drop the new frames instead).
        self._socket.conflate = True
        self._socket.linger = 0
        if keys is not None:
            public, secret = _certificate(keys, sensor, secret=True)
            from zmq.auth.thread import ThreadAuthenticator
            self._authenticator = ThreadAuthenticator(self._context)
            self._authenticator.start()
            self._authenticator.configure_curve(domain="*",
                                                location=str(keys))
            self._socket.curve_secretkey = secret
            self._socket.curve_publickey = public
            self._socket.curve_server = True
        try:
            self._socket.bind(endpoint)
        except zmq.ZMQError as e:
            self.close()
            raise CellInputError(endpoint, f"cannot publish there: {e}") \
                from None

    def send(self, frame, send_time, epoch):
        """Sends one frame (times `epoch` + the frame's), never blocking: a
        frame no subscriber can take now is dropped by ZeroMQ."""
        self._socket.send(encode_frame(frame, self.sent, send_time, epoch),
                          zmq.NOBLOCK)
        self.sent += 1

    def close(self):
        self._socket.close(0)
        if self._authenticator is not None:
            self._authenticator.stop()
            self._authenticator = None
        self._context.term()


class FrameReceiver:
    """The fusion PC's end of one sensor's stream: a ZeroMQ SUB socket
    connected to `endpoint`; with `keys`, a CurveZMQ client that accepts
    only a publisher holding `sensor`'s secret key.

    newest() returns the frame that arrived since the last call, if any
    (only the newest one waits). A message that is not a body frame, or
    is another sensor's, is dropped and counted (`malformed`,
    `wrong_sensor`), the first one logged; a publisher refused in the
    handshake is counted in `refused_handshakes`; gaps in the sequence
    (frames replaced unread, or never arrived) count `lost`."""

    def __init__(self, endpoint, sensor, keys=None):
        _check_endpoint(endpoint)
        self.endpoint, self.sensor = endpoint, sensor
        self.received = self.malformed = self.wrong_sensor = 0
        self.lost = self.refused_handshakes = 0
        self.first_problem = None
        self._sequence = None
        context = zmq.Context.instance()
        self._socket = context.socket(zmq.SUB)
        # Only the newest message waits: a frame not read before the next
        # one arrives is replaced (and counted lost by its sequence).
        self._socket.conflate = True
        self._socket.linger = 0
        if keys is not None:
            public, secret = _certificate(keys, FUSION_KEY, secret=True)
            server, _ = _certificate(keys, sensor, secret=False)
            self._socket.curve_secretkey = secret
            self._socket.curve_publickey = public
            self._socket.curve_serverkey = server
        self._socket.setsockopt(zmq.SUBSCRIBE, b"")
        self._monitor = self._socket.get_monitor_socket(_HANDSHAKE_FAILURES)
        try:
            self._socket.connect(endpoint)
        except zmq.ZMQError as e:
            self.close()
            raise CellInputError(endpoint, f"cannot connect: {e}") from None

    def newest(self, epoch):
        """The newest usable frame waiting (times less `epoch` [Unix s]),
        or None when none came since the last call."""
        self._count_refusals()
        newest = None
        while True:
            try:
                message = self._socket.recv(zmq.NOBLOCK)
            except zmq.Again:
                return newest
            try:
                frame, sequence, _ = decode_frame(message, epoch)
            except ValueError as e:
                self.malformed += 1
                self._problem(f"dropping a malformed body frame: {e}")
                continue
            if frame.sensor != self.sensor:
                self.wrong_sensor += 1
                self._problem(f"dropping a frame of sensor "
                              f"{frame.sensor!r}")
                continue
            if self._sequence is not None and sequence > self._sequence + 1:
                self.lost += sequence - self._sequence - 1
            self._sequence = sequence
            self.received += 1
            if newest is None or frame.sample_time > newest.sample_time:
                newest = frame

    def _count_refusals(self):
        while True:
            try:
                recv_monitor_message(self._monitor, zmq.NOBLOCK)
            except zmq.Again:
                return
            self.refused_handshakes += 1
            if self.refused_handshakes == 1:
                _log.warning("%s (%s): a publisher there failed the "
                             "CurveZMQ handshake (not the sensor's key, "
                             "or no key)", self.endpoint, self.sensor)

    def _problem(self, text):
        if self.first_problem is None:
            self.first_problem = text
            _log.warning("%s (%s): %s", self.endpoint, self.sensor, text)

    def counts(self):
        """The stream's counters (for the run's summary)."""
        return {"received": self.received, "lost": self.lost,
                "malformed": self.malformed,
                "wrong_sensor": self.wrong_sensor,
                "refused_handshakes": self.refused_handshakes}

    def close(self):
        self._socket.disable_monitor()
        self._monitor.close(0)
        self._socket.close(0)

"""Body frames over ZeroMQ: the wire message against the BodyFrame it
carries, malformed and foreign messages dropped and counted, the newest
frame winning over a burst, CurveZMQ keys that let only the sensor's
publisher in, and a stream that stalls making the cell fail closed (the
simulated arm, measured, stops). Loopback addresses of this Python
version's own, so that the two Drake flavours' suites can run at once."""

import itertools
from pathlib import Path
import sys
import tempfile
import threading
import time
import unittest

import numpy as np

from cell.assembly.scenario import load_scenario
from cell.assembly.simulation import simulate
from cell.core.errors import CellInputError
from cell.core.skeleton import NUM_KINECT_JOINTS, BodyFrame
from cell.logs.mcap_file import read_log
from cell.perception.body_stream import (
    FramePublisher,
    FrameReceiver,
    create_keys,
    decode_frame,
    encode_frame,
)
from cell.realtime.kinect_node import replayed_frames, simulated_frames, stream
from cell.task.monitor import COLUMNS

ROOT = Path(__file__).resolve().parents[2]
HOST = f"127.0.0.{10 + sys.version_info.minor}"
SCENARIO = ROOT / "diagrams" / "responsive.yaml"
_ports = itertools.count(5810)


def endpoint():
    """A fresh loopback endpoint (ZeroMQ may still hold the last one)."""
    return f"tcp://{HOST}:{next(_ports)}"


def frame(sensor="master", sample_time=1.25, seed=0):
    rng = np.random.default_rng(seed)
    positions = rng.uniform(-1, 1, (NUM_KINECT_JOINTS, 3))
    return BodyFrame(sensor, positions,
                     rng.integers(0, 3, NUM_KINECT_JOINTS), sample_time,
                     sample_time - 0.01, True, 7)


def receive(receiver, epoch=0.0, timeout=2.0):
    """The first frame the receiver gets within `timeout` [s], or None."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        got = receiver.newest(epoch)
        if got is not None:
            return got
        time.sleep(0.005)
    return None


class TestWireMessage(unittest.TestCase):

    def test_a_frame_crosses_with_its_times_in_unix_seconds(self):
        sent = frame()
        positions = np.array(sent.positions)
        positions[3] = np.nan                 # a joint the bridge lost
        sent = BodyFrame(sent.sensor, positions, sent.tracking,
                         sent.sample_time, sent.trigger_time, True, 7)
        epoch = 1.8e9
        message = encode_frame(sent, 41, epoch + 2.0, epoch)
        self.assertNotIn(b"NaN", message)     # strict JSON: null
        got, sequence, send_time = decode_frame(message, epoch)
        self.assertEqual((sequence, send_time), (41, epoch + 2.0))
        np.testing.assert_array_equal(got.positions[3], [np.nan] * 3)
        np.testing.assert_allclose(got.positions, positions, atol=0)
        np.testing.assert_array_equal(got.tracking, sent.tracking)
        # Unix seconds carry the time to within a microsecond.
        self.assertAlmostEqual(got.sample_time, sent.sample_time, places=6)
        self.assertAlmostEqual(got.trigger_time, sent.trigger_time,
                               places=6)
        self.assertEqual((got.sensor, got.body_tracked, got.body_id),
                         ("master", True, 7))

    def test_malformed_messages_are_refused_with_the_reason(self):
        good = encode_frame(frame(), 0, 5.0, 0.0)
        cases = {
            b"\xff\xfe": "not JSON",
            b"[1, 2]": "JSON object",
            good.replace(b'"sequence": 0', b'"sequence": -1'): "sequence",
            good.replace(b'"sequence": 0', b'"sequence": true'): "sequence",
            good.replace(b'"send_time": 5.0', b'"send_time": "x"'):
                "send_time",
            good.replace(b'"sensor": "master", ', b""): "missing",
            good.replace(b'"positions": [[', b'"positions": [[[0], '):
                "not numbers",
        }
        for message, reason in cases.items():
            with self.subTest(reason=reason):
                with self.assertRaisesRegex(ValueError, reason):
                    decode_frame(message, 0.0)

    def test_an_endpoint_that_is_not_tcp_is_refused_by_name(self):
        with self.assertRaisesRegex(CellInputError, "tcp://HOST:PORT"):
            FrameReceiver("ipc:///tmp/x", "master")


class TestStream(unittest.TestCase):

    def setUp(self):
        self.endpoint = endpoint()

    def pair(self, sensor="master", keys=None, publisher_keys=None):
        publisher = FramePublisher(self.endpoint, sensor, publisher_keys)
        self.addCleanup(publisher.close)
        receiver = FrameReceiver(self.endpoint, "master", keys)
        self.addCleanup(receiver.close)
        return publisher, receiver

    def send_until_received(self, publisher, receiver, sent, epoch=0.0):
        """Sends `sent` until the subscription is up and it arrives."""
        for _ in range(200):
            publisher.send(sent, time.time(), epoch)
            got = receive(receiver, epoch, timeout=0.01)
            if got is not None:
                return got
        return None

    def test_the_newest_frame_of_a_burst_wins(self):
        publisher, receiver = self.pair()
        self.assertIsNotNone(self.send_until_received(publisher, receiver,
                                                      frame()))
        for k in range(50):
            publisher.send(frame(sample_time=10.0 + k, seed=k), 0.0, 0.0)
        time.sleep(0.2)
        got = receiver.newest(0.0)
        self.assertEqual(got.sample_time, 59.0)
        np.testing.assert_array_equal(got.positions,
                                      frame(seed=49).positions)
        self.assertIsNone(receiver.newest(0.0))   # nothing new since
        # The 49 frames replaced unread are counted by their sequence.
        self.assertEqual(receiver.counts()["lost"], 49)

    def test_malformed_and_foreign_messages_are_dropped_and_counted(self):
        publisher, receiver = self.pair()
        self.assertIsNotNone(self.send_until_received(publisher, receiver,
                                                      frame()))
        raw = publisher._socket
        for message in (b"{not json", encode_frame(frame("slave"), 1, 0.0,
                                                   0.0)):
            raw.send(message)
            time.sleep(0.05)
            self.assertIsNone(receiver.newest(0.0))
        publisher.send(frame(sample_time=3.0), 0.0, 0.0)
        self.assertEqual(receive(receiver).sample_time, 3.0)
        counts = receiver.counts()
        self.assertEqual((counts["malformed"], counts["wrong_sensor"]),
                         (1, 1))
        self.assertIn("malformed", receiver.first_problem)

    def test_with_keys_only_the_sensors_publisher_is_heard(self):
        keys = tempfile.mkdtemp()
        create_keys(keys, ["master", "slave"])
        publisher, receiver = self.pair(keys=keys, publisher_keys=keys)
        self.assertIsNotNone(self.send_until_received(publisher, receiver,
                                                      frame()))
        # A publisher with another sensor's key, or none, at the address
        # the fusion expects the master on: nothing gets through.
        for impostor_keys in (keys, None):
            with self.subTest(keys=impostor_keys):
                self.endpoint = endpoint()
                impostor = FramePublisher(self.endpoint, "slave",
                                          impostor_keys)
                self.addCleanup(impostor.close)
                receiver = FrameReceiver(self.endpoint, "master", keys)
                self.addCleanup(receiver.close)
                for _ in range(30):
                    impostor.send(frame("master"), 0.0, 0.0)
                    time.sleep(0.02)
                self.assertIsNone(receiver.newest(0.0))
                self.assertGreater(receiver.counts()["refused_handshakes"],
                                   0)

    def test_a_missing_key_is_named(self):
        keys = tempfile.mkdtemp()
        create_keys(keys, ["master"])
        with self.assertRaisesRegex(CellInputError, "slave"):
            FrameReceiver(endpoint(), "slave", keys)


class TestReplayNode(unittest.TestCase):
    """kinect-node --replay: a log's sensor channel sent at its times."""

    def test_a_logs_frames_go_out_as_recorded_at_their_times(self):
        scenario = load_scenario(SCENARIO)
        with tempfile.TemporaryDirectory() as out:
            log = Path(out) / "run.mcap"
            simulate(scenario, duration=1.0, log_path=log)
            # Each sample once: before the sensor's first sample the log
            # holds frames with no time (null), and a frame handed over
            # twice is in it twice.
            recorded, last = [], -np.inf
            for t, m in read_log(log)[0]["/kinect/slave/body"]:
                if m["sample_time"] is not None and m["sample_time"] > last:
                    recorded.append((t, m))
                    last = m["sample_time"]
            frames = list(replayed_frames(log, scenario, 1))
        self.assertEqual([t for t, _ in frames], [t for t, _ in recorded])
        for (_, got), (_, message) in zip(frames, recorded):
            self.assertEqual(got.sensor, "slave")
            self.assertEqual(got.sample_time, message["sample_time"])
            np.testing.assert_array_equal(got.positions,
                                          message["positions"])
            np.testing.assert_array_equal(got.tracking, message["tracking"])
        # Sent at epoch + the recorded delivery times, received in order.
        where = endpoint()
        publisher = FramePublisher(where, "slave")
        self.addCleanup(publisher.close)
        receiver = FrameReceiver(where, "slave")
        self.addCleanup(receiver.close)
        time.sleep(0.3)                       # the subscription is up
        epoch = time.time() + 0.1
        got = []
        reader = threading.Thread(target=lambda: got.extend(
            f for f in (receive(receiver, epoch, 0.2) for _ in range(40))
            if f is not None))
        reader.start()
        sent, skipped = stream(iter(frames), publisher, epoch)
        reader.join()
        self.assertEqual((sent, skipped), (len(frames), 0))
        delivered = [f.sample_time for _, f in frames if f.body_tracked]
        received = [f.sample_time for f in got if f.body_tracked]
        # Each one of the log's (to the microsecond), in order.
        self.assertTrue(np.all(np.diff(received) > 0))
        self.assertLess(max(np.abs(np.array(delivered) - r).min()
                            for r in received), 1e-6)
        self.assertGreater(len(received), 0.8 * len(delivered))


class TestStalledStream(unittest.TestCase):
    """The simulated cell in real time, its Kinects on the network (the
    operator simulated by two streams in this process): when both streams
    stop, the fused skeleton turns stale and the arm, measured, stops."""

    def test_the_arm_stops_when_the_streams_stall(self):
        scenario = load_scenario(SCENARIO)
        epoch = time.time() + 1.5
        stall, duration = 5.0, 7.5
        endpoints = [endpoint(), endpoint()]
        receivers = [FrameReceiver(e, k.name) for e, k in
                     zip(endpoints, scenario.kinects)]
        threads, publishers = [], []
        for index, where in enumerate(endpoints):
            publisher = FramePublisher(where, scenario.kinects[index].name)
            self.addCleanup(publisher.close)
            publishers.append(publisher)
            threads.append(threading.Thread(target=stream, args=(
                simulated_frames(scenario, index), publisher, epoch,
                stall)))
        for thread in threads:
            thread.start()
        time.sleep(max(epoch - time.time(), 0.0))
        try:
            run = simulate(scenario, realtime=True, duration=duration,
                           skeletons=receivers)
        finally:
            for thread in threads:
                thread.join()
            for receiver in receivers:
                receiver.close()
        data = run.cell.monitor.log(run.context).array()
        C = {name: i for i, name in enumerate(COLUMNS)}
        t = data[:, C["time"]]
        tcp = data[:, C["tcp_x"]:C["tcp_z"] + 1]
        speed = np.linalg.norm(np.diff(tcp, axis=0), axis=1) / np.diff(t)
        # The arm worked on the streams' skeletons before the stall (how
        # fast depends on when the frames came in: the streams run on the
        # wall clock, and on a loaded machine the cell starts late; once
        # 0.044 m/s at most between 3 and 5 s, where 0.05 was asked) ...
        self.assertGreater(speed[(t[1:] > 1.0) & (t[1:] < stall)].max(),
                           0.01)
        # ... and stands still once the last frames are older than the
        # fusion's max_age (0.2 s) and the speedj ramp has braked (0.5 s).
        still = t[1:] > stall + 0.8
        self.assertLess(speed[still].max(), 1e-3)
        self.assertGreaterEqual(run.summary.fail_closed_stops["count"], 1)
        # The arm ran on the stream: frames were read, and no more were
        # read or counted lost than were sent (the receiver keeps only the
        # newest, so a loaded machine reads fewer).
        counts = receivers[0].counts()
        self.assertGreater(publishers[0].sent, 50)
        self.assertGreater(counts["received"], 10)
        self.assertLessEqual(counts["received"] + counts["lost"],
                             publishers[0].sent)


if __name__ == "__main__":
    unittest.main()

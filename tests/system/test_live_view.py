"""The Foxglove live view (`--foxglove`): a Foxglove WebSocket client (the
`websockets` package, protocol foxglove.sdk.v1) connected to `hrc-cell
simulate --foxglove` is advertised every log channel with its schema, and
receives the messages the MCAP file of the same run holds, at the
channel's rate."""

import json
from pathlib import Path
import struct
import subprocess
import sys
import tempfile
import unittest

import numpy as np
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from cell.logs.mcap_file import read_log
from cell.logs.schemas import TOPICS

ROOT = Path(__file__).resolve().parents[2]
# A port of this Python version's own: the two Drake flavours' suites run
# at once.
PORT = 8800 + sys.version_info.minor
MESSAGE_DATA = 1


def watch(url):
    """(advertised channels by id, {topic: [(log time, message)]}) of a
    client that subscribes to every channel until the server closes."""
    channels, received = {}, {}
    with connect(url, subprotocols=["foxglove.sdk.v1"],
                 open_timeout=10) as client:
        try:
            while True:
                message = client.recv(timeout=20)
                if isinstance(message, bytes):
                    op, subscription, log_time = struct.unpack_from(
                        "<BIQ", message)
                    if op == MESSAGE_DATA:
                        received.setdefault(
                            channels[subscription]["topic"], []).append(
                            (log_time, json.loads(message[13:])))
                    continue
                message = json.loads(message)
                if message["op"] == "advertise":
                    new = {c["id"]: c for c in message["channels"]}
                    channels.update(new)
                    client.send(json.dumps({
                        "op": "subscribe", "subscriptions": [
                            {"id": i, "channelId": i} for i in new]}))
        except ConnectionClosed:
            pass
    return channels, received


class TestFoxgloveLiveView(unittest.TestCase):

    def test_a_client_receives_the_logs_channels_live(self):
        with tempfile.TemporaryDirectory() as out:
            log = Path(out) / "run.mcap"
            run = subprocess.Popen(
                [sys.executable, "-m", "cell.cli", "simulate",
                 str(ROOT / "diagrams" / "responsive.yaml"), "-q",
                 "--duration", "4", "--foxglove", str(PORT), "--log",
                 str(log)], cwd=ROOT, stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE, text=True)
            self.addCleanup(run.kill)
            for line in run.stderr:
                if "Foxglove: open a connection to" in line:
                    break
            url = line.split("to ")[1].split()[0]
            self.assertEqual(url, f"ws://127.0.0.1:{PORT}")
            channels, received = watch(url)
            self.assertEqual(run.wait(timeout=60), 0)
            recorded, _ = read_log(log)
        self.assertEqual({c["topic"] for c in channels.values()},
                         set(TOPICS))
        for channel in channels.values():
            self.assertEqual(channel["schemaName"],
                             TOPICS[channel["topic"]][0])
            self.assertEqual(json.loads(channel["schema"])["title"],
                             channel["schemaName"])
        # The client connected while the run was under way: what it got is
        # what the file holds at the same log times.
        for topic in ("/robot/tcp", "/fusion/skeleton", "/scene"):
            live = received[topic]
            self.assertGreater(len(live), 1.5 * TOPICS[topic][1])
            times = np.array([t for t, _ in live]) / 1e9
            np.testing.assert_allclose(np.median(np.diff(times)),
                                       1 / TOPICS[topic][1], rtol=0.02)
            in_file = {round(t * 1e9): m for t, m in recorded[topic]}
            for log_time, message in live:
                self.assertEqual(message, in_file[log_time], topic)


if __name__ == "__main__":
    unittest.main()

"""Logs and views of a run: the MCAP channels and their rates, a log cut
off by a crash, the Meshcat HTML replay in a browser, the figures against
the log, and replaying a log."""

from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unittest

from mcap.reader import make_reader
import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams

from cell.assembly.scenario import load_scenario
from cell.assembly.simulation import simulate
from cell.human.operator import HUMAN_PHASES
from cell.logs.mcap_file import read_log
from cell.logs.plots import (
    distance_data,
    plot_distances,
    plot_repulsive_speed,
    plot_tcp_path,
    plot_workflow,
    separation_data,
    tcp_path_data,
    workflow_data,
)
from cell.logs.replay import compare_tcp, load_recording
from cell.logs.schemas import SCHEMAS, TOPICS
from cell.perception.wiring import perception_schedule
from cell.task.monitor import COLUMNS

ROOT = Path(__file__).resolve().parents[2]
C = {name: i for i, name in enumerate(COLUMNS)}
SECONDS = 24.0     # past the take-B evasion of the first cycle


class TestRunArtifacts(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.out = Path(tempfile.mkdtemp(prefix="hrc-cell-logs-"))
        cls.scenario = load_scenario(ROOT / "diagrams" / "responsive.yaml")
        cls.log_path = cls.out / "run.mcap"
        cls.html_path = cls.out / "run.html"
        cls.sim = simulate(cls.scenario, log_path=cls.log_path,
                           meshcat=Meshcat(MeshcatParams(port=0)),
                           html_path=cls.html_path, duration=SECONDS)
        cls.records = cls.sim.cell.monitor.log(cls.sim.context).array()
        cls.messages, cls.metadata = read_log(cls.log_path)

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.out, ignore_errors=True)

    def test_every_channel_with_its_schema_at_its_rate(self):
        with open(self.log_path, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            channels = {c.topic: c for c in summary.channels.values()}
            self.assertEqual(set(channels), set(TOPICS))
            for topic, (schema_name, rate) in TOPICS.items():
                schema = summary.schemas[channels[topic].schema_id]
                self.assertEqual(schema.name, schema_name)
                self.assertEqual(schema.encoding, "jsonschema")
                self.assertEqual(channels[topic].message_encoding, "json")
                self.assertIn(schema.name, SCHEMAS)
            counts = summary.statistics.channel_message_counts
            for topic, (_, rate) in TOPICS.items():
                count = counts[channels[topic].id]
                if rate is None:
                    self.assertGreater(count, 5, topic)
                else:
                    self.assertAlmostEqual(count, rate * SECONDS, delta=1.5,
                                           msg=topic)
            # The official reader decodes every message.
            n = sum(1 for _ in reader.iter_messages())
            self.assertEqual(n, sum(counts.values()))
        self.assertIn("yaml", self.metadata["scenario"])
        frame = self.messages["/kinect/slave/body"][-1][1]
        self.assertEqual(len(frame["positions"]), 25)
        self.assertTrue(set(frame["tracking"]) <= {0, 1, 2})

    def test_frame_ages_at_the_fusion_match_the_body_frames(self):
        # Each fused message's ages are its time minus the sample time of
        # the frame each sensor had handed over at that fusion tick (the
        # body channels, logged at the tick).
        _, delay = perception_schedule(
            self.scenario.kinects, self.scenario.fusion, self.scenario.seed)
        checked = 0
        for i, role in enumerate(("master", "slave")):
            frames = self.messages[f"/kinect/{role}/body"]
            times = np.array([t for t, _ in frames])
            for t, message in self.messages["/fusion/skeleton"]:
                k = int(np.argmin(np.abs(times - (t - delay))))
                frame = frames[k][1]
                if abs(times[k] - (t - delay)) > 1e-6 or \
                        frame["sample_time"] is None:
                    continue
                self.assertAlmostEqual(message["ages"][i],
                                       t - frame["sample_time"], places=6)
                checked += 1
        self.assertGreater(checked, SECONDS * 30)

    def test_html_replay_opens_on_the_cell_in_headless_chromium(self):
        browser = shutil.which("chromium") or shutil.which("chromium-browser")
        if not browser:
            self.skipTest("Debian's chromium is not installed (tools/test "
                          "installs it where it can)")
        page = self.html_path.read_text()
        self.assertIn(f"<title>{self.scenario.name}</title>", page)
        shot = self.out / "shot.png"
        subprocess.run(
            [browser, "--headless=new", "--no-sandbox", "--disable-gpu",
             "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
             "--window-size=960,600", "--virtual-time-budget=1500",
             f"--screenshot={shot}", self.html_path.as_uri()],
            capture_output=True, timeout=180)
        import matplotlib.image
        image = matplotlib.image.imread(shot)[:, :, :3] * 255
        r, g, b = image[..., 0], image[..., 1], image[..., 2]
        # The UR3's light-blue links (0.55, 0.7, 0.85 in the model) and the
        # operator's orange bones (0.9, 0.35, 0.2).
        robot = (abs(r - 140) < 35) & (abs(g - 178) < 35) & \
            (abs(b - 217) < 35) & (b - r > 45)
        operator = (abs(r - 230) < 40) & (abs(g - 89) < 45) & \
            (abs(b - 51) < 45)
        # The cell (table, zones, robot, operator) is what is coloured; the
        # background, the grid, the frusta and the labels are grey.
        coloured = image.max(axis=2) - image.min(axis=2) > 40
        rows, columns = np.nonzero(coloured)
        box = (np.ptp(rows) + 1) * (np.ptp(columns) + 1) / coloured.size
        print(f"\n  screenshot: {robot.sum()} robot-blue and "
              f"{operator.sum()} operator-orange pixels, the cell's box "
              f"{box:.0%} of the frame")
        self.assertGreater(robot.sum(), 300, "no robot in the page")
        self.assertGreater(operator.sum(), 100, "no operator in the page")
        self.assertGreater(box, 0.25, "the cell is too small to see")

    def test_html_replay_of_a_cycle_fits_in_10_mb(self):
        # Two replays of different spans give the page's fixed part and the
        # bytes per recorded second; a cycle of the paper's 112 s and the
        # operator's start delay, with a 10 % margin, under 10 MB.
        short = self.out / "short.html"
        simulate(self.scenario, meshcat=Meshcat(MeshcatParams(port=0)),
                 html_path=short, duration=2.0)
        per_second = (self.html_path.stat().st_size -
                      short.stat().st_size) / (SECONDS - 2.0)
        cycle = 1.1 * (112.0 + self.scenario.operator.start_delay)
        size = short.stat().st_size + per_second * (cycle - 2.0)
        print(f"\n  HTML replay: {per_second / 1e3:.0f} kB per second, "
              f"{size / 1e6:.1f} MB for {cycle:.0f} s")
        self.assertLess(size, 10e6)

    def test_figures_show_what_the_log_holds(self):
        figures = self.out / "figures"
        written = plot_repulsive_speed(self.scenario.avoidance, figures)
        written += plot_tcp_path(self.messages, figures)
        written += plot_workflow({"responsive": self.messages}, figures)
        written += plot_distances(self.messages, self.scenario.avoidance,
                                  figures)
        for path in written:
            self.assertGreater(path.stat().st_size, 1000, path)
        # Figure 10: its path deviates where the monitor measured it.
        t, actual, planned, deviation, repulsive = tcp_path_data(
            self.messages)
        rows = {round(r[C["time"]], 4): r for r in self.records}
        monitor = np.array([rows[round(x, 4)][C["path_deviation"]]
                            for x in t])
        np.testing.assert_allclose(deviation, monitor, atol=1e-9)
        peak = int(np.argmax(deviation))
        self.assertGreater(deviation[peak], 0.01)
        self.assertGreater(np.linalg.norm(repulsive[peak]), 0.02)
        # Figure 11: the operator's phases last what the operator planned.
        durations = self.sim.cell.operator.cycle_plan(0)[0]
        human = workflow_data(self.messages)["human"]
        for name, start, end, waiting, _ in human[:-1]:
            self.assertFalse(waiting)
            self.assertAlmostEqual(end - start,
                                   durations[HUMAN_PHASES.index(name)],
                                   delta=1e-6, msg=name)
        workflow = workflow_data(self.messages)
        self.assertFalse(workflow["complete"])          # 24 s: no cycle
        self.assertAlmostEqual(workflow["logged"], SECONDS, delta=0.05)
        # Distances: the monitor's numbers, S and S_p too.
        t, distance, clearance, _ = distance_data(self.messages)
        monitor = np.array([rows[round(x, 4)][C["clearance"]] for x in t])
        np.testing.assert_allclose(clearance, monitor, atol=1e-9)
        t, separation, protective = separation_data(self.messages)
        for name, drawn in (("separation", separation),
                            ("protective_distance", protective)):
            monitor = np.array([rows[round(x, 4)][C[name]] for x in t])
            # No skeleton: infinite in the records, null in the log.
            monitor[~np.isfinite(monitor)] = np.nan
            self.assertGreater(np.isfinite(monitor).sum(), len(t) / 2)
            np.testing.assert_allclose(drawn, monitor, atol=1e-9,
                                       err_msg=name)

    def test_replay_reproduces_the_robot_path(self):
        recording = load_recording(self.log_path)
        self.assertIsNone(recording.truncated_after)      # closed properly
        replayed = simulate(self.scenario, recording=recording,
                            duration=recording.duration)
        comparison = compare_tcp(recording,
                                 replayed.cell.monitor.log(replayed.context))
        print(f"\n  replay: TCP within {comparison['max'] * 1e3:.6f} mm of "
              f"the recording over {comparison['samples']} instants")
        self.assertGreater(comparison["samples"], 62.5 * (SECONDS - 1))
        self.assertLess(comparison["max"], 1e-6)


    def test_unusable_frames_are_dropped_counted_and_the_replay_goes_on(self):
        # Corrupt four of the master's frames the ways a tracker's stream
        # (or a bridge's bug) can: 24 joints, a missing field, an unknown
        # tracking state, a NaN sample time.
        recording = load_recording(self.log_path)
        frames = recording.messages["/kinect/master/body"]
        bad = [dict(frames[100][1]), dict(frames[101][1]),
               dict(frames[102][1]), dict(frames[103][1])]
        bad[0]["positions"] = bad[0]["positions"][:24]
        del bad[1]["tracking"]
        bad[2]["tracking"] = [7] * 25
        bad[3]["sample_time"] = float("nan")
        for i, message in enumerate(bad):
            frames[100 + i] = (frames[100 + i][0], message)
        replayed = simulate(self.scenario, recording=recording,
                            duration=recording.duration)
        master = replayed.cell.kinects[0]
        self.assertEqual(master.dropped, 4)
        self.assertIn("shape (24, 3)", master.first_problem)
        self.assertEqual(replayed.cell.kinects[1].dropped, 0)
        # Four frames of 720 missing (about 0.13 s of the master's view):
        # the robot's path is still the recording's within a millimetre.
        comparison = compare_tcp(recording,
                                 replayed.cell.monitor.log(replayed.context))
        self.assertLess(comparison["max"], 1e-3)


class TestCrashedLog(unittest.TestCase):
    def test_a_log_cut_by_a_crash_reads_up_to_the_cut(self):
        with tempfile.TemporaryDirectory() as out:
            log = Path(out) / "crash.mcap"
            process = subprocess.Popen(
                [sys.executable, "-m", "cell.cli", "simulate",
                 str(ROOT / "diagrams" / "responsive.yaml"), "-q", "--log",
                 str(log)], cwd=ROOT, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL)
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline and (
                    not log.exists() or log.stat().st_size < 1_500_000):
                time.sleep(0.2)
            process.send_signal(signal.SIGKILL)
            process.wait()
            messages, metadata = read_log(log)
            self.assertIn("scenario", metadata)
            times = [t for t, _ in messages["/robot/joints"]]
            print(f"\n  killed run: {log.stat().st_size} bytes, "
                  f"{len(times)} joint messages up to t = {times[-1]:.2f} s")
            self.assertGreater(len(times), 100)
            np.testing.assert_allclose(np.diff(times), 0.016, atol=1e-9)
            # The replay says the log was cut, and where.
            recording = load_recording(log)
            last = max(t for topic in messages.values() for t, _ in
                       topic[-1:])
            self.assertAlmostEqual(recording.truncated_after, last)


if __name__ == "__main__":
    unittest.main()

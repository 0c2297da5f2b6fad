"""The whole cell against the paper (§4): cycle times, the sequential
waits, the Figure 9/10 evasion, no contact, determinism, and the committed
system graphs."""

from pathlib import Path
import unittest

import numpy as np
from pydrake.systems.analysis import Simulator

from cell.assembly.diagram import build_cell
from cell.assembly.scenario import load_scenario
from cell.assembly.simulation import simulate
from cell.human.operator import HUMAN_PHASES
from cell.logs.graph import system_graph
from cell.task.monitor import COLUMNS
from cell.task.sequencer import ROBOT_OPERATIONS
from tests.system.shared_runs import LONG, paper_cycle

ROOT = Path(__file__).resolve().parents[2]
C = {name: i for i, name in enumerate(COLUMNS)}
TAKE_B = HUMAN_PHASES.index("take_B")
PLACE_A = ROBOT_OPERATIONS.index("place_a_A")


class TestPaperCell(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.runs = {}
        for mode in ("responsive", "sequential"):
            scenario, summary, records, cls.layout = paper_cycle(mode)
            cls.runs[mode] = (scenario, summary, records)
        r, s = (cls.runs[m][1] for m in ("responsive", "sequential"))
        print(f"\n  responsive {r.mean_cycle_time:.1f} s, sequential "
              f"{s.mean_cycle_time:.1f} s, waits "
              f"{s.cycles[0]['human_waits']}, RTF "
              f"{r.real_time_factor:.2f} / {s.real_time_factor:.2f}")

    def test_responsive_cycle_time(self):
        summary = self.runs["responsive"][1]
        self.assertEqual(len(summary.cycles), 1)
        self.assertAlmostEqual(summary.mean_cycle_time, 112.0,
                               delta=0.05 * 112)

    def test_sequential_cycle_time_and_its_waits(self):
        summary = self.runs["sequential"][1]
        self.assertAlmostEqual(summary.mean_cycle_time, 138.0,
                               delta=0.05 * 138)
        waits = summary.cycles[0]["human_waits"]
        self.assertEqual(set(waits), {"take_B", "take_C"})
        self.assertAlmostEqual(waits["take_B"], 23.0, delta=3.0)
        self.assertAlmostEqual(waits["take_C"], 3.0, delta=2.0)
        responsive = self.runs["responsive"][1].cycles[0]["human_waits"]
        self.assertEqual(responsive, {})

    def test_saving(self):
        r = self.runs["responsive"][1].mean_cycle_time
        s = self.runs["sequential"][1].mean_cycle_time
        self.assertAlmostEqual(100 * (s - r) / s, 18.0, delta=3.0)

    def test_figure_9_evasion_near_p_B(self):
        scenario, summary, data = self.runs["responsive"]
        t = data[:, C["time"]]
        take_b = (data[:, C["human_phase"]] == TAKE_B) & \
            (data[:, C["human_cycle"]] == 0)
        placing = data[:, C["robot_operation"]] == PLACE_A
        overlap = take_b & placing
        self.assertGreater(overlap.sum(), 0, "take B while placing a->A")
        window = placing & (t > t[take_b][0] - 1) & (t < t[take_b][-1] + 2)
        deviation = data[:, C["path_deviation"]]
        peak = np.flatnonzero(window)[np.argmax(deviation[window])]
        tcp = data[peak, C["tcp_x"]:C["tcp_z"] + 1]
        repulsive = data[peak, C["rep_tcp_x"]:C["rep_tcp_z"] + 1]
        print(f"\n  Figure 10: largest deviation {deviation[peak] * 1e3:.1f} "
              f"mm at t = {t[peak]:.2f} s, TCP {np.round(tcp, 3)}, "
              f"repulsive {np.round(repulsive, 3)} m/s")
        self.assertGreater(deviation[peak], 0.005)
        p_B = self.layout.slots["B"]
        self.assertLess(abs(tcp[1] - p_B[1]), 0.08)        # near p_B
        self.assertLess(tcp[0], p_B[0])                    # bent backwards
        self.assertLess(repulsive[0], 0.0)                 # away from hand
        self.assertGreater(np.linalg.norm(repulsive), 0.02)
        # Then back on the planned path: it reaches p_A and descends there
        # (segment 4 of place a->A starts at p_A).
        descent = np.flatnonzero(placing & (t > t[peak]) &
                                 (data[:, C["robot_segment"]] == 4))
        self.assertGreater(len(descent), 0)
        first = descent[0]
        p_A = np.array([*self.layout.slots["A"][:2],
                        scenario.task.path_height])
        tcp = data[first, C["tcp_x"]:C["tcp_z"] + 1]
        self.assertLess(deviation[first], 0.003)
        self.assertLess(np.linalg.norm(tcp - p_A), 0.02)

    def test_e_series_plant_gives_the_cb3_cell(self):
        # The scenarios model the paper's CB3 (8 ms servo); an e-Series
        # (2 ms) runs the same cell: the same Figure 10 evasion and the
        # same path, within the tracking of the two servos (the default
        # tier runs through the first place at A; the long tier the whole
        # cycle, and compares the cycle times).
        scenario, cb3, cb3_data = self.runs["responsive"]
        self.assertEqual(scenario.robot.time_step, 0.008)
        placing = cb3_data[:, C["robot_operation"]] == PLACE_A
        span = None if LONG else cb3_data[placing, C["time"]].max() + 1.0
        run = simulate(load_scenario(ROOT / "diagrams" / "responsive.yaml",
                                     ["robot.time_step=0.002"]), cycles=1,
                       duration=span)
        e_data = run.cell.monitor.log(run.context).array()

        def deviation(data):
            placing = data[:, C["robot_operation"]] == PLACE_A
            return data[placing, C["path_deviation"]].max()
        print(f"\n  CB3 8 ms: deviation {deviation(cb3_data) * 1e3:.1f} mm;"
              f" e-Series 2 ms: {deviation(e_data) * 1e3:.1f} mm, RTF "
              f"{run.summary.real_time_factor:.2f}")
        self.assertAlmostEqual(deviation(cb3_data), deviation(e_data),
                               delta=0.003)
        # The same TCP path at the monitor's common instants.
        shared = min(len(e_data), len(cb3_data))
        np.testing.assert_allclose(cb3_data[:shared, C["time"]],
                                   e_data[:shared, C["time"]])
        tcp = slice(C["tcp_x"], C["tcp_z"] + 1)
        gap = np.linalg.norm(cb3_data[:shared, tcp] - e_data[:shared, tcp],
                             axis=1)
        print(f"  the two TCP paths: {gap.max() * 1e3:.1f} mm apart at most "
              f"over {e_data[shared - 1, C['time']]:.0f} s")
        self.assertLess(gap.max(), 0.01)
        if LONG:
            e = run.summary
            print(f"  cycle: CB3 {cb3.mean_cycle_time:.2f} s, e-Series "
                  f"{e.mean_cycle_time:.2f} s")
            self.assertAlmostEqual(e.mean_cycle_time, 112.0,
                                   delta=0.05 * 112)
            self.assertAlmostEqual(cb3.mean_cycle_time, e.mean_cycle_time,
                                   delta=0.5)

    def test_no_contact(self):
        # Measured, not the stop rule restated: the true clearance of the
        # body and robot capsules, and the arm's measured joint speeds.
        for mode, (scenario, summary, data) in self.runs.items():
            self.assertGreater(summary.min_clearance, 0.0, mode)
            self.assertGreater(data[:, C["clearance"]].min(), 0.0, mode)
            self.assertEqual(summary.contacts_while_moving["count"], 0, mode)
            self.assertGreater(np.max(data[:, C["max_joint_speed"]]), 0.1)
            self.assertEqual(summary.fail_closed_stops["count"], 0, mode)

    def test_paper_mode_shows_its_ssm_violations(self):
        # The paper's fixed rho does not respect SSM (paper §4): S_p is
        # computed and the violations counted, but the robot is not
        # slowed; the cycle time stays the paper's (test above).
        summary = self.runs["responsive"][1]
        print(f"\n  paper mode: {summary.ssm_violations} S_p violations, "
              f"min S {summary.min_separation:.3f} m")
        self.assertGreater(summary.ssm_violations["count"], 0)
        self.assertEqual(summary.ssm_stops["count"], 0)


class TestDeterminism(unittest.TestCase):
    def run_for(self, seconds, seed):
        scenario = load_scenario(ROOT / "diagrams" / "responsive.yaml",
                                 [f"seed={seed}"])
        cell = build_cell(scenario)
        simulator = Simulator(cell.diagram)
        context = simulator.get_mutable_context()
        cell.initialize(context)
        simulator.AdvanceTo(seconds)
        fused = cell.fusion.GetOutputPort("fused").Eval(
            cell.fusion.GetMyContextFromRoot(context))
        return cell.monitor.log(context).array(), fused.positions

    def test_same_seed_same_run(self):
        a_log, a_fused = self.run_for(6.0, 5)
        b_log, b_fused = self.run_for(6.0, 5)
        c_log, c_fused = self.run_for(6.0, 6)
        np.testing.assert_array_equal(a_log, b_log)
        np.testing.assert_array_equal(a_fused, b_fused)
        self.assertFalse(np.array_equal(a_fused, c_fused))


class TestSystemGraphs(unittest.TestCase):
    def test_committed_graphs_are_current(self):
        for mode in ("responsive", "sequential"):
            scenario = load_scenario(ROOT / "diagrams" / f"{mode}.yaml")
            committed = (ROOT / "diagrams" / f"{mode}.dot").read_text()
            self.assertEqual(
                committed, system_graph(build_cell(scenario).diagram),
                f"diagrams/{mode}.dot is stale: run `hrc-cell graph "
                f"diagrams/{mode}.yaml`")

    def test_graph_has_the_paper_components(self):
        scenario = load_scenario(ROOT / "diagrams" / "responsive.yaml")
        dot = system_graph(build_cell(scenario).diagram)
        for name in ("operator", "kinect_master", "kinect_slave", "fusion",
                     "avoidance", "ur3_station", "task", "monitor"):
            self.assertIn(f"name={name}", dot)


if __name__ == "__main__":
    unittest.main()

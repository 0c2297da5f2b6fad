"""The commands of the real cell: run against a UR3 over RTDE, a body-tracker
PC's Kinect node, CurveZMQ keys, the UR3 emulator."""

import sys
import time

from cell.cli import options
from cell.cli.results import requested
from cell.core.errors import CellInputError

# [s] of a real-time run between two checks for Ctrl-C or SIGTERM (the arm
# stays under the controller until then).
REAL_TIME_CHUNK = 0.25


class StopSignals:
    """Ctrl-C and SIGTERM as a flag that the run loops check between their
    steps (callable: whether one came), installed for the program's life:
    a signal then never lands inside a compiled kernel or a Drake
    callback, and the program ends with the robot stopped wherever it
    arrives."""

    def __init__(self):
        import signal
        self.received = None
        for number in (signal.SIGINT, signal.SIGTERM):
            signal.signal(number, self._receive)

    def _receive(self, number, frame):
        self.received = number

    def __call__(self):
        return self.received is not None


def command_run(args):
    from cell.perception.body_stream import FrameReceiver
    from cell.robot.rtde_station import stop_robots
    stop = StopSignals()
    args.set = list(args.set or []) + ["robot.interface=rtde",
                                        f"robot.host={args.robot}"]
    scenario = options.load(args.scenario, args)
    if args.keys and not args.skeletons:
        raise CellInputError(args.keys, "--keys secures --skeletons")
    options.warm_up(scenario)
    policy = _request_real_time(args)
    receivers = None
    if args.skeletons:
        receivers = [FrameReceiver(endpoint, kinect.name, args.keys)
                     for endpoint, kinect in zip(args.skeletons,
                                                 scenario.kinects)]
    log = options.log_path(args, scenario)
    if log:
        print(f"logging to {log}", file=sys.stderr)
    live = options.live_view(args)
    try:
        run = options.run_cell(scenario, args.quiet, log_path=log,
                               realtime=True, wall_time=args.wall_time,
                               go_home=args.go_home, skeletons=receivers,
                               live=live, stop_requested=stop,
                               chunk=REAL_TIME_CHUNK)
    except CellInputError:
        # A signal that lands while the robot connects interrupts its
        # socket read: that is the stop asked for, not a missing robot.
        if not stop():
            raise
    finally:
        stop_robots()
        for receiver in receivers or ():
            receiver.close()
        options.close(live)
    if stop():
        print("hrc-cell: interrupted; the robot was stopped (speedStop)",
              file=sys.stderr)
        return 130
    loop = run.cell.station.control_loop()
    jitter, latency = loop["jitter"], loop["latency"]
    options.print_summary(run.summary)
    print(f"control loop (RTDE, 62.5 Hz)       jitter p99 "
          f"{jitter['p99'] * 1e3:.2f} ms over {jitter['count']} periods")
    print(f"frame sample to speedJ             latency p99 "
          f"{latency['p99'] * 1e3:.1f} ms over {latency['count']} commands")
    print(f"scheduling                         {policy}")
    streams = {r.sensor: r.counts() for r in receivers or ()}
    for sensor, counts in streams.items():
        print(f"{sensor + ' stream':34s} " + ", ".join(
            f"{v} {k.replace('_', ' ')}" for k, v in counts.items()))
    if log:
        print(f"\nMCAP log (open it in Foxglove): {log}")
    if args.json:
        extra = {"streams": streams} if receivers else {}
        options.write_result(
            args.json, "run", scenario,
            requested(args.cycles or scenario.cycles,
                           wall_time=args.wall_time),
            summary=run.summary.to_dict(),
            control_loop=dict(loop, scheduling=policy), **extra)
        print(f"\nsummary written to {args.json}")
    return 0


def command_kinect_node(args):
    from cell.perception.body_stream import FramePublisher
    from cell.realtime.kinect_node import (
        replayed_frames,
        sensor_index,
        simulated_frames,
        stream,
    )
    scenario = options.load(args.scenario, args)
    index = sensor_index(scenario, args.sensor)
    stop = StopSignals()
    options.warm_up(scenario)
    frames = (simulated_frames(scenario, index) if args.simulate else
              replayed_frames(args.replay, scenario, index))
    publisher = FramePublisher(args.publish, args.sensor, args.keys)
    epoch = time.time() if args.epoch is None else args.epoch
    print(f"kinect-node {args.sensor}: "
          f"{'simulating' if args.simulate else 'replaying ' + args.replay}"
          f", publishing on {args.publish}"
          f"{' (CurveZMQ)' if args.keys else ''}, time zero at Unix "
          f"{epoch:.3f}. Ctrl-C stops.", flush=True)
    try:
        sent, skipped = stream(frames, publisher, epoch, args.wall_time,
                               stop_requested=stop)
    finally:
        publisher.close()
    print(f"kinect-node {args.sensor}: {sent} frames sent, {skipped} "
          "overdue skipped")
    return 0


def command_keys(args):
    from cell.perception.body_stream import create_keys
    scenario = options.load(args.scenario, args)
    for path in create_keys(args.directory,
                            [k.name for k in scenario.kinects]):
        print(f"{path} (public: {path.with_suffix('.key').name})")
    print("Each PC keeps its own .key_secret; the fusion PC needs the "
          "sensors' .key files, each sensor PC fusion.key.")
    return 0


def command_ur_emulator(args):
    import signal
    import threading

    from cell.assembly.checks import home_configuration
    from cell.robot.ur_emulator.controller import CONTROLLER_VERSION
    from cell.robot.ur_emulator.server import (
        DASHBOARD_PORT,
        RTDE_PORT,
        SCRIPT_PORT,
        UrEmulator,
    )
    scenario = options.load(args.scenario, args)
    options.warm_up(scenario)
    policy = _request_real_time(args)
    emulator = UrEmulator(scenario.robot,
                          scenario.resolve(scenario.model_directives),
                          home_configuration(scenario), args.host)
    try:
        emulator.start()
    except OSError as e:
        raise CellInputError(f"{args.host}", f"cannot serve the UR ports: "
                             f"{e}") from None
    version = ".".join(str(v) for v in CONTROLLER_VERSION[:3])
    print(f"UR3 emulator (PolyScope {version}, "
          f"{1 / scenario.robot.time_step:.0f} Hz) on {args.host}: RTDE "
          f"{RTDE_PORT}, dashboard {DASHBOARD_PORT}, script {SCRIPT_PORT}; "
          f"the arm at the scenario's home; {policy}. Ctrl-C stops.",
          flush=True)
    done = threading.Event()
    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, lambda *_: done.set())
    done.wait(args.wall_time)
    emulator.stop()
    return 0


def _real_time_option(p):
    from cell.core.scheduling import RECOMMENDED_PRIORITY
    p.add_argument("--priority", type=options.count(0), default=0,
                   metavar="P",
                   help=f"ask for SCHED_FIFO at priority P (1-99; ur_rtde "
                        f"recommends {RECOMMENDED_PRIORITY}) and locked memory "
                        "for a PC that runs only the cell (a refusal is "
                        "reported and the run goes on); 0, the default, "
                        "does not ask")


def _request_real_time(args):
    """SCHED_FIFO and locked memory at --priority (0: not asked); prints
    what the OS refused. Returns the policy the program runs under."""
    from cell.core.scheduling import request_real_time, scheduling_policy
    if args.priority:
        if args.priority > 99:
            raise CellInputError("--priority", f"{args.priority}: a "
                                 "SCHED_FIFO priority is 1-99")
        for sentence in request_real_time(args.priority):
            print(f"hrc-cell: real-time scheduling refused: {sentence}; "
                  "running without it", file=sys.stderr)
    return scheduling_policy()


def add_parsers(commands):
    """Adds this group's commands to the `commands` subparsers."""
    p = commands.add_parser(
        "run", help="the cell in real time, driving a UR3 over RTDE",
        description="Runs the cell in wall-clock time against a UR3 (or "
                    "`hrc-cell ur-emulator`) at --robot, over RTDE with "
                    "ur_rtde: the simulated operator and Kinects, the "
                    "fusion, controller, task and monitor in this process, "
                    "speedJ at 62.5 Hz. The same summary, JSON and MCAP as "
                    "simulate, and the control loop's jitter. The robot "
                    "must be at the scenario's home (--go-home moves it, "
                    "slowly). Ctrl-C or SIGTERM: speedStop, then exit.")
    p.add_argument("scenario", help="scenario YAML, e.g. "
                                    "diagrams/responsive.yaml")
    p.add_argument("--robot", required=True, metavar="HOST",
                   help="the UR controller's address")
    p.add_argument("--go-home", action="store_true",
                   help="move a robot that is not at home there (moveJ at "
                        "0.2 rad/s) instead of refusing")
    p.add_argument("--wall-time", type=options.positive, metavar="S",
                   help="stop after S seconds of wall-clock time (default: "
                        "when the cycles are done)")
    _real_time_option(p)
    p.add_argument("--json", metavar="FILE",
                   help="also write the summary as JSON")
    p.add_argument("--log", nargs="?", const="auto", metavar="FILE.mcap",
                   help="record an MCAP log (default file: "
                        "runs/NAME-seedS-TIME.mcap)")
    options.foxglove_option(p)
    p.add_argument("--skeletons", nargs=2, metavar="ENDPOINT",
                   help="the body trackers' streams, tcp://HOST:PORT each, "
                        "in the scenario's kinects order (`hrc-cell "
                        "kinect-node` or a bridge in its schema); default: "
                        "the operator and Kinects simulated in-process")
    p.add_argument("--keys", metavar="DIR",
                   help="CurveZMQ keys (`hrc-cell keys`): accept only the "
                        "sensors' keys on --skeletons")
    options.scenario_options(p)
    p.set_defaults(run=command_run)

    p = commands.add_parser(
        "kinect-node", help="a body-tracker PC: one sensor's frames over "
                            "ZeroMQ",
        description="Publishes one Kinect's body frames (the BodyFrame "
                    "schema of docs/log-schema.md with Unix times, a "
                    "sequence number and the send time) over ZeroMQ PUB at "
                    "--publish, at the wall-clock times they are "
                    "delivered: simulated (the scenario's operator seen by "
                    "this sensor alone; no robot here, so the operator is "
                    "open-loop) or replayed from a log. `hrc-cell run "
                    "--skeletons` subscribes.")
    p.add_argument("scenario", help="scenario YAML, e.g. "
                                    "diagrams/responsive.yaml")
    p.add_argument("--sensor", required=True, metavar="NAME",
                   help="the scenario's Kinect to be (e.g. master, slave)")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--simulate", action="store_true",
                        help="simulate the operator and this sensor")
    source.add_argument("--replay", metavar="LOG.mcap",
                        help="send this sensor's frames of a log")
    p.add_argument("--publish", required=True, metavar="tcp://HOST:PORT",
                   help="where to publish (bound here)")
    p.add_argument("--keys", metavar="DIR",
                   help="CurveZMQ keys (`hrc-cell keys`): publish with "
                        "this sensor's key, to the keys in DIR only")
    p.add_argument("--epoch", type=float, metavar="UNIX_S",
                   help="the Unix time of the operator's (or log's) time "
                        "zero (default: now); simulated nodes of one "
                        "operator need the same epoch")
    p.add_argument("--wall-time", type=options.positive, metavar="S",
                   help="stop after S wall-clock seconds of frames from the "
                        "epoch (default: never)")
    options.scenario_options(p, cycles=False)
    p.set_defaults(run=command_kinect_node)

    p = commands.add_parser(
        "keys", help="make CurveZMQ keys for the sensors and the fusion",
        description="Writes a CurveZMQ key pair for the fusion PC "
                    "(fusion.key, fusion.key_secret) and for each sensor "
                    "of the scenario (NAME.key, NAME.key_secret) into DIR, "
                    "keeping any already there. Give each PC its own "
                    "secret file and the others' public .key files.")
    p.add_argument("directory", metavar="DIR",
                   help="folder for the key files (made if missing)")
    options.optional_scenario(p)
    options.scenario_options(p, cycles=False)
    p.set_defaults(run=command_keys)

    p = commands.add_parser(
        "ur-emulator", help="a simulated UR3 behind UR's RTDE, dashboard "
                            "and script ports",
        description="Serves the scenario's simulated UR3 (the station's "
                    "MultibodyPlant, in real time at the servo rate) "
                    "behind the interfaces ur_rtde uses: RTDE on 30004, "
                    "the dashboard server on 29999, the script port "
                    "30003, as a CB3 with PolyScope 3.15. For testing "
                    "hrc-cell's RTDE path and any ur_rtde client without "
                    "a robot.")
    options.optional_scenario(p)
    p.add_argument("--host", default="127.0.0.1",
                   help="the address to serve on (default 127.0.0.1)")
    p.add_argument("--wall-time", type=options.positive, metavar="S",
                   help="stop after S seconds of wall-clock time (default: "
                        "until Ctrl-C)")
    _real_time_option(p)
    options.scenario_options(p, cycles=False)
    p.set_defaults(run=command_ur_emulator)

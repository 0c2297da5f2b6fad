"""A simulated UR3 behind a UR controller's own interfaces, in real time:
RTDE on port 30004 (protocol 2, 125 Hz as a CB3), the dashboard server on
29999 and the script port 30003, enough for ur_rtde's RTDEReceiveInterface
and RTDEControlInterface.

The arm is the cell's UR3 station (the MultibodyPlant with its PD servos),
stepped one 8 ms servo period per tick of a deadline loop. The emulator
does what ur_rtde's control script does on a real controller: it reads the
command register the client writes (input_int_register_0 and the double
registers), answers "ready" (1) and "done" (2) in output_int_register_0,
and carries out speedJ (UR's speedj: the leading axis ramps at the given
acceleration, the others scaled to arrive with it), speedStop, stopJ,
moveJ (a synchronized trapezoid), servoJ (tracking the target over its
time), the RTDE watchdog and stopScript. A command it does not emulate
stops the script with a logged error, as a URScript error stops a real
program. A joint that would pass its limit protective-stops the arm until
the dashboard's "unlock protective stop". A client whose connection drops
leaves the arm ramping to a stop (on a real UR, that needs ur_rtde's
setWatchdog; hrc-cell's RTDE station always sets it). A malformed packet
closes only its connection, logged.

The package: arm.py (the simulated arm and its motions), controller.py
(the emulated controller and its command registers), sessions.py (one
session per client connection: RTDE, dashboard, script) and server.py
(the ports and the deadline loop)."""

"""Real-time scheduling for the programs that keep a control loop (`run`
and `ur-emulator`, with --priority): the process under SCHED_FIFO at a
priority, so that the other programs on the PC cannot delay a control
period, and its memory locked (mlockall), so that a page fault cannot;
ur_rtde asks the same of its clients. It is for a PC that runs the cell
alone: SCHED_FIFO threads of one priority do not share a core, so several
real-time programs on one small machine can hold each other up. Where
the OS refuses (no CAP_SYS_NICE, a container, a memory-lock limit), the
program says so once and runs as before."""

import ctypes
import ctypes.util
import logging
import os

_log = logging.getLogger(__name__)

# ur_rtde's examples run their control threads at SCHED_FIFO 80; the
# kernel's own threads that must not wait for ours run at 99.
RECOMMENDED_PRIORITY = 80
# mlockall's flags (sys/mman.h): the pages mapped now and those to come.
_MCL_CURRENT, _MCL_FUTURE = 1, 2


def request_real_time(priority=RECOMMENDED_PRIORITY):
    """Asks for SCHED_FIFO at `priority` (1-99) and locked memory for this
    process (the threads it starts later inherit the policy). Returns
    what was refused, as sentences (empty when both were granted); each
    refusal is also logged as a warning."""
    refused = []
    if not 1 <= priority <= 99:
        raise ValueError(f"a SCHED_FIFO priority is 1-99, not {priority}")
    if not hasattr(os, "sched_setscheduler"):
        refused.append("SCHED_FIFO: this OS has no sched_setscheduler")
    else:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO,
                                  os.sched_param(priority))
        except OSError as e:
            refused.append(f"SCHED_FIFO {priority}: {e.strerror} (it needs "
                           "CAP_SYS_NICE or an rtprio limit, e.g. "
                           "/etc/security/limits.conf)")
    path = ctypes.util.find_library("c")
    libc = ctypes.CDLL(path, use_errno=True) if path else None
    if libc is None or not hasattr(libc, "mlockall"):
        refused.append("mlockall: no C library with mlockall")
    elif libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
        refused.append(f"mlockall: {os.strerror(ctypes.get_errno())} (it "
                       "needs CAP_IPC_LOCK or a memlock limit above the "
                       "program's size)")
    for sentence in refused:
        _log.warning("real-time scheduling refused: %s; running without "
                     "it", sentence)
    return refused


def scheduling_policy():
    """This process's policy and priority, e.g. "SCHED_FIFO 80" or
    "SCHED_OTHER"."""
    if not hasattr(os, "sched_getscheduler"):
        return "unknown"
    policy = os.sched_getscheduler(0)
    names = {os.SCHED_OTHER: "SCHED_OTHER", os.SCHED_FIFO: "SCHED_FIFO",
             os.SCHED_RR: "SCHED_RR"}
    name = names.get(policy, str(policy))
    if policy in (os.SCHED_FIFO, os.SCHED_RR):
        name += f" {os.sched_getparam(0).sched_priority}"
    return name


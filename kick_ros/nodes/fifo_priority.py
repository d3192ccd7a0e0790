"""SCHED_FIFO for the calling thread, as ros2_control's controller_manager asks for its
update loop: a thread that must run within a millisecond of its wake-up on a shared machine.

Linux applies ``sched_setscheduler(0, ...)`` to the calling thread only. It needs
CAP_SYS_NICE or an rtprio limit (``/etc/security/limits.conf``: ``@realtime - rtprio 99``);
refused, the thread stays at normal priority and the caller reports why.
"""
from __future__ import annotations

import os

__all__ = ["DDS_THREAD_PREFIXES", "take_fifo", "take_fifo_for_dds_threads"]


def take_fifo(priority: int) -> str | None:
    """Put the calling thread under SCHED_FIFO ``priority`` (1-99; 0 or less: nothing);
    None, or why it was refused (one line)."""
    if priority <= 0:
        return None
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
    except (OSError, AttributeError) as exc:
        return (f"SCHED_FIFO priority {priority} refused "
                f"({getattr(exc, 'strerror', None) or exc}); normal scheduling")
    return None


#: Fast DDS's thread names (its threading model, 2.13+): reception threads of the UDP and
#: shared-memory transports, and the participant's event thread (heartbeats, ACKNACKs).
DDS_THREAD_PREFIXES = ("dds.udp.", "dds.shm.", "dds.ev.")


def take_fifo_for_dds_threads(priority: int) -> tuple[int, str | None]:
    """Put this process's Fast DDS reception and event threads under SCHED_FIFO
    ``priority``: a request waits in them before any of this process's threads can take
    it (measured, at normal priority on a loaded machine: p99 4 ms from the writer to the
    reader's history). Threads created later (a new locator) keep normal priority.
    Returns how many threads it set, and why it stopped (None: no refusal)."""
    if priority <= 0:
        return 0, None
    done = 0
    try:
        tasks = os.listdir("/proc/self/task")
    except OSError as exc:
        return 0, f"no /proc/self/task ({exc.strerror}); Fast DDS threads at normal priority"
    for tid in tasks:
        try:
            with open(f"/proc/self/task/{tid}/comm") as fh:
                name = fh.read().strip()
        except OSError:
            continue                                   # ended meanwhile
        if name.startswith(DDS_THREAD_PREFIXES):
            try:
                os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(int(priority)))
            except (OSError, AttributeError) as exc:
                return done, (f"SCHED_FIFO priority {priority} for {name} refused "
                              f"({getattr(exc, 'strerror', None) or exc})")
            done += 1
    return done, None

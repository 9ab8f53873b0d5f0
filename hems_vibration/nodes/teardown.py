"""A deadline on the middleware teardown of a node process: past it, the process exits with its code.

Why: Jazzy's Fast DDS can deadlock while a participant's entities are destroyed
(``rcl_node_fini`` inside ``Node.destroy_node``, or the context's finalisation
at interpreter exit) when its peers leave at the same moment. Measured here:
about one in a hundred simultaneous SIGINT stops of advisor, rater and vehicle on
a loaded 2-core machine left the rater in ``destroy_node`` for more than 20 s,
until SIGKILL. The blocked call holds Python's GIL, so no Python thread,
timer or signal handler can end it. Everything of ours is closed before the
teardown starts (the MCAP log finished, the last messages acknowledged), so an
exit at that point loses nothing; without the deadline the user needs ``kill -9``.

The deadline is a POSIX timer whose notification thread calls ``_exit(code)``
directly: C code, no GIL needed. Shortly before it, :mod:`faulthandler` dumps the
Python stacks to stderr, so a hang is visible, not silent. Where the timer cannot
be made (not glibc, or a big-endian machine, see :func:`_posix_exit_timer`),
faulthandler's own watchdog exits instead, with status 1.
"""

from __future__ import annotations

import ctypes
import faulthandler
import sys

#: s the DDS teardown of a node process may take (it takes ~0.05 s; launch escalates to SIGTERM after 5 s)
TEARDOWN_DEADLINE_S = 4.0
#: the Python stacks are dumped this long before the exit
_DUMP_LEAD_S = 0.5

_SIGEV_THREAD = 2
_CLOCK_MONOTONIC = 1


class _SigEvent(ctypes.Structure):
    # glibc's struct sigevent (64 bytes): the union sigval, signo, notify, then the
    # SIGEV_THREAD pair (function, attributes) of the padded union
    _fields_ = [("sigev_value", ctypes.c_void_p), ("sigev_signo", ctypes.c_int), ("sigev_notify", ctypes.c_int),
                ("sigev_notify_function", ctypes.c_void_p), ("sigev_notify_attributes", ctypes.c_void_p),
                ("_pad", ctypes.c_int * 8)]


class _TimeSpec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class _ITimerSpec(ctypes.Structure):
    _fields_ = [("it_interval", _TimeSpec), ("it_value", _TimeSpec)]


def _posix_exit_timer(code: int, seconds: float) -> bool:
    """Arm a one-shot CLOCK_MONOTONIC timer that calls ``_exit(code)`` in its own thread; False if it cannot."""
    if sys.byteorder != "little" or not sys.platform.startswith("linux") or ctypes.sizeof(_SigEvent) != 64:
        return False  # sival_int is read from the low bytes of the union
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        timer_create, timer_settime, exit_fn = libc.timer_create, libc.timer_settime, libc._exit
    except (OSError, AttributeError):
        return False
    timer_create.argtypes = [ctypes.c_int, ctypes.POINTER(_SigEvent), ctypes.POINTER(ctypes.c_void_p)]
    timer_settime.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(_ITimerSpec), ctypes.c_void_p]
    # _exit(int) called as notify_function(union sigval): the union is passed in the first integer
    # register, whose low 32 bits are sival_int (x86-64 and aarch64 ABIs)
    ev = _SigEvent(sigev_value=int(code) & 0xFF, sigev_notify=_SIGEV_THREAD,
                   sigev_notify_function=ctypes.cast(exit_fn, ctypes.c_void_p).value)
    timer = ctypes.c_void_p()
    if timer_create(_CLOCK_MONOTONIC, ctypes.byref(ev), ctypes.byref(timer)) != 0:
        return False
    whole = int(seconds)
    spec = _ITimerSpec(it_value=_TimeSpec(whole, int((seconds - whole) * 1e9)))
    return timer_settime(timer, 0, ctypes.byref(spec), None) == 0


def exit_by_deadline(code: int, seconds: float = TEARDOWN_DEADLINE_S) -> None:
    """From now on the process ends within ``seconds`` with status ``code``, however it is blocked.

    Call once our own resources are closed, just before the middleware teardown; never
    disarmed (the context's finalisation at interpreter exit can block as well). A normal
    exit before the deadline is unaffected.
    """
    seconds = max(float(seconds), 2 * _DUMP_LEAD_S)
    sys.stdout.flush()
    sys.stderr.flush()
    if _posix_exit_timer(code, seconds):
        faulthandler.dump_traceback_later(seconds - _DUMP_LEAD_S, exit=False)
    else:
        faulthandler.dump_traceback_later(seconds, exit=True)

"""Sim time as integer nanoseconds, and its ``builtin_interfaces/Time`` (sec, nanosec) form.

The simulation counts steps k and holds t_k = k * dt_ns as an **integer** number of nanoseconds
(:func:`time_ns_from_step`), so a long run never drifts the way summing float dt does.
:func:`sec_nanosec_from_ns` / :func:`ns_from_stamp` convert exactly; the float-second forms round
to the nearest nanosecond and so round-trip exactly while a float second still resolves a
nanosecond (|t| < 2**22 s, 48 days).

``builtin_interfaces/Time`` holds ``int32 sec`` and ``uint32 nanosec`` with sec = floor(t / 1 s),
0 <= nanosec < 1e9: :func:`sec_nanosec_from_ns` is the one place that checks the int32 range, for
the typed messages (panto_msgs_py.ros_convert) and the CDR bytes (panto_msgs_py.cdr) alike.
"""
import math
import operator

NS_PER_S = 1_000_000_000
INT32_MIN, INT32_MAX = -2 ** 31, 2 ** 31 - 1


def time_ns_from_step(k, dt_ns):
    """t_k = k * dt_ns in integer nanoseconds (both arguments must be integers)."""
    return operator.index(k) * operator.index(dt_ns)


def ns_from_seconds(t_s):
    """Nearest integer nanosecond to ``t_s`` seconds, without the error of ``t_s * 1e9``."""
    t_s = float(t_s)
    if not math.isfinite(t_s):
        raise ValueError(f'time {t_s!r} s is not finite')
    whole = math.floor(t_s)
    # t_s - whole is exact in binary floating point; only the fraction is scaled and rounded.
    return int(whole) * NS_PER_S + round((t_s - whole) * NS_PER_S)


def seconds_from_ns(t_ns):
    """``t_ns`` as float seconds, correctly rounded (int / float true division)."""
    return operator.index(t_ns) / NS_PER_S


def sec_nanosec_from_ns(t_ns):
    """``(sec, nanosec)`` of integer nanoseconds as builtin_interfaces/Time holds them (int32 checked)."""
    sec, nanosec = divmod(operator.index(t_ns), NS_PER_S)
    if not INT32_MIN <= sec <= INT32_MAX:
        raise ValueError(f'time {t_ns} ns does not fit builtin_interfaces/Time (int32 seconds)')
    return sec, nanosec


def ns_from_sec_nanosec(sec, nanosec):
    """Integer nanoseconds of a (sec, nanosec) pair."""
    return int(sec) * NS_PER_S + int(nanosec)


def ns_from_stamp(stamp):
    """Integer nanoseconds of a ``builtin_interfaces/Time`` (or any object with sec/nanosec)."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def seconds_from_stamp(stamp):
    """A stamp as float seconds (correctly rounded from its integer nanoseconds)."""
    return ns_from_stamp(stamp) / NS_PER_S

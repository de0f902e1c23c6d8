"""What the OS offers a real-time run, from the environment: CPU affinity, nice level, real-time priority.

Used by every node process (panto_msgs_py.ros_node.run_node) and by the composed graph; optional,
Linux-only, and a refusal by the OS is one warning line, never an error:

* ``PANTO_CPU`` = a CPU list (``1`` or ``0,1``): os.sched_setaffinity;
* ``PANTO_NICE`` = an increment (``-10``; negative needs CAP_SYS_NICE): os.nice;
* ``PANTO_RT_PRIORITY`` = 1..99: SCHED_FIFO at that priority (os.sched_setscheduler; needs
  CAP_SYS_NICE or an RLIMIT_RTPRIO). A paced run at 1 kHz has 1 ms per step; an ordinary process
  on a busy 2-core machine is descheduled for tens of milliseconds at a time, each of which is
  that many late steps. SCHED_FIFO preempts every ordinary process; the kernel's RT throttling
  (sched_rt_runtime_us, 95 % by default) still leaves the machine responsive.
"""
import os
import sys


def apply_scheduling(environ=None, log=None, prog='panto'):
    """Apply ``PANTO_CPU``, ``PANTO_NICE`` and ``PANTO_RT_PRIORITY`` where the OS allows; never required.

    Returns what was applied, e.g. ``{'cpus': [1], 'nice': -5, 'rt_priority': 10}``; a bad value or
    a refusal is one warning line through ``log`` (default stderr), and the run goes on without it.
    """
    environ = os.environ if environ is None else environ
    log = log or (lambda line: print(f'{prog}: warning: {line}', file=sys.stderr, flush=True))
    applied = {}
    cpus = environ.get('PANTO_CPU', '').strip()
    if cpus:
        try:
            wanted = {int(part) for part in cpus.split(',')}
            os.sched_setaffinity(0, wanted)
            applied['cpus'] = sorted(os.sched_getaffinity(0))
        except (ValueError, OSError, AttributeError) as error:
            log(f'PANTO_CPU={cpus!r} not applied ({error}); running on every CPU')
    nice = environ.get('PANTO_NICE', '').strip()
    if nice:
        try:
            applied['nice'] = os.nice(int(nice))
        except (ValueError, OSError) as error:
            log(f'PANTO_NICE={nice!r} not applied ({error}); running at the default priority')
    priority = environ.get('PANTO_RT_PRIORITY', '').strip()
    if priority:
        try:
            value = int(priority)
            if not 1 <= value <= 99:
                raise ValueError('allowed range is 1..99')
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(value))
            applied['rt_priority'] = value
        except (ValueError, OSError, AttributeError) as error:
            log(f'PANTO_RT_PRIORITY={priority!r} not applied ({error}); running with ordinary scheduling')
    return applied

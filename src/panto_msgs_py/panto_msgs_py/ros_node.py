"""The Jazzy ``main()`` every panto node shares, and the helpers around building and spinning a node.

* :func:`run_node`: ``rclpy.init(args=args)``, build, a ``spin_once`` loop until the node says it
  is done, ``except (KeyboardInterrupt, ExternalShutdownException)``, ``finally`` summary, destroy,
  ``rclpy.try_shutdown()``. A bad parameter is one line on stderr and exit status 2, and so is an
  override on the command line that the node does not declare (:func:`declare_node_parameters`).
* :func:`declare_node_parameters` ``(node, cls, argv)``: declare the node's parameter dataclass,
  then check ``argv``'s overrides against it (panto_msgs_py.param_overrides). The argv is passed
  explicitly: :func:`run_node` gives it to the node class as ``argv=``; a node built in-process
  (a test) passes none and skips the check.
* :func:`ros_context` (with :func:`open_context` / :func:`close_context`): an explicit rclpy
  Context for launch-free tests and in-process graphs, as rclpy's own tests do: created, init,
  then shut down *and* destroyed (``Context.destroy``), so its rcl handle does not outlive it.
* :func:`make_executor`, :func:`spin_until`, :func:`say`.

Signals: a SIGINT or SIGTERM at any moment of :func:`run_node` ends the node quietly: no
traceback, at most the node's own one-line summary, exit status 128 + signal number (130, 143)
unless the node set its own non-zero ``exit_code``. :class:`_StopSignals` records the signal
under rclpy's handlers (which chain to it after shutting the context down) and raises
KeyboardInterrupt only while the node is being built (a long pure-Python set-up would otherwise
run to its end); while spinning, the shut-down context ends the loop; ``finish()`` runs with
rclpy's handlers off and nothing raised, so a signal then cannot turn the summary into a
traceback or a rosout error. A node built
while the context is shut down fails with ``RCLError: ... context is invalid``: after a signal
that is the stop, not an error.
"""
import contextlib
import gc
import os
import signal
import sys
import threading
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.signals import uninstall_signal_handlers

from panto_msgs_py.errors import EXIT_BAD_INPUT, PantoInputError
from panto_msgs_py.param_overrides import check_command_line_overrides, check_command_line_values, check_node_names
from panto_msgs_py.param_schema import parameter_specs
from panto_msgs_py.profiling import CallbackTimer, start_profile, stop_profile
from panto_msgs_py.ros_clock import parameter_overrides
from panto_msgs_py.ros_params import declare_from_dataclass
from panto_msgs_py.scheduling import apply_scheduling


def say(node, text):
    """Log ``text`` at INFO, or print it to stderr once the context is shut down (after SIGINT)."""
    if node.context.ok():
        node.get_logger().info(text)
    else:
        print(f'[{node.get_name()}] {text}', file=sys.stderr, flush=True)


def spin_until(executor, condition, timeout_s, step_s=0.01):
    """Spin ``executor`` until ``condition()`` or the wall-clock deadline; returns condition()."""
    deadline = time.monotonic() + timeout_s
    while not condition() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=step_s)
    return condition()


def open_context(domain_id=None):
    """A new, initialised rclpy Context on ``domain_id`` (default ``$ROS_DOMAIN_ID``, else 0)."""
    if domain_id is None:
        domain_id = int(os.environ.get('ROS_DOMAIN_ID', '0'))
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    return context


def close_context(context):
    """Shut ``context`` down (if still up) and destroy it."""
    try:
        if context.ok():
            rclpy.shutdown(context=context)
    finally:
        context.destroy()


@contextlib.contextmanager
def ros_context(domain_id=None):
    """``with ros_context() as context:``: :func:`open_context`, then :func:`close_context` at exit."""
    context = open_context(domain_id)
    try:
        yield context
    finally:
        close_context(context)


def make_executor(kind, context):
    """``single`` (SingleThreadedExecutor) or ``events`` (EventsExecutor, only ever driven by spin_once).

    ``rclpy.experimental.EventsExecutor`` is experimental API in Jazzy; it is the production
    default (``PANTO_EXECUTOR=events``) because it costs less per callback on two cores (bench/graph.py).
    """
    if kind == 'events':
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def refuse_unknown_overrides(node, argv):
    """Raise :class:`PantoInputError` for an override in ``argv`` that ``node`` would silently ignore."""
    declared = node.list_parameters([], 0).names
    check_command_line_overrides(argv, node.get_fully_qualified_name(), declared)


def declare_node_parameters(node, cls, argv=None):
    """``declare_from_dataclass(node, cls)``, with an ``argv`` the checks of what rcl would drop:

    before declaring, a block or ``-p`` naming a node that does not exist and a ``-p`` value of the
    wrong type (rcl drops it silently when a params file sets the same key); after, an override
    this node does not declare. All run before the node builds anything expensive, so a refused
    parameter costs no start-up.
    """
    if argv is not None:
        check_node_names(argv, node.get_fully_qualified_name())
        held = {name: parameter.value for name, parameter in parameter_overrides(node).items()}
        check_command_line_values(argv, node.get_fully_qualified_name(), parameter_specs(cls), held)
    params = declare_from_dataclass(node, cls)
    if argv is not None:
        refuse_unknown_overrides(node, argv)
    return params


class _StopSignals:
    """SIGINT / SIGTERM recorded (``received``); KeyboardInterrupt raised only while ``interruptible``.

    Installed before ``rclpy.init`` so rclpy's handlers, installed on top, chain to it. Only in
    the main thread (``signal.signal`` refuses elsewhere, e.g. a node run from a test's thread).
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.received = None
        self.interruptible = True
        self._previous = {}
        if threading.current_thread() is threading.main_thread():
            self._previous = {signum: signal.signal(signum, self._on_signal) for signum in self.SIGNALS}

    def _on_signal(self, signum, frame):
        if self.received is None:
            self.received = signum
        if self.interruptible:
            self.interruptible = False    # once: the clean-up that follows must not be interrupted
            raise KeyboardInterrupt

    def status(self, own_status):
        """The node's own non-zero status, else 128 + the signal (the shell's convention), else 0."""
        if own_status or self.received is None:
            return own_status
        return 128 + int(self.received)

    def restore(self):
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)


def freeze_setup_objects():
    """Collect once, then keep everything built so far (imports, the catenary, the gain synthesis) out of
    the garbage collector's view (``gc.freeze``): a full collection during the run then scans only what
    the run allocates. Without it one gen-2 pass over the set-up took 40 ms in a paced run: 40 late steps.
    """
    gc.collect()
    gc.freeze()


def run_node(node_class, args=None, prog=None, drive=None):
    """The Jazzy ``main()`` shape around ``node_class(argv=...)``; returns the exit status.

    The node may define ``done`` (stop spinning when true), ``exit_code`` and ``finish()``
    (called once at the end, e.g. to print statistics and the diagnostics summary). ``drive``
    ``(executor, node)`` replaces the plain ``spin_once`` step (the replay node paces itself).
    """
    prog = prog or os.path.basename(sys.argv[0] or node_class.__name__)
    argv = list(sys.argv if args is None else args)
    stop = _StopSignals()
    try:
        return _run_node(node_class, argv, prog, drive, stop)
    except KeyboardInterrupt:        # a signal before rclpy.init finished: nothing to clean up
        return stop.status(0)
    finally:
        stop.restore()


def _run_node(node_class, argv, prog, drive, stop):
    # before rclpy.init: the middleware's threads, created there, inherit the affinity and priority
    apply_scheduling(prog=prog)
    try:
        rclpy.init(args=argv)
    except KeyboardInterrupt:
        raise
    except Exception as error:      # malformed --ros-args: rcl's message, one line
        if stop.received is not None:
            return stop.status(0)
        print(f'{prog}: error: {" ".join(str(error).split())}', file=sys.stderr)
        return EXIT_BAD_INPUT
    node = profiler = None
    status = 0
    timing = CallbackTimer() if os.environ.get('PANTO_TIMING') else None
    if timing is not None:
        timing.install(node_class)
    try:
        try:
            node = node_class(argv=argv)
        except PantoInputError as error:
            if stop.received is not None:      # stopped while refusing: the stop is the news
                return stop.status(0)
            print(f'{prog}: error: {error}', file=sys.stderr)
            return EXIT_BAD_INPUT
        except KeyboardInterrupt:
            return stop.status(0)
        except Exception:
            if stop.received is not None or not rclpy.ok():   # RCLError: the context was shut down by a signal
                return stop.status(0) or 128 + signal.SIGINT
            raise
        stop.interruptible = False
        freeze_setup_objects()
        executor = make_executor(os.environ.get('PANTO_EXECUTOR', 'events'), rclpy.get_default_context())
        executor.add_node(node)
        profiler = start_profile()
        if timing is not None:
            timing.start()
        while rclpy.ok() and not getattr(node, 'done', False):
            if drive is None:
                executor.spin_once(timeout_sec=0.05)
            else:
                drive(executor, node)
        status = stop.status(getattr(node, 'exit_code', 0))
    except (KeyboardInterrupt, ExternalShutdownException):
        status = stop.status(getattr(node, 'exit_code', 0) if node is not None else 0)
    except Exception:
        if stop.received is None and rclpy.ok():
            raise
        # a callback on the context a signal shut down (publishing on a dead context): the stop
        status = stop.status(getattr(node, 'exit_code', 0) if node is not None else 0)
    finally:
        stop.interruptible = False
        stop_profile(profiler, prog)
        if timing is not None and hasattr(timing, '_started'):
            timing.report(prog)
        if node is not None:
            # rclpy's handlers off: a signal now is only recorded, so it cannot shut the context down
            # under the summary ("Failed to publish log message to rosout: ... context is invalid")
            uninstall_signal_handlers()
            try:
                node.finish()
            except Exception as error:   # a summary must never turn a clean stop into a traceback
                if stop.received is None:
                    print(f'{prog}: error while finishing: {error}', file=sys.stderr)
            try:
                node.destroy_node()
            except Exception:            # noqa: BLE001 (a context shut down under it: nothing left to free)
                pass
        try:
            rclpy.try_shutdown()
        except Exception:                # noqa: BLE001 a signal's handler shut the context down meanwhile
            if stop.received is None:
                raise
    return stop.status(status)

"""SIGINT/SIGTERM close a RunRecorder cleanly while rclpy's own signal handlers keep working.

rclpy installs its handlers at import/``init`` and re-installs them on top of anything else, so
:meth:`RunRecorder.close_on_signals` alone would run after, or not at all. This takes rclpy's
handlers off, installs the recorder's (which chain to what was there before), and puts rclpy's
back on top: rclpy then shuts the context down and wakes the executor, then calls the recorder's.
"""
from rclpy.signals import (SignalHandlerOptions, get_current_signal_handlers_options, install_signal_handlers,
                           uninstall_signal_handlers)


def close_recorder_on_signals(recorder):
    """``recorder.close_on_signals()`` under rclpy's handlers; returns ``uninstall()``."""
    options = get_current_signal_handlers_options()
    if options == SignalHandlerOptions.NO:
        return recorder.close_on_signals()
    uninstall_signal_handlers()
    remove = recorder.close_on_signals()
    install_signal_handlers(options)

    def uninstall():
        uninstall_signal_handlers()
        remove()
        install_signal_handlers(options)
    return uninstall

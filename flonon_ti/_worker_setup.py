"""Preloaded into each local sweep worker: Ctrl-C belongs to the client.

A terminal's Ctrl-C reaches every process of its group, the spawned workers
included; each would print a traceback of its own.  The client handles the
interrupt (it keeps the finished chunks and prints the resume hint) and
closes the cluster, so a worker ignores SIGINT.
"""

import signal


def dask_setup(worker):  # noqa: ARG001 (Dask's preload hook)
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:          # not the main thread: nothing to do here
        pass

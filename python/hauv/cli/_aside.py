"""Work a command starts in a process of its own and collects later: `hauv simulate --out`
writes its table, result file and metrics.json there while it imports matplotlib and draws
the figure. The import takes half a second on one core, with the other idle; the files,
written after it beside the figure's two workers, took a core from them."""

from __future__ import annotations

import multiprocessing
import os
import pickle
import signal
import sys
import traceback
from typing import Any, Callable


class _Failed:
    """What the process raised, and its traceback as text (a traceback does not pickle)."""

    def __init__(self, exc: BaseException) -> None:
        # The three-argument form: Python 3.9 has no other.
        self.text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
        try:
            pickle.dumps(exc)
            self.exc: BaseException = exc
        except Exception:  # noqa: BLE001 - an exception of a class that does not pickle
            self.exc = RuntimeError(f"{type(exc).__name__}: {exc}")


class _RemoteTraceback(Exception):
    """The traceback of the process that raised, shown as the cause of what it raised."""

    def __str__(self) -> str:
        return "\n" + str(self.args[0])


def start(work: Callable[[], Any]) -> Callable[[], Any]:
    """Run work() in a process forked from this one, from now; returns a function that waits
    for it and returns what work returned, or raises what it raised. Where forking is unsafe
    (macOS, whose system libraries are not safe to fork, and where there is no fork) or of no
    use (one core), work runs here and now. Only for work that needs nothing of this process
    after the fork but what it inherits, and returns or raises something that pickles (else
    its text): a path, a number, a message."""
    if ((os.cpu_count() or 1) < 2 or sys.platform == "darwin"
            or "fork" not in multiprocessing.get_all_start_methods()):
        result = work()
        return lambda: result
    context = multiprocessing.get_context("fork")
    receive, send = context.Pipe(duplex=False)

    def run() -> None:
        # Ctrl-C is for the command, which then waits for this work to end (it writes files:
        # stopped halfway it would leave them torn, and tell the command nothing).
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            outcome: Any = (True, work())
        except BaseException as exc:  # noqa: BLE001 - all of it goes back to the command
            outcome = (False, _Failed(exc))
        send.send(outcome)

    process = context.Process(target=run, name="hauv aside", daemon=True)
    process.start()
    send.close()

    def wait() -> Any:
        try:
            ok, value = receive.recv()
        except EOFError:  # it died without a word (killed, or out of memory): the system's doing
            process.join()
            raise OSError(f"the process writing the files ended with exit code {process.exitcode} "
                          "before it was done") from None
        finally:
            receive.close()
        process.join()
        if ok:
            return value
        raise value.exc from _RemoteTraceback(value.text)

    return wait

"""Work a command sets aside (hauv.cli._aside.start): run in a forked process where that is
possible, its value or its exception (with the process's traceback as the cause) back in
the command; run in place on one core."""

import os
import signal
import sys

import pytest

import hauv
from hauv.cli import _aside

FORKS = sys.platform != "darwin" and (os.cpu_count() or 1) >= 2 and hasattr(os, "fork")


@pytest.mark.skipif(not FORKS, reason="runs in place here")
def test_the_work_runs_in_another_process_and_its_value_comes_back():
    wait = _aside.start(lambda: (os.getpid(), [1.5, "a"]))
    pid, value = wait()
    assert pid != os.getpid() and value == [1.5, "a"]


def _fails():
    raise hauv.ParameterError("speed = -1 is invalid")


class Unpicklable(Exception):
    def __reduce__(self):
        raise TypeError("no pickling")


def _fails_oddly():
    raise Unpicklable("an odd failure")


def test_what_the_work_raises_is_raised_with_its_traceback():
    wait = _aside.start(_fails)
    with pytest.raises(hauv.ParameterError, match="speed = -1") as caught:
        wait()
    if FORKS:
        assert "_fails" in str(caught.value.__cause__)  # where it was raised, in the other process


@pytest.mark.skipif(not FORKS, reason="runs in place here")
def test_an_exception_that_does_not_pickle_comes_back_as_its_text():
    with pytest.raises(RuntimeError, match="Unpicklable: an odd failure"):
        _aside.start(_fails_oddly)()


def test_on_one_core_the_work_runs_at_once_in_place(monkeypatch):
    monkeypatch.setattr(os, "cpu_count", lambda: 1)
    ran = []
    wait = _aside.start(lambda: ran.append(os.getpid()) or "done")
    assert ran == [os.getpid()]  # before wait is called
    assert wait() == "done"


@pytest.mark.skipif(not FORKS, reason="runs in place here")
def test_the_work_ignores_ctrl_c_which_is_the_commands():
    # The command gets Ctrl-C and waits for the files; the work is not cut off halfway.
    assert _aside.start(lambda: signal.getsignal(signal.SIGINT))() == signal.SIG_IGN


@pytest.mark.skipif(not FORKS, reason="runs in place here")
def test_work_that_dies_without_a_word_is_an_os_error_naming_its_exit_code():
    # An OSError, which the command line reports as "error: ..." with exit code 2.
    with pytest.raises(OSError, match="exit code 3"):
        _aside.start(lambda: os._exit(3))()

"""The coupled kernel's first use in a process: a compile (a cold cache) is said on stderr, and a
Ctrl-C that lands in a ctypes callback (llvmlite's object cache, called from C while compiling)
is not swallowed."""

import ctypes
import os
import signal
import sys

import numba
import pytest

from tugwar_ros.model.coupled_kernel import COMPILING_NOTE, FirstUse


def test_a_compile_during_the_first_use_is_said_once(capsys):
    @numba.njit
    def plus_one(x):
        return x + 1

    @numba.njit
    def plus_two(x):
        return x + 2

    first_use = FirstUse()
    with first_use():
        assert plus_one(1) == 2 and plus_two(1) == 3  # two compiles, one line
    assert capsys.readouterr().err == COMPILING_NOTE + "\n"
    with FirstUse()():
        assert plus_one(2) == 3  # compiled already: a warm kernel says nothing
    assert capsys.readouterr().err == ""
    assert first_use.done


def interrupt_inside_a_ctypes_callback():
    """What llvmlite's object-cache callbacks are: Python called from C through ctypes, where an
    exception (the KeyboardInterrupt of a SIGINT that lands there) is printed and swallowed."""
    def callback():
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(100_000):  # the handler runs between these bytecodes, inside the callback
            pass

    ctypes.CFUNCTYPE(None)(callback)()


def test_a_sigint_swallowed_by_a_ctypes_callback_is_raised_after_the_first_use(monkeypatch):
    # Python's own SIGINT handler, whatever this process inherited (a command started in the
    # background by a non-interactive shell inherits SIGINT ignored)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        check_a_swallowed_sigint_is_raised(monkeypatch)
    finally:
        signal.signal(signal.SIGINT, previous)


def check_a_swallowed_sigint_is_raised(monkeypatch):
    swallowed = []
    monkeypatch.setattr(sys, "unraisablehook", lambda unraisable: swallowed.append(unraisable.exc_type))
    interrupt_inside_a_ctypes_callback()  # the premise: without the guard the interrupt is lost
    assert swallowed == [KeyboardInterrupt]
    first_use = FirstUse()
    with pytest.raises(KeyboardInterrupt):
        with first_use():
            interrupt_inside_a_ctypes_callback()
    assert not first_use.done  # the next call is guarded again
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler

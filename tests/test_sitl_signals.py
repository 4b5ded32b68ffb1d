"""The harness's stop signals always become exceptions that unwind through Python frames.

A SIGTERM that lands while numba compiles (Python called back from LLVM through ctypes) must
not be raised there: CPython ignores an exception raised in a ctypes callback (the signal is
lost) and the compiler may then crash (SIGSEGV), which is what a fresh clone's first SITL run
showed when the harness was stopped while it compiled the simulator.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import pytest

from ground.sitl.errors import HarnessTerminated
from ground.sitl.processes import REDELIVER_AFTER_S, terminate_raises

# A function whose module claims to be numba's: the handler sees it on the stack.
_FAKE_COMPILER = compile(
    "import signal\nsignal.raise_signal(SIGNUM)\nfor _ in range(1000):\n    pass\nfinished = True\n",
    "<numba.core.fake>",
    "exec",
)


def _run_as_compiler(signum: int, namespace: dict) -> None:
    namespace.update({"__name__": "numba.core.fake", "SIGNUM": signum})
    exec(_FAKE_COMPILER, namespace)


@pytest.mark.parametrize(
    ("signum", "expected"), [(signal.SIGTERM, HarnessTerminated), (signal.SIGINT, KeyboardInterrupt)]
)
def test_a_signal_inside_the_compiler_is_raised_once_it_has_left(signum, expected):
    namespace: dict = {}
    with pytest.raises(expected), terminate_raises():
        _run_as_compiler(signum, namespace)
        time.sleep(20 * REDELIVER_AFTER_S)  # the redelivery lands here, outside it
        pytest.fail("the deferred signal was never raised")
    assert namespace.get("finished") is True  # the compiler's code ran to its end


def test_a_signal_outside_the_compiler_is_raised_at_once():
    with pytest.raises(HarnessTerminated, match="SIGTERM"), terminate_raises():
        signal.raise_signal(signal.SIGTERM)
        pytest.fail("not raised at once")


def test_a_signal_still_deferred_when_the_block_ends_is_raised_on_the_way_out():
    previous = signal.getsignal(signal.SIGTERM)
    with pytest.raises(HarnessTerminated), terminate_raises():
        _run_as_compiler(signal.SIGTERM, {})
    assert signal.getsignal(signal.SIGTERM) is previous
    time.sleep(4 * REDELIVER_AFTER_S)  # the cancelled redelivery never reaches the old handler


_STOP_WHILE_COMPILING = textwrap.dedent(
    """
    import os, signal, sys, threading, time
    import numpy as np, numba
    from ground.sitl.errors import HarnessTerminated
    from ground.sitl.processes import terminate_raises

    SRC = (
        "def f(x):\\n    s = 0.0\\n    for j in range(x.shape[0]):\\n"
        "        s += np.sin(x[j]) * {i} + np.cos(x[j]) ** 2\\n    return s\\n"
    )
    def compile_one(i):
        ns = {"np": np}
        exec(SRC.format(i=i), ns)
        numba.njit(ns["f"])(np.ones(3))
    t0 = time.perf_counter(); compile_one(-1); per = time.perf_counter() - t0
    stopped = 0
    for round, fraction in enumerate(np.linspace(0.05, 0.95, 12)):
        threading.Timer(fraction * 4 * per, os.kill, (os.getpid(), signal.SIGTERM)).start()
        try:
            with terminate_raises():
                for i in range(40):
                    compile_one(100 * round + i)
        except HarnessTerminated:
            stopped += 1
    print(stopped)
    """
)


def test_sigterm_while_numba_compiles_is_never_lost():
    out = subprocess.run(
        [sys.executable, "-c", _STOP_WHILE_COMPILING], capture_output=True, text=True, timeout=300, check=False
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[-1] == "12", out.stdout + out.stderr[-2000:]

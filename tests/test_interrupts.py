"""Ctrl-C (SIGINT) stops a long simulate, a batch on threads and identify at once, with
KeyboardInterrupt, in the compiled loop too, and the process stays usable.

Each case runs in a child process (tests/interrupt_child.py): the child starts a run that
would take far longer than the test, the parent sends SIGINT a moment later, and the child
reports when the KeyboardInterrupt reached it (time.monotonic, one clock for both processes)
and then runs a short simulate. The issue asks for half a second; the assert allows
INTERRUPT_BOUND for a loaded machine, and every test prints the measured figure.

The child must exit with status 0. CPython (3.11) exits by SIGINT at the end of a process in
which a KeyboardInterrupt passed through an exec() or eval() of a string, even when the
program caught it (exec's PyRun_String sets _Py_UnhandledKeyboardInterrupt), and imports run
such strings (dataclasses, namedtuples, scipy.stats): a SIGINT that lands during an import
gave the identify case an exit status of -2 after its correct report (6 of 79 runs beside
two CPU-bound processes; 0 of 40 with the imports first). So the child imports what a run imports before it says "ready"
(test_a_keyboard_interrupt_through_exec_of_a_string_exits_by_sigint shows the behaviour).
"""
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

CHILD = Path(__file__).with_name("interrupt_child.py")
#: The assert's bound (s) on the time from SIGINT to the KeyboardInterrupt in the child
#: (the target is 0.5 s; the margin is for a machine shared with other jobs).
INTERRUPT_BOUND = 2.0
#: How long the parent lets the run go before it sends SIGINT (s).
RUN_BEFORE_SIGNAL = 1.0

pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGINT") or os.name != "posix",
                                reason="sends SIGINT to a child process (POSIX)")


def _line(child, prefix, timeout):
    """The child's next stdout line starting with prefix (fails after timeout s)."""
    deadline = time.monotonic() + timeout
    seen = []
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0 or not select.select([child.stdout], [], [], remaining)[0]:
            break
        line = child.stdout.readline()
        if not line:
            break
        seen.append(line)
        if line.startswith(prefix):
            return line.split()
    child.kill()
    raise AssertionError(f"no {prefix!r} line from the child within {timeout} s; stdout: "
                         f"{''.join(seen)!r}; stderr: {child.stderr.read()!r}")


def _interrupt(case):
    """Run `case` in a child, SIGINT it, return the measured latency (s)."""
    child = subprocess.Popen([sys.executable, str(CHILD), case], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        _line(child, "ready", 600)   # a first use may compile the C library
        time.sleep(RUN_BEFORE_SIGNAL)
        assert child.poll() is None, "the long run ended before the signal"
        sent = time.monotonic()
        child.send_signal(signal.SIGINT)
        caught = float(_line(child, "interrupted", 30)[1])
        after = _line(child, "after", 120)
        assert child.wait(60) == 0, child.stderr.read()
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    latency = caught - sent
    print(f"{case}: KeyboardInterrupt {1e3 * latency:.2f} ms after SIGINT")
    assert latency < INTERRUPT_BOUND, f"{case}: {latency:.3f} s from SIGINT to KeyboardInterrupt"
    assert after[1:] == ["0", "51"], after   # status 0, 51 samples: the process is usable
    return latency


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_sigint_stops_a_long_compiled_run():
    _interrupt("long")


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_sigint_stops_an_extremely_stiff_run():
    # Young's modulus 1e30: steps of ~1e-12 s, a run of 1 ms never ends
    _interrupt("stiff")


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_sigint_stops_the_esdirk_loop():
    # sections of 4 arcs: the stiff default, the loop's own ESDIRK
    _interrupt("esdirk")


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_sigint_stops_a_batch_on_threads():
    _interrupt("batch")


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_sigint_stops_solve_ivp():
    _interrupt("solve_ivp")


def test_a_keyboard_interrupt_through_exec_of_a_string_exits_by_sigint():
    """The interpreter's behaviour the child guards against (module docstring): caught, the
    KeyboardInterrupt of an exec() of a string still makes the process exit by SIGINT; of a
    compiled code object it does not. If a Python release changes this, the guard is moot."""
    def caught(statement):
        code = f"try:\n    {statement}\nexcept KeyboardInterrupt:\n    print('caught')\n"
        return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=60)
    string = caught("exec('raise KeyboardInterrupt')")
    compiled = caught("exec(compile('raise KeyboardInterrupt', '<s>', 'exec'))")
    assert string.stdout == compiled.stdout == "caught\n"
    assert compiled.returncode == 0
    if sys.version_info[:2] == (3, 11):   # measured on this release
        assert string.returncode == -signal.SIGINT, string.returncode


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_sigint_stops_identify():
    _interrupt("identify")


def _started_threads(monkeypatch):
    """The names of the threads started from now on (threading.Thread.start recorded)."""
    import threading
    started, start = [], threading.Thread.start

    def recorded(thread):
        started.append(thread.name)
        return start(thread)
    monkeypatch.setattr(threading.Thread, "start", recorded)
    return started


def test_a_compiled_run_on_the_main_thread_starts_no_helper_thread(monkeypatch):
    """With Python's default SIGINT handler, C holds SIGINT for a compiled run on the main
    thread (ccdyn_cvode_catch_sigint) and the run stays on it: no thread to start and wake
    (1 to 2.5 ms a run on a loaded machine); Python's handler is back afterwards (the SIGINT
    tests above check that Ctrl-C still stops such runs)."""
    from ccdyn_gen import paper_case
    robot, q0, qd0, _ = paper_case("free-fall")
    robot.simulate(q0, qd0, 0.01, progress=False)   # load the compiled loop first
    started = _started_threads(monkeypatch)
    traj = robot.simulate(q0, qd0, 0.05, progress=False)
    assert traj.status == 0 and traj.solver["integrator"] == "compiled"
    assert started == []
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_sigint_handler_of_the_programs_own_keeps_the_helper_thread(monkeypatch):
    """A program's own SIGINT handler is left in place: the run goes to the helper thread and
    the handler is still the program's afterwards."""
    from ccdyn_gen import paper_case
    robot, q0, qd0, _ = paper_case("free-fall")
    robot.simulate(q0, qd0, 0.01, progress=False)

    def own(signum, frame):
        pass
    previous = signal.signal(signal.SIGINT, own)
    try:
        started = _started_threads(monkeypatch)
        traj = robot.simulate(q0, qd0, 0.05, progress=False)
        assert traj.status == 0 and started == ["ccdyn-run"]
        assert signal.getsignal(signal.SIGINT) is own
    finally:
        signal.signal(signal.SIGINT, previous)

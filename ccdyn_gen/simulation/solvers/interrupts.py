"""Ctrl-C and threads for the compiled loop.

Python runs its SIGINT handler on the main thread only, and only between bytecodes, never
inside a long C call. So while a run started on the main thread is in C, SIGINT sets the run's
:class:`Interrupt` flag from C (ccdyn_cvode_catch_sigint, in place of Python's handler for
the run), which the C loop reads at every evaluation of the right-hand side and of its
derivatives (ccdyn_cvode_set_interrupt): the run stops at once and raises KeyboardInterrupt.
Where C cannot hold SIGINT (no sigaction, a handler of the program's own in place of
Python's default, a run inside a callback of a run), the run goes to a helper thread while the
main thread waits (:func:`interruptible`); KeyboardInterrupt there sets the flag. Starting
that thread and waking the two threads again cost 1 to 2.5 ms a run on a loaded machine. A
batch shares one flag among its threads (:func:`map_interruptibly`).
"""
import contextvars
import signal
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np


class Interrupt:
    """A flag that stops the compiled runs it is given (integrate(..., interrupt=...)) at their
    next evaluation: set() from any thread; the runs then raise KeyboardInterrupt. One flag may
    serve a whole batch."""

    def __init__(self):
        self.flag = np.zeros(1, dtype=np.intc)   # read by C (ccdyn_cvode_set_interrupt)

    def set(self):
        self.flag[0] = 1

    def is_set(self):
        return bool(self.flag[0])


def interruptible(fn, interrupt, catch_sigint=None):
    """fn() so that Ctrl-C on the main thread stops the compiled runs given `interrupt` at
    once although fn spends its time in C, and raises KeyboardInterrupt.

    catch_sigint (the compiled loop's, compiled.sigint_catcher; None: none): catch_sigint(flag)
    makes SIGINT set the flag array from C, True when it did, and catch_sigint(None) puts the
    handler back. With it, and Python's default SIGINT handler in place, fn runs on this
    thread. Otherwise fn runs on a helper thread while this thread waits: a KeyboardInterrupt
    here sets `interrupt`, waits for fn to return and re-raises; fn runs in a copy of this
    thread's context (contextvars: numpy.errstate, decimal, ...)."""
    if (catch_sigint is not None
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler
            and catch_sigint(interrupt.flag)):
        try:
            value = fn()
        finally:
            catch_sigint(None)
        if interrupt.is_set():   # SIGINT after the runs' last look at the flag
            raise KeyboardInterrupt("the simulation was interrupted")
        return value
    outcome = {}
    context = contextvars.copy_context()

    def target():
        try:
            outcome["value"] = context.run(fn)
        except BaseException as exc:  # noqa: BLE001 - re-raised on the calling thread
            outcome["error"] = exc

    helper = threading.Thread(target=target, name="ccdyn-run", daemon=True)
    helper.start()
    try:
        helper.join()
    except BaseException:
        interrupt.set()
        helper.join()
        raise
    if "error" in outcome:
        error = outcome.pop("error")
        try:
            raise error
        finally:
            del error
    return outcome["value"]


def on_main_thread():
    return threading.current_thread() is threading.main_thread()


def map_interruptibly(fn, items, threads, interrupt):
    """[fn(item) for item in items] on up to `threads` threads (in order). A KeyboardInterrupt
    (or any other exception) on the calling thread while it waits sets `interrupt`, which the
    compiled runs of fn read, waits for the threads to return and propagates: Ctrl-C stops a
    batch on threads as it stops a single run."""
    items = list(items)
    if threads == 1 or len(items) <= 1:
        return [fn(item) for item in items]
    pool = ThreadPoolExecutor(max_workers=min(threads, len(items)))
    try:
        futures = [pool.submit(fn, item) for item in items]
        return [future.result() for future in futures]
    except BaseException:
        interrupt.set()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)

"""The `ccdyn` command (also `python -m ccdyn_gen`)."""
import argparse
import difflib
import sys

from . import bench, build, check_appendix, identify, latex, simulate


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (`ccdyn simulate: error: ...`, exit status 2) and a
    suggestion for a mistyped --option (before the positional arguments can swallow it)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")

    def parse_known_args(self, args=None, namespace=None):
        self._check_long_options(sys.argv[1:] if args is None else list(args))
        return super().parse_known_args(args, namespace)

    def _check_long_options(self, args):
        options = sorted({name for action in self._actions for name in action.option_strings
                          if name.startswith("--")})
        commands = {name for action in self._actions
                    if isinstance(action, argparse._SubParsersAction) for name in action.choices}
        for token in args:
            if token == "--" or token in commands:
                return   # positional arguments, or a subcommand's options (its parser checks)
            if not token.startswith("--"):
                continue
            name = token.split("=", 1)[0]
            if any(option.startswith(name) for option in options):
                continue   # an option or an abbreviation of one (argparse resolves it)
            close = difflib.get_close_matches(name, options, n=1, cutoff=0.6)
            self.error(f"{name} is not an option"
                       + (f"; did you mean {close[0]}?" if close
                          else f" (`{self.prog} --help` lists them)"))


#: The subcommands, in the order `ccdyn --help` lists them: each module owns its parser
#: (add_parser(sub)) and the function it runs.
COMMANDS = (simulate, latex, check_appendix, bench, identify, build)


def parser():
    """The `ccdyn` parser: each subcommand's parser from its own module (COMMANDS)."""
    p = _Parser(prog="ccdyn", description=(
        "Dynamics of constant-curvature continuum robots (Liu & Ben-Tzvi), derived with SymPy "
        "and generated as C and NumPy kernels."))
    sub = p.add_subparsers(dest="command")
    for command in COMMANDS:
        command.add_parser(sub)
    return p


#: the exceptions whose message says it all (anything else also names its type)
_USER_ERRORS = (ValueError, TypeError, OSError, FloatingPointError)


def error_line(exc):
    """One line for an exception: its message with the lines joined, and its type unless it
    is an input error or an overflow (ValueError, TypeError, OSError, FloatingPointError)."""
    message = " ".join(str(exc).split()) or type(exc).__name__
    if not isinstance(exc, _USER_ERRORS):
        message = f"{type(exc).__name__}: {message} (--debug shows the traceback)"
    return message


def main(argv=None):
    """Run the command `argv` (default sys.argv[1:]) and return its exit status. An error is
    one line `ccdyn COMMAND: error: ...` on stderr and status 2 (with --debug: the
    traceback); argparse's errors exit with status 2 the same way. Ctrl-C while a command
    runs is the line `ccdyn COMMAND: interrupted` and status 130 (INTERRUPTED)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == check_appendix.NAME:
        return _interruptible(check_appendix.NAME, lambda: check_appendix.run(argv[1:]))
    args = parser().parse_args(argv)
    if not getattr(args, "func", None):
        parser().print_help()
        return 0
    try:
        return _interruptible(args.command, lambda: args.func(args)) or 0
    except Exception as exc:   # noqa: BLE001 (SystemExit passes)
        if isinstance(exc, BrokenPipeError) or getattr(args, "debug", False):
            raise   # BrokenPipeError: entry_point ends quietly (`ccdyn latex --list | head`)
        print(f"ccdyn {args.command}: error: {error_line(exc)}", file=sys.stderr)
        return 2


#: The exit status of a command stopped by Ctrl-C (128 + SIGINT, as a shell reports it).
INTERRUPTED = 130


def _interruptible(command, run):
    """run() or, on Ctrl-C (KeyboardInterrupt), the line `ccdyn COMMAND: interrupted` on
    stderr and INTERRUPTED."""
    try:
        return run()
    except KeyboardInterrupt:
        print(f"ccdyn {command}: interrupted", file=sys.stderr)
        return INTERRUPTED


def entry_point():
    """The `ccdyn` script: main()'s status as the exit status; Ctrl-C while the arguments are
    parsed (before a command runs) is one line and status 130 too."""
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        print("ccdyn: interrupted", file=sys.stderr)
        sys.exit(INTERRUPTED)
    except BrokenPipeError:  # e.g. `ccdyn latex --list | head`
        sys.stderr.close()
        sys.exit(0)

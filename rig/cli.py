"""The ``rig`` command line.

Commands are listed in :data:`rig.commands.COMMANDS`; ``rig COMMAND`` imports
only the module that registers that command, so ``rig --help`` and ``rig
--version`` answer without loading numpy, pandas or the drivers. Errors a user
can act on (bad input, undefined colour) print one line and exit with status
2; failures of the world (a device, a disk, a damaged store, an extra that is not
installed: :data:`rig.errors.EXTRAS`) exit with 1;
Ctrl-C exits with 130, also while the command is still starting. No traceback.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys

EXIT_INPUT, EXIT_WORLD, EXIT_INTERRUPTED = 2, 1, 130


def _command_word(argv: list[str]) -> str | None:
    """The command named on the line (the first word that is not an option)."""
    return next((word for word in argv if not word.startswith("-")), None)


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser, with the full parsers of the command named in ``argv`` (all commands
    when ``argv`` is None) and a one-line entry for each of the others."""
    from rig import __version__
    from rig.commands import COMMANDS

    parser = argparse.ArgumentParser(
        prog="rig", description="spectral-rig: measure, simulate and compare light colour.")
    parser.add_argument("--version", action="version", version=f"spectral-rig {__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    word = None if argv is None else _command_word(argv)
    wanted = COMMANDS[word][0] if word in COMMANDS else None
    registered: set[str] = set()
    for name, (module, help_text) in COMMANDS.items():
        if module in registered:
            continue
        if argv is None or module == wanted:
            importlib.import_module(module).register(subparsers)
            registered.add(module)
        else:
            subparsers.add_parser(name, help=help_text, add_help=False)
    return parser


def configure_logging() -> None:
    """Warnings (retries, resets, low luminance) on stderr, one line each. pymodbus's own
    log is silenced: its timeouts and refusals reach the user as our one-line errors, and
    matplotlib's notes on fonts it substitutes are not the user's concern."""
    import logging

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
    logging.getLogger("matplotlib").setLevel(logging.ERROR)  # font fallbacks are not ours


def _run(argv: list[str]) -> int:
    from drivers.errors import ConfigError, DriverError
    from rig.errors import InputError, RigError, missing_extra
    from sim.errors import SimError

    configure_logging()
    try:
        args = build_parser(argv).parse_args(argv)
        try:
            return int(args.func(args) or 0)
        except (InputError, SimError, ConfigError) as error:
            print(f"rig {args.command}: error: {error}", file=sys.stderr)
            return EXIT_INPUT
        except (RigError, DriverError) as error:
            print(f"rig {args.command}: error: {error}", file=sys.stderr)
            return EXIT_WORLD
        except BrokenPipeError:  # `rig ... | head` closed the pipe: not an error of ours
            return 0
    except ModuleNotFoundError as error:  # the command, or what it runs, needs an extra
        if (extra := missing_extra(error)) is None:
            raise
        print(f"rig {_command_word(argv)}: error: {extra}", file=sys.stderr)
        return EXIT_WORLD


def _interrupting(previous):
    """A ``sys.unraisablehook``: a Ctrl-C that lands where Python cannot raise it (a weakref
    callback of the import system, a ``__del__``) is printed as a traceback and dropped.
    This hook drops it silently and raises it again 10 ms later, from a timer (the hook
    itself cannot raise either), in the main flow, where :func:`main` catches it; anything
    else goes to ``previous``."""

    def hook(unraisable):
        if (issubclass(unraisable.exc_type, KeyboardInterrupt) and hasattr(signal, "setitimer")
                and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
            try:
                signal.signal(signal.SIGALRM, _interrupt)
                signal.setitimer(signal.ITIMER_REAL, 0.01)
                _timer_armed.append(True)
                return
            except ValueError:  # not the main thread: no signal handler can be set here
                pass
        previous(unraisable)

    return hook


def _interrupt(signum, frame):
    raise KeyboardInterrupt


_timer_armed: list[bool] = []
"""Non-empty once the hook has armed its timer (then :func:`main` disarms it before it
returns: a timer firing after the interpreter restores SIGALRM's default would kill it)."""


def _disarm() -> None:
    if _timer_armed:
        signal.signal(signal.SIGALRM, signal.SIG_IGN)  # a tripped, unhandled one too
        signal.setitimer(signal.ITIMER_REAL, 0)
        _timer_armed.clear()


def _on_sigterm(handler):
    """Install ``handler`` for SIGTERM; return the one it replaces (None off the main
    thread, where no handler can be set)."""
    if handler is None:
        return None
    try:
        return signal.signal(signal.SIGTERM, handler)
    except ValueError:
        return None


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    previous = sys.unraisablehook
    sys.unraisablehook = _interrupting(previous)
    # SIGTERM ends a command as Ctrl-C does (a run or a tune stops and leaves the
    # luminaires safe) instead of killing it where it stands
    terminate = _on_sigterm(_interrupt)
    try:
        return _run(argv)
    except KeyboardInterrupt:
        # a second Ctrl-C must not cut this short: ignore them from here on. The try comes
        # first, so that one arriving before the call is caught, and signal is imported at
        # the top: an import here would read from disk, a window for the next Ctrl-C
        while True:
            try:
                signal.signal(signal.SIGINT, signal.SIG_IGN)
                _disarm()
                break
            except KeyboardInterrupt:
                continue
        word = _command_word(argv)
        print(f"rig{' ' + word if word else ''}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        sys.unraisablehook = previous
        _disarm()
        _on_sigterm(terminate)


if __name__ == "__main__":
    sys.exit(main())

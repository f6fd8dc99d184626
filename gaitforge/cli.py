"""The ``gaitforge`` command: one sub-command per stage.

Each ``gaitforge/cmd_*.py`` module has ``register(subparsers)`` that adds its sub-commands (setting
``func`` to a handler returning an exit code) and ``ERRORS``, a list of ``(exception type, exit code)``
it expects handlers to raise for bad input or faults. Those become a one-line message and that code.
"""
from __future__ import annotations

import argparse
import importlib
import re
import sys

from gaitforge import exitcodes

_COMMAND_MODULES = ("cmd_info", "cmd_plan", "cmd_servo", "cmd_sim", "cmd_export", "cmd_sweep")


def _load_modules():
    mods = []
    for name in _COMMAND_MODULES:
        try:
            mods.append(importlib.import_module(f"gaitforge.{name}"))
        except ModuleNotFoundError as e:
            if e.name != f"gaitforge.{name}":
                raise
    return mods


def build_parser(mods=None) -> argparse.ArgumentParser:
    mods = _load_modules() if mods is None else mods
    p = argparse.ArgumentParser(prog="gaitforge", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"gaitforge {_version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for m in mods:
        m.register(sub)
    return p


def _terminate(signum, frame):
    """SIGTERM (``timeout``, a batch scheduler) is Ctrl-C: the command stops through its own clean path
    (a solve saves its iterate, playback takes its safe stop; they install their own handlers)."""
    raise KeyboardInterrupt


def _version() -> str:
    """The installed distribution's version ('unknown' when run from a checkout that is not installed)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("gaitforge")
    except PackageNotFoundError:
        return "unknown (not installed)"


def main(argv: list[str] | None = None) -> int:
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return _main(argv)
    old = signal.signal(signal.SIGTERM, _terminate)
    try:
        return _main(argv)
    finally:
        signal.signal(signal.SIGTERM, old)


def _exit_now(code: int) -> None:
    """Exit with ``code`` at once, its output flushed: after a KeyboardInterrupt inside an import, Python
    can end the process by SIGINT whatever code it is given (an extension module evaluating code there,
    through CPython's PyRun_*, leaves its 'unhandled KeyboardInterrupt' flag set; 1 run in 18 of `plan`
    signalled 0.5 s in exited -2 instead of 4). Nothing has been written yet to lose."""
    import os

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


GLUED = ("--to",)   # options whose value may start with '-' (a point behind the start: --to -0.5,0)
_NEGATIVE = re.compile(r"-[0-9.]")


def _glued(argv: list[str]) -> list[str]:
    """``--to -0.5,0`` as ``--to=-0.5,0``: argparse takes a value starting with '-' for an option unless
    it reads as one negative number, which a point is not."""
    out: list[str] = []
    for a in argv:
        if out and out[-1] in GLUED and _NEGATIVE.match(a):
            out[-1] = f"{out[-1]}={a}"
        else:
            out.append(a)
    return out


def _main(argv: list[str] | None) -> int:
    try:
        mods = _load_modules()          # the heavy imports (CasADi, MuJoCo): Ctrl-C here is an interrupt too,
        parser = build_parser(mods)     # and while the arguments are parsed (a cold start's 0.3 s SIGTERM
        # landed in argparse: a traceback and -2)
        args = parser.parse_args(_glued(sys.argv[1:] if argv is None else list(argv)))
        errors: list[tuple[type[BaseException], int]] = []
        for m in mods:
            errors.extend(getattr(m, "ERRORS", []))
    except KeyboardInterrupt:
        print("gaitforge: interrupted", file=sys.stderr)
        _exit_now(exitcodes.INTERRUPTED)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("gaitforge: interrupted", file=sys.stderr)
        return exitcodes.INTERRUPTED
    except BrokenPipeError:             # output piped to a reader that stopped (| head): no message, and the
        import os                       # shell's code for a pipe closed under a writer (128 + SIGPIPE)

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except tuple(e for e, _ in errors) as exc:  # type: ignore[misc]
        code = next(c for e, c in errors if isinstance(exc, e))
        print(f"gaitforge {args.command}: error: {exc}", file=sys.stderr)
        return code
    except OSError as exc:  # a file that cannot be read or written: the path and the reason
        print(f"gaitforge {args.command}: error: {os_error_text(exc)}", file=sys.stderr)
        return exitcodes.BAD_INPUT


def os_error_text(exc: OSError) -> str:
    """'PATH: reason' for a file error (no errno numbers), with what to do when a file is in a folder's way."""
    if exc.filename is None or not exc.strerror:
        return str(exc)
    text = f"{exc.filename}: {exc.strerror.lower()}"
    if isinstance(exc, (FileExistsError, NotADirectoryError)):
        text += " (a file is where a folder is needed: choose another output path)"
    elif isinstance(exc, PermissionError):
        text += " (choose a folder you can write to)"
    return text


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

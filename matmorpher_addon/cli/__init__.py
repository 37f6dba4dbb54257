# SPDX-License-Identifier: GPL-3.0-or-later
"""The ``matmorpher`` command line (docs/design/product.md, command line). Uses no bpy.

Each sub-command lives in ``commands/<name>.py`` and provides
``add_parser(subparsers)`` (which sets ``func`` on its parser) so that one
algorithm's command can change without touching the others. User mistakes
(:class:`MatMorpherError`) become one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings

from ..errors import MatMorpherError, render

__all__ = ["COMMANDS", "FLAG_NAMES", "build_parser", "entry", "flag_names", "main", "one_line", "program",
           "show_warning"]

COMMANDS = ("info", "contours", "transport", "morph", "batch", "amplify", "demo", "server")


def _version() -> str:
    from ... import __version__

    return __version__


class _Parser(argparse.ArgumentParser):
    """argparse's parser with its usage errors (an unknown choice, a missing argument) on one line.

    argparse prints the whole usage (up to 15 lines for ``morph``) above its error; the command
    line's rule is one line naming the flag and what to do, so the usage is left to ``--help``.
    Sub-parsers inherit the class (``add_subparsers`` uses ``type(parser)``).
    """

    def error(self, message: str):
        command = self.prog.split(" ", 1)[1] if " " in self.prog else ""
        where = f"{command}: " if command else ""
        self.exit(2, f"matmorpher: error: {where}{one_line(message)}; see "
                     f"`{program()}{' ' + command if command else ''} --help`\n")


def build_parser() -> argparse.ArgumentParser:
    """The ``matmorpher`` parser with every sub-command of :data:`COMMANDS`.

    Building it imports no NumPy and no engine module (a test checks): ``--help`` and
    ``--version`` stay instant.

    Returns
    -------
    argparse.ArgumentParser
    """
    parser = _Parser(
        prog="matmorpher",
        description="Morph one PBR material into another while keeping its structures sharp.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    parser.add_argument("--version", action="version", version=f"matmorpher {_version()}",
                        help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f".commands.{name}", __package__).add_parser(sub)
    return parser


def program() -> str:
    """How to type this command line again, for the hints it prints ("rerun with ...").

    ``matmorpher`` when that name on the PATH is this very script; else the path it was run
    by (``.venv/bin/matmorpher`` from a virtual environment that is not activated); for
    ``python -m matmorpher``, that interpreter with ``-m matmorpher``. Paths inside the
    current folder are shown relative to it.

    Returns
    -------
    str
    """
    import os
    import shutil

    def short(path: str) -> str:
        rel = os.path.relpath(path)
        return rel if not rel.startswith("..") else path

    script = sys.argv[0] if sys.argv and sys.argv[0] else ""
    if os.path.basename(script) == "matmorpher" and os.path.isfile(script):
        found = shutil.which("matmorpher")
        if found and os.path.realpath(found) == os.path.realpath(script):
            return "matmorpher"
        rel = short(script)
        return rel if os.sep in rel else os.path.join(".", rel)
    return f"{short(sys.executable)} -m matmorpher"


def flag_names(parser: argparse.ArgumentParser) -> dict[str, str]:
    """Setting key -> command-line flag, for the engine's ``{key}`` placeholders (``errors``).

    The key of a flag is its long name without dashes, ``-`` read as ``_``:
    ``--lambda`` -> ``lambda``, ``--alpha-map`` -> ``alpha_map``. Commands add flags; the
    engine's messages name them without knowing the command line.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        Walked with its sub-parsers.

    Returns
    -------
    dict
        Key → ``--flag`` (the first command to define a flag names it).
    """
    names: dict[str, str] = {}

    def walk(p: argparse.ArgumentParser) -> None:
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    walk(sub)
                continue
            for opt in action.option_strings:
                if opt.startswith("--"):
                    names.setdefault(opt[2:].replace("-", "_"), opt)

    walk(parser)
    return names


def one_line(text: str) -> str:
    """A message on one line (a library's text may hold several).

    Parameters
    ----------
    text : str

    Returns
    -------
    str
        The non-empty lines, stripped, joined with "; ".
    """
    return "; ".join(line.strip() for line in str(text).splitlines() if line.strip())


FLAG_NAMES: dict[str, str] = {}
"""The running command line's :func:`flag_names` (set by :func:`main`)."""


def _format_warning(message, category, filename, lineno, line=None):
    return f"matmorpher: warning: {one_line(render(str(message), FLAG_NAMES))}\n"


def show_warning(text: str) -> None:
    """Print one engine notice as the command line's warning line (flags named as flags).

    Parameters
    ----------
    text : str
        The notice, with the engine's ``{setting}`` placeholders (``errors``).
    """
    print(_format_warning(text, UserWarning, "", 0), end="", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Run one ``matmorpher`` command line.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program name (``sys.argv[1:]`` when None).

    Returns
    -------
    int
        Exit status: 0 done, 1 a command's own failure (e.g. a batch pair), 2 a user mistake
        (one line on stderr naming the flag or file), 130 interrupted.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    import logging  # here, not at the top: a served command's client process never needs it

    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="matmorpher: %(message)s")
    if getattr(args, "idle_blas_threads", False):
        _idle_blas_threads()
    from ..io.images import quiet_native_errors

    quiet_native_errors()  # libpng's own "libpng error: ..." lines; the error line says it all
    FLAG_NAMES.clear()
    FLAG_NAMES.update(flag_names(parser))
    warnings.formatwarning = _format_warning
    try:
        return int(args.func(args) or 0)
    except MatMorpherError as exc:
        print(f"matmorpher: error: {one_line(exc.render(FLAG_NAMES))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("matmorpher: interrupted; no partial output was kept", file=sys.stderr)
        return 130


def _idle_blas_threads() -> None:
    """Let OpenBLAS's idle threads sleep at once, for a command whose work needs no dense linear algebra.

    NumPy's and SciPy's OpenBLAS each start a thread pool when they load, and each idle thread
    spins for 2^28 cycles before it sleeps (``THREAD_TIMEOUT``): about 0.2 CPU s at the imports
    of a contours command, which on a 2-core machine the imports themselves wait for. OpenBLAS's
    ``OPENBLAS_THREAD_TIMEOUT=4`` (2^4 cycles) only changes how its threads wait, not how many
    there are or how the work is split, so results are the same. It is read when the library
    loads: set here only before NumPy's first import in this process (a plain command; not a
    served one, nor ``main`` called in a warm process) and only when the user has not set it.
    """
    import os

    if "numpy" not in sys.modules:
        os.environ.setdefault("OPENBLAS_THREAD_TIMEOUT", "4")


def entry() -> int:
    """The ``matmorpher`` program: the command line run by this installation's command server when
    one is running (``matmorpher server start``; it skips the imports and the kernel loading),
    else by :func:`main` in this process.

    Returns
    -------
    int
        The exit status, as :func:`main`'s.
    """
    from .resident_server import run_through_server

    status = run_through_server(sys.argv[1:])
    if status is None:
        global _OWN_PROCESS
        _OWN_PROCESS = True
        status = main()
        _exit_without_collecting()
    return status


_OWN_PROCESS = False
"""True in a process that :func:`entry` runs a command in itself (a plain command, not a served one)."""


def imports_done() -> None:
    """A command calls this after its imports: in a process of its own, the objects alive then (the
    imported modules, NumPy's, SciPy's and Numba's) are moved out of the cyclic collector's sight
    (:func:`gc.freeze`), so that the collections the command's own work triggers (e.g. the lists
    of a JSON output) do not walk them again each time. In a process that runs ``main`` more than
    once (the tests, a benchmark) it does nothing: garbage held there would be kept for good. (A
    served command's worker is a fork of a server that :func:`entry` started: it freezes too, and
    exits after its one command.)
    """
    if _OWN_PROCESS:
        import gc

        gc.freeze()


def _exit_without_collecting() -> None:
    """Spare the interpreter's exit its cyclic collections over every object the imports made.

    At exit Python runs the cyclic garbage collector over all live objects, several times while
    it tears the modules down: after a command that imported NumPy, SciPy and Numba (hundreds of
    thousands of objects) that is 0.3-0.5 s of the command's time, with no output left to
    write. :func:`gc.freeze` moves the objects alive now out of the collector's sight; the exit
    still runs the ``atexit`` handlers and frees the modules (reference counting), so files
    and temporary folders are closed and removed as before.
    """
    import gc

    gc.freeze()


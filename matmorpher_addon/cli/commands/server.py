# SPDX-License-Identifier: GPL-3.0-or-later
"""``matmorpher server start|stop|status|run``: a resident process so that commands start at once. Uses no bpy.

A new ``matmorpher`` process spends its first seconds on imports and on loading the
compiled kernels. With a server running (``matmorpher server start``), every
``matmorpher`` command of this installation is run by a warm child of the server
instead and starts at once (``tests/benchmarks/bench_command_overhead.py`` prints both
start-ups); its output, exit status, files and Ctrl-C behave as without a server. How
it works and why it is safe: :mod:`..resident_server`.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

from ...errors import MatMorpherError

START_TIMEOUT_S = 600.0
"""How long ``start`` waits for the warm-up, seconds (a first run after installing compiles the kernels)."""


def add_parser(subparsers) -> None:
    """Add ``matmorpher server`` to the sub-command parsers ``subparsers`` (its ``func`` is :func:`run`)."""
    p = subparsers.add_parser(
        "server", help="keep a warm process so that commands start in ~0.1 s instead of ~2 s",
        description="Start, stop or query a command server: a resident process with the engine and its "
                    "compiled kernels loaded. While it runs, every matmorpher command of this installation "
                    "runs in a fresh fork of it (same output, files, exit status and Ctrl-C as without it), "
                    "skipping ~2 s of start-up. Set MATMORPHER_SERVER=off to bypass it for one command.")
    p.add_argument("action", choices=("start", "stop", "status", "run"),
                   help="start (in the background), stop, status, or run (in the foreground, until Ctrl-C)")
    p.add_argument("--idle-minutes", type=float, default=30.0, metavar="MIN",
                   help="stop after this many minutes without a command (default 30)")
    p.add_argument("--no-warm-up", action="store_true",
                   help="do not load the kernels at start (each command then loads what it uses)")
    p.set_defaults(func=run)


def _describe(status) -> str:
    up = time.time() - status.started
    return (f"server pid {status.pid}, up {up / 60:.1f} min, {status.commands} command(s) run, warm-up "
            f"{status.warm_up_s:.1f} s, stops after {status.idle_minutes:g} idle min; socket {status.socket}")


def run(args) -> int:
    """Run ``matmorpher server`` with the parsed ``args``; returns the exit status."""
    from .. import resident_server as cs

    if not cs.supported():
        raise MatMorpherError("the command server needs a POSIX system (fork and descriptor passing); "
                              "commands run on their own here")
    if not args.idle_minutes > 0:
        raise MatMorpherError(f"{{idle_minutes}} must be > 0 (got {args.idle_minutes})", setting="idle_minutes")
    if args.action == "status":
        status = cs.ping()
        print(_describe(status) if status else "no command server is running for this installation")
        return 0
    if args.action == "stop":
        pid = cs.stop()
        print(f"stopped the command server (pid {pid})" if pid else
              "no command server is running for this installation")
        return 0
    if args.action == "run":
        def ready(status):
            print(f"matmorpher: {_describe(status)}; Ctrl-C stops it", file=sys.stderr, flush=True)

        from .. import main

        try:
            code = cs.serve(main, args.idle_minutes, warm_up=not args.no_warm_up, ready=ready)
        except KeyboardInterrupt:
            return 0
        if code == 1:
            raise MatMorpherError("a command server of this installation is already running "
                                  "(`matmorpher server status`)")
        return code
    return _start(args, cs)


def _start(args, cs) -> int:
    path = cs.socket_path()  # the installation's key, read once (it walks the engine's files)
    status = cs.ping(path)
    if status:
        print(f"already running: {_describe(status)}")
        return 0
    log_path = path.with_suffix(".log")
    cs.prepare_runtime_dir(path)
    command = [sys.executable, "-c", f"import sys; from {__package__.rpartition('.')[0]} import main; "
               "sys.exit(main(sys.argv[1:]))", "server", "run", "--idle-minutes", str(args.idle_minutes)]
    if args.no_warm_up:
        command.append("--no-warm-up")
    print("matmorpher: starting the command server (loading the engine and its kernels) ...", file=sys.stderr,
          flush=True)
    t0 = time.perf_counter()
    with open(log_path, "ab") as log:
        proc = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                                start_new_session=True, close_fds=True,
                                env={**os.environ, "MATMORPHER_SERVER": "off"})
    while time.perf_counter() - t0 < START_TIMEOUT_S:
        status = cs.ping(path)
        if status:
            print(f"ready in {time.perf_counter() - t0:.1f} s: {_describe(status)}")
            return 0
        if proc.poll() is not None:
            status = cs.ping(path)  # another start won the race
            if status:
                print(f"already running: {_describe(status)}")
                return 0
            raise MatMorpherError(f"the command server stopped while starting (exit {proc.returncode}); "
                                  f"see {log_path}")
        time.sleep(0.1)
    proc.terminate()
    raise MatMorpherError(f"the command server was not ready after {START_TIMEOUT_S:.0f} s; see {log_path}")

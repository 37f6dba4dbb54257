# SPDX-License-Identifier: GPL-3.0-or-later
"""A resident process that runs ``matmorpher`` commands with everything already loaded. Uses no bpy.

Why: a command's own work can be a fraction of a second, but a new interpreter first
imports NumPy, SciPy and Numba, sets up Numba's compiler and loads each cached kernel
(``tests/benchmarks/bench_command_overhead.py`` prints what that costs). Lazy imports
cannot remove Numba's fixed part, so a user who runs thousands of commands starts one
*command server* instead (``matmorpher server start``):

- The server imports the engine and runs a warm-up (the demo pipeline on 128 px materials)
  so that the compiled kernels are loaded, then waits on a Unix socket.
- The ``matmorpher`` entry point (:func:`run_through_server`) first looks for a server of
  this very installation. It sends its arguments, folder, environment, umask and priority,
  and its standard streams themselves (the file descriptors, passed over the socket), so the
  command prints to the user's terminal, reads the same files and writes files with the
  same permissions as when it runs on its own.
- The server forks a child per command: the child is the warm process, so its imports and
  kernels cost nothing, and what one command changes in its memory never reaches another.
  The child runs the command line's ``main`` and sends back its exit status.
- The client waits, forwards Ctrl-C, termination and hang-up to the child (which then
  cancels as a plain command does: no partial output), and exits with the child's status.
  A child whose client disappears interrupts itself.

A server is only used when its *key* matches the client's: the interpreter, the engine's
files (paths, sizes, modification times) and the environment variables read at import time
(``MATMORPHER_NO_JIT``, ``NUMBA_*``). An edited or upgraded installation therefore never
runs on a stale server: the client finds no socket for its key and runs the command itself.
``MATMORPHER_SERVER=off`` never uses a server; ``MATMORPHER_SERVER_STATS=1`` makes the
client print the worker's CPU and wall time (the benchmark reads it). The socket lives in a folder only the user
can open (``$XDG_RUNTIME_DIR/matmorpher`` or ``/tmp/matmorpher-<uid>``;
``MATMORPHER_RUNTIME_DIR`` chooses another). The server stops after ``idle_minutes``
without a command or with ``matmorpher server stop``. POSIX only (it needs ``fork`` and
descriptor passing); elsewhere every command runs on its own, as without a server.

This module imports only the standard library at the top: the client runs it before any
engine import.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import socket
import struct
import sys
import threading
import time
from pathlib import Path
from typing import NamedTuple

__all__ = ["ServerStatus", "supported", "server_key", "socket_path", "prepare_runtime_dir", "run_through_server",
           "ping", "stop", "serve", "IMPORT_TIME_ENV"]

IMPORT_TIME_ENV = ("MATMORPHER_NO_JIT",)
"""Environment variables the engine reads when it is imported (plus every ``NUMBA_*``): a server
whose values differ from the client's would run the command with other settings, so they are
part of the key."""

_HEADER = struct.Struct("!I")
_MAX_MESSAGE = 16 << 20
_MAX_SOCKET_PATH = 100
"""Bytes of a socket's path that every POSIX system accepts (Linux 107, macOS 103)."""
_CONNECT_TIMEOUT_S = 2.0
"""How long a client waits for a server to accept and fork; past it the command runs on its own."""


def supported() -> bool:
    """Whether this platform can run a command server (``fork`` and descriptor passing).

    Returns
    -------
    bool
    """
    return os.name == "posix" and hasattr(os, "fork") and hasattr(socket, "send_fds")


def _engine_dir() -> Path:
    """The engine's package folder (``matmorpher_addon``, this module's grandparent): every module a
    command can import is under it."""
    return Path(__file__).resolve().parents[1]


def server_key(engine_dir: Path | None = None, environ: dict | None = None) -> str:
    """The identity of an installation and its import-time settings (see the module docstring).

    Parameters
    ----------
    engine_dir : Path, optional
        The engine package's folder (default: this module's).
    environ : dict, optional
        The environment (default ``os.environ``).

    Returns
    -------
    str
        16 hex digits; a server and a client with different keys never meet.
    """
    engine_dir = engine_dir or _engine_dir()
    environ = os.environ if environ is None else environ
    h = hashlib.sha256()
    h.update(sys.executable.encode())
    h.update(str(engine_dir).encode())
    for path in sorted(p for p in engine_dir.rglob("*.py") if "__pycache__" not in p.parts):
        st = path.stat()
        h.update(f"{path.relative_to(engine_dir)}:{st.st_size}:{st.st_mtime_ns};".encode())
    for name in sorted(k for k in environ if k in IMPORT_TIME_ENV or k.startswith("NUMBA_")):
        h.update(f"{name}={environ[name]};".encode())
    return h.hexdigest()[:16]


def _runtime_dir(environ: dict | None = None) -> Path:
    environ = os.environ if environ is None else environ
    chosen = environ.get("MATMORPHER_RUNTIME_DIR", "").strip()
    if chosen:
        return Path(chosen)
    xdg = environ.get("XDG_RUNTIME_DIR", "").strip()
    if xdg and os.path.isdir(xdg):
        return Path(xdg) / "matmorpher"
    return Path("/tmp") / f"matmorpher-{os.getuid()}"


def socket_path(key: str | None = None, environ: dict | None = None) -> Path:
    """Where the server of ``key`` (default: this installation's) listens.

    Parameters
    ----------
    key : str, optional
    environ : dict, optional

    Returns
    -------
    Path
    """
    return _runtime_dir(environ) / f"server-{key or server_key(environ=environ)}.sock"


def _private_dir(path: Path) -> None:
    """Create ``path`` with mode 0700 and refuse one that another user owns or can open."""
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    st = path.stat()
    if st.st_uid != os.getuid() or st.st_mode & 0o077:
        raise PermissionError(f"{path} is not a private folder of this user (owner {st.st_uid}, mode "
                              f"{st.st_mode & 0o777:o}); remove it or set MATMORPHER_RUNTIME_DIR")


def prepare_runtime_dir(path: Path) -> None:
    """Check that a server can listen at ``path`` and create its private folder.

    Parameters
    ----------
    path : Path
        The socket's path (:func:`socket_path`).

    Raises
    ------
    MatMorpherError
        A path too long for a Unix socket, or a folder that is not private to this user, in words
        that say what to do.
    """
    from ..errors import MatMorpherError

    if len(os.fsencode(path)) > _MAX_SOCKET_PATH:
        raise MatMorpherError(f"the command server's socket path {path} is too long for a Unix socket "
                              f"({len(os.fsencode(path))} bytes, at most {_MAX_SOCKET_PATH}); set "
                              "MATMORPHER_RUNTIME_DIR to a shorter folder")
    try:
        _private_dir(path.parent)
    except OSError as exc:
        raise MatMorpherError(f"cannot use {path.parent} for the command server's socket: {exc}") from exc


# --- messages: a 4-byte length and a JSON object ---------------------------------------------

def _send(sock: socket.socket, obj: dict, fds: list[int] | None = None) -> None:
    data = json.dumps(obj).encode()
    data = _HEADER.pack(len(data)) + data
    if fds:
        sent = socket.send_fds(sock, [data], fds)
        data = data[sent:]
    if data:
        sock.sendall(data)


def _receive(sock: socket.socket, with_fds: bool = False) -> tuple[dict | None, list[int]]:
    """One message (None at the end of the stream) and the descriptors that came with it."""
    fds: list[int] = []
    buf = b""
    while len(buf) < _HEADER.size or len(buf) < _HEADER.size + _HEADER.unpack_from(buf)[0]:
        if with_fds and not buf:
            chunk, got, _flags, _addr = socket.recv_fds(sock, 1 << 16, 3)
            fds.extend(got)
        else:
            chunk = sock.recv(1 << 16)
        if not chunk:
            for fd in fds:
                os.close(fd)
            return None, []
        buf += chunk
        if len(buf) >= _HEADER.size and _HEADER.unpack_from(buf)[0] > _MAX_MESSAGE:
            raise ValueError("message too long")
    n = _HEADER.unpack_from(buf)[0]
    return json.loads(buf[_HEADER.size:_HEADER.size + n]), fds


def _connect(path: Path, timeout: float = _CONNECT_TIMEOUT_S) -> socket.socket | None:
    if not path.exists():
        return None
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.settimeout(timeout)
    try:
        sock.connect(str(path))
    except OSError:
        sock.close()
        return None
    return sock


# --- client ----------------------------------------------------------------------------------

def _stream_encodings() -> list[list[str | None]]:
    out = []
    for stream in (sys.stdin, sys.stdout, sys.stderr):
        out.append([getattr(stream, "encoding", None), getattr(stream, "errors", None)])
    return out


def run_through_server(argv: list[str]) -> int | None:
    """Run one command line in this installation's server, if one is running.

    Parameters
    ----------
    argv : list of str
        The arguments after the program name.

    Returns
    -------
    int or None
        The command's exit status, or None when no server took it (none running, another key,
        ``MATMORPHER_SERVER=off``, an unsupported platform): the caller then runs it itself.
    """
    if os.environ.get("MATMORPHER_SERVER", "").strip().lower() in ("off", "0", "no", "false"):
        return None
    if not supported() or not argv or argv[0] in ("server", "-h", "--help", "--version"):
        return None
    try:
        sock = _connect(socket_path())
    except OSError:
        return None
    if sock is None:
        return None
    with sock:
        umask = os.umask(0o022)
        os.umask(umask)
        request = {"op": "run", "argv": list(argv), "argv0": sys.argv[0] if sys.argv else "matmorpher",
                   "cwd": os.getcwd(), "env": dict(os.environ), "umask": umask,
                   "nice": os.getpriority(os.PRIO_PROCESS, 0), "streams": _stream_encodings()}
        with _SignalForwarder() as forwarder:  # from before the request: a Ctrl-C is never lost in between
            try:
                _send(sock, request, [0, 1, 2])
                started, _ = _receive(sock)
            except (OSError, ValueError):
                started = None  # nothing ran yet (the child's first message is its pid): run it here
            if not started or "pid" not in started:
                forwarder.replay_here()  # a Ctrl-C sent meanwhile stops this process as it would have
                return None
            pid = int(started["pid"])
            forwarder.to(pid)
            sock.settimeout(None)
            done, _ = _receive(sock)  # a forwarded signal does not end the wait: recv resumes after the handler
        return _child_status(done, pid)


class _SignalForwarder:
    """While the client waits, the signals a user sends it (Ctrl-C, SIGTERM, SIGHUP) go to the served
    command's process: those that arrive before its pid is known are kept and sent when it is (or, when
    no command was started, sent to this process again once its own handlers are back)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

    def __init__(self):
        self.pid: int | None = None
        self.pending: list[int] = []
        self.previous: dict = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():  # signal handlers live on the main thread
            self.previous = {s: signal.signal(s, self._on_signal) for s in self.SIGNALS}
        return self

    def _on_signal(self, signum, _frame):
        if self.pid is None:
            self.pending.append(signum)
            return
        try:
            os.kill(self.pid, signum)
        except ProcessLookupError:
            pass

    def to(self, pid: int) -> None:
        """Forward to ``pid`` from now on, and the signals kept so far."""
        self.pid = pid
        for signum in self.pending:
            self._on_signal(signum, None)
        self.pending.clear()

    def replay_here(self) -> None:
        """Put the previous handlers back and send this process the first signal kept, if any."""
        self._restore()
        if self.pending:
            os.kill(os.getpid(), self.pending[0])

    def _restore(self) -> None:
        for s, handler in self.previous.items():
            signal.signal(s, handler)
        self.previous = {}

    def __exit__(self, *exc):
        self._restore()
        return False


def _child_status(done: dict | None, pid: int) -> int:
    """The served command's exit status from its last message (or 1, said in one line, without one)."""
    if done is not None and os.environ.get("MATMORPHER_SERVER_STATS", "").strip() not in ("", "0"):
        print(f"matmorpher: served by the command server's worker pid {pid}: CPU {done.get('cpu_s', 0):.3f} s, "
              f"wall {done.get('wall_s', 0):.3f} s", file=sys.stderr)
    if done is None or "status" not in done:
        print(f"matmorpher: error: the command server's worker (pid {pid}) ended without an exit status; "
              "rerun with MATMORPHER_SERVER=off to run the command on its own", file=sys.stderr)
        return 1
    return int(done["status"])


def _ask(path: Path, op: str) -> dict | None:
    """The server's reply to one request without descriptors ("ping", "stop"); None when none answers."""
    sock = _connect(path)
    if sock is None:
        return None
    with sock:
        try:
            _send(sock, {"op": op})
            reply, _ = _receive(sock)
        except (OSError, ValueError):
            return None
    return reply


class ServerStatus(NamedTuple):
    """What a running server says of itself (``matmorpher server status``). (A named tuple, not a
    dataclass: the client imports this module first, and ``dataclasses`` would cost it ``inspect``.)"""

    pid: int
    key: str
    started: float
    """``time.time()`` when it became ready."""
    warm_up_s: float
    commands: int
    """Commands started so far."""
    idle_minutes: float
    socket: str


def ping(path: Path | None = None) -> ServerStatus | None:
    """The status of the server at ``path`` (default: this installation's), or None when none answers.

    Parameters
    ----------
    path : Path, optional

    Returns
    -------
    ServerStatus or None
    """
    reply = _ask(path or socket_path(), "ping")
    return ServerStatus(**reply) if reply else None


def stop(path: Path | None = None, timeout_s: float = 10.0) -> int | None:
    """Ask the server at ``path`` to stop and wait until its socket is gone.

    Parameters
    ----------
    path : Path, optional
    timeout_s : float

    Returns
    -------
    int or None
        The stopped server's pid, or None when none was running.
    """
    path = path or socket_path()
    reply = _ask(path, "stop")
    if reply is None:
        return None
    deadline = time.monotonic() + timeout_s
    while path.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    return int(reply["pid"])


# --- server ----------------------------------------------------------------------------------

def _warm_up(main) -> float:
    """Load the kernels the commands use: the demo pipeline on small materials through ``main`` (the
    command line's), its prints and warnings discarded (a warning shown here would count as shown for
    every later command)."""
    import contextlib
    import io
    import logging
    import tempfile
    import warnings

    t0 = time.perf_counter()
    threads = os.environ.get("MATMORPHER_THREADS")
    os.environ["MATMORPHER_THREADS"] = "1"  # no pool threads alive in the process that forks
    try:
        with tempfile.TemporaryDirectory(prefix="matmorpher-warm-up-") as tmp, warnings.catch_warnings(), \
                contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            warnings.simplefilter("ignore")
            main(["demo", "--out", os.path.join(tmp, "demo"), "--resolution", "128", "--frames", "2"])
            main(["contours", os.path.join(tmp, "demo", "tiles"), "--json", os.path.join(tmp, "c.json")])
    finally:
        if threads is None:
            os.environ.pop("MATMORPHER_THREADS", None)
        else:
            os.environ["MATMORPHER_THREADS"] = threads
        logging.getLogger().handlers.clear()  # each command's cli.main sets up its own
    return time.perf_counter() - t0


def _release_free_heap() -> None:
    """Give the memory the warm-up freed back to the system (glibc's ``malloc_trim``), before any fork.

    Freed blocks stay in the C allocator's heap. A child that reuses them writes to pages it shares
    with the server, and each such page is first copied for it (copy-on-write); released pages are
    instead mapped afresh, which costs the child less. On this project's 2-core machine the first
    multi-scale detection in a child took 0.05–0.2 s less with the heap released (its second
    detection, on pages it already owns, is as fast either way). Elsewhere than glibc this does nothing.
    """
    try:
        import ctypes

        libc = ctypes.CDLL(None)
        trim = getattr(libc, "malloc_trim", None)
    except (OSError, AttributeError):
        return
    if trim is not None:
        trim(0)


def _reopen_streams(encodings: list) -> None:
    """The child's sys.stdin/stdout/stderr on descriptors 0–2 (now the client's), buffered as Python
    buffers a process's own streams (line by line on a terminal)."""
    streams = []
    for fd, (encoding, errors) in enumerate(encodings):
        mode = "r" if fd == 0 else "w"
        line = fd == 2 or os.isatty(fd)
        try:
            streams.append(open(fd, mode, buffering=1 if line and fd else -1, encoding=encoding or "utf-8",
                                errors=errors or "strict", closefd=False))
        except OSError:
            streams.append(None)
    sys.stdin, sys.stdout, sys.stderr = streams
    sys.__stdin__, sys.__stdout__, sys.__stderr__ = streams


def _watch_client(conn: socket.socket) -> None:
    """Interrupt this child when its client goes away (killed, or its terminal closed)."""
    import select
    import threading

    def watch():
        try:
            select.select([conn], [], [])
            if not conn.recv(1, socket.MSG_PEEK):
                os.kill(os.getpid(), signal.SIGINT)
        except OSError:
            pass

    threading.Thread(target=watch, name="matmorpher-client-watch", daemon=True).start()


def _run_child(main, conn: socket.socket, request: dict, fds: list[int]) -> None:
    """In the forked child: become the client's command and run ``main`` (the command line's). Never
    returns."""
    started = time.perf_counter()
    status = 1
    try:
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGHUP, signal.SIG_DFL)
        for target, fd in enumerate(fds[:3]):
            os.dup2(fd, target)
        for fd in fds:
            if fd > 2:
                os.close(fd)
        os.environ.clear()
        os.environ.update(request["env"])
        os.umask(int(request["umask"]))
        if int(request["nice"]) > os.getpriority(os.PRIO_PROCESS, 0):
            os.setpriority(os.PRIO_PROCESS, 0, int(request["nice"]))
        _reopen_streams(request["streams"])
        sys.argv = [request["argv0"], *request["argv"]]
        for module in list(sys.modules.values()):  # warnings count as new, as in a fresh process
            registry = getattr(module, "__warningregistry__", None)
            if isinstance(registry, dict):
                registry.clear()
        _send(conn, {"pid": os.getpid()})
        _watch_client(conn)
        try:
            os.chdir(request["cwd"])
        except OSError as exc:
            print(f"matmorpher: error: cannot enter the folder {request['cwd']} ({exc.strerror})", file=sys.stderr)
            status = 2
        else:
            try:
                status = main(list(request["argv"]))
            except SystemExit as exc:  # argparse: --help, a usage error
                status = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
            except KeyboardInterrupt:  # outside main's own handler (before it started)
                status = 130
    except BaseException as exc:  # a bug of the server itself: say it, never hang the client
        try:
            print(f"matmorpher: error: the command server failed ({type(exc).__name__}: {exc}); rerun with "
                  "MATMORPHER_SERVER=off", file=sys.stderr)
        except Exception:
            pass
    finally:
        # Done: a Ctrl-C or the client's leaving can no longer interrupt anything (and must not raise
        # past this point, into the server's own code that this child inherited).
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except BaseException:
                pass
        try:
            import resource

            usage = resource.getrusage(resource.RUSAGE_SELF)  # this child's threads, not the server's
            _send(conn, {"status": int(status), "cpu_s": round(usage.ru_utime + usage.ru_stime, 4),
                         "wall_s": round(time.perf_counter() - started, 4)})
        except BaseException:
            pass
        os._exit(int(status) & 0xFF)


def serve(main, idle_minutes: float = 30.0, warm_up: bool = True, ready=None) -> int:
    """Run a command server in this process until it is stopped or idle for ``idle_minutes``.

    Parameters
    ----------
    main : callable
        ``main(argv) -> int``: the command line (``cli.main``; passed in, so that this module, which
        the entry point imports, imports no command line).
    idle_minutes : float
        Minutes without a command after which it stops.
    warm_up : bool
        Load the kernels first (False: each command loads what it needs, as a plain command does).
    ready : callable, optional
        Called with the :class:`ServerStatus` once it listens.

    Returns
    -------
    int
        0 when stopped or idle; 1 when another server of this installation already runs.
    """
    import fcntl

    key = server_key()
    path = socket_path(key)
    prepare_runtime_dir(path)
    lock = open(path.with_suffix(".lock"), "w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.close()
        return 1  # another server of this key is starting or running
    try:
        warm_up_s = _warm_up(main) if warm_up else 0.0
        import gc

        gc.collect()
        gc.freeze()  # the children's collections then skip the warm objects: no copy of their pages
        _release_free_heap()
        if path.exists():
            path.unlink()  # left by a server that was killed (the lock says none runs)
        listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        listener.bind(str(path))
        os.chmod(path, 0o600)
        listener.listen(64)
        listener.settimeout(max(1.0, idle_minutes * 60.0))
        signal.signal(signal.SIGCHLD, signal.SIG_IGN)  # the children are reaped by the system
        status = ServerStatus(pid=os.getpid(), key=key, started=time.time(), warm_up_s=round(warm_up_s, 3),
                              commands=0, idle_minutes=idle_minutes, socket=str(path))
        if ready is not None:
            ready(status)
        commands = 0
        try:
            while True:
                try:
                    conn, _ = listener.accept()
                except socket.timeout:
                    return 0
                with conn:
                    conn.settimeout(_CONNECT_TIMEOUT_S)
                    try:
                        request, fds = _receive(conn, with_fds=True)
                    except (OSError, ValueError):
                        continue
                    if request is None:
                        continue
                    op = request.get("op")
                    if op == "ping":
                        _send(conn, {**status._asdict(), "commands": commands})
                    elif op == "stop":
                        _send(conn, {"pid": os.getpid()})
                        return 0
                    elif op == "run" and len(fds) == 3:
                        commands += 1
                        pid = os.fork()
                        if pid == 0:
                            try:
                                listener.close()
                                conn.settimeout(None)
                                _run_child(main, conn, request, fds)
                            finally:  # never back into the server's loop (or its clean-up) in a child
                                os._exit(1)
                    for fd in fds:
                        os.close(fd)
        finally:
            listener.close()
            if path.exists():
                path.unlink()
    finally:
        lock.close()

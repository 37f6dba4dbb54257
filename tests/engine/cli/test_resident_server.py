# SPDX-License-Identifier: GPL-3.0-or-later
"""The command server: a served command behaves as a plain one.

The server runs in its own process (``matmorpher server start``) with a private runtime
folder per test module; every check compares a command run through it with the same
command run on its own (``MATMORPHER_SERVER=off``), and reads the server's own count of
the commands it ran, so a test cannot pass by a client quietly running the command itself.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from matmorpher.matmorpher_addon.cli import resident_server

pytestmark = pytest.mark.skipif(not resident_server.supported(), reason="the command server needs POSIX fork")

REPO = Path(__file__).resolve().parents[3]


def _env(runtime: Path, **extra) -> dict:
    env = dict(os.environ, MATMORPHER_RUNTIME_DIR=str(runtime), PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    env.pop("MATMORPHER_SERVER", None)
    env.update(extra)
    return env


def _matmorpher(args, env, cwd=None, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "matmorpher", *args], env=env, cwd=cwd, capture_output=True,
                          text=True, timeout=300, **kw)


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """A running server (no warm-up: each served command loads its kernels, as a plain one does)."""
    runtime = tmp_path_factory.mktemp("runtime")
    env = _env(runtime)
    started = _matmorpher(["server", "start", "--no-warm-up", "--idle-minutes", "10"], env)
    assert started.returncode == 0, started.stderr
    path = resident_server.socket_path(environ=env)
    try:
        yield env, path
    finally:
        status = resident_server.ping(path)
        _matmorpher(["server", "stop"], env)
        if status and resident_server.ping(path):  # pragma: no cover - a stop that did not work
            os.kill(status.pid, signal.SIGKILL)


@pytest.fixture(scope="module")
def material(demo_folders):
    return demo_folders("materials", 96, seed=3)


def _served(path: Path) -> int:
    status = resident_server.ping(path)
    assert status is not None, "the server is not running"
    return status.commands


def test_server_key_follows_the_engine_files_and_the_import_settings(tmp_path):
    engine = tmp_path / "engine"
    (engine / "sub").mkdir(parents=True)
    (engine / "a.py").write_text("x = 1\n")
    (engine / "sub" / "b.py").write_text("y = 2\n")
    env = {"HOME": "/h"}
    key = resident_server.server_key(engine, env)
    assert resident_server.server_key(engine, dict(env, MATMORPHER_THREADS="1")) == key  # read per command
    assert resident_server.server_key(engine, dict(env, MATMORPHER_NO_JIT="1")) != key
    assert resident_server.server_key(engine, dict(env, NUMBA_OPT="0")) != key
    (engine / "sub" / "b.py").write_text("y = 22\n")  # an edited installation never meets the old server
    assert resident_server.server_key(engine, env) != key


def test_the_default_key_covers_every_engine_module(tmp_path):
    import matmorpher.matmorpher_addon as engine

    assert resident_server._engine_dir() == Path(engine.__file__).resolve().parent
    # so an edit of a module outside cli/ (here: the contour detector) changes the key too
    import matmorpher.matmorpher_addon.contours.multiscale as module

    assert Path(module.__file__).resolve().is_relative_to(resident_server._engine_dir())


def test_a_served_command_prints_writes_and_exits_as_a_plain_one(server, material, tmp_path):
    env, path = server
    plain = dict(env, MATMORPHER_SERVER="off")
    before = _served(path)
    # relative paths from the client's folder; an info report on stdout
    a, b = (_matmorpher(["info", "tiles"], e, cwd=material) for e in (env, plain))
    assert (a.returncode, a.stdout, a.stderr) == (b.returncode, b.stdout, b.stderr) and a.returncode == 0
    # a user mistake: the same one line and exit status 2
    a, b = (_matmorpher(["info", "no_such_folder"], e, cwd=material) for e in (env, plain))
    assert (a.returncode, a.stdout, a.stderr) == (b.returncode, b.stdout, b.stderr) and a.returncode == 2
    assert a.stderr.count("\n") == 1 and "no_such_folder" in a.stderr
    # argparse's own usage error, exit 2
    a, b = (_matmorpher(["info", "tiles", "--no-such-flag"], e, cwd=material) for e in (env, plain))
    assert (a.returncode, a.stderr) == (b.returncode, b.stderr) == (2, b.stderr)
    assert "unrecognized arguments" in a.stderr
    # files written with the client's umask, not the server's
    out = tmp_path / "c.json"
    a = _matmorpher(["contours", str(material / "tiles"), "--json", str(out)], env,
                    preexec_fn=lambda: os.umask(0o027))
    assert a.returncode == 0, a.stderr
    assert (out.stat().st_mode & 0o777) == 0o640
    b = _matmorpher(["contours", str(material / "tiles"), "--json", str(tmp_path / "d.json")], plain)
    assert a.stdout.split("\n")[0].split(",")[:2] == b.stdout.split("\n")[0].split(",")[:2]  # curves, points
    assert _served(path) == before + 4


def test_commands_bypass_a_server_of_other_settings_or_when_told(server, material):
    env, path = server
    before = _served(path)
    for e in (dict(env, MATMORPHER_SERVER="off"), dict(env, MATMORPHER_NO_JIT="1")):
        r = _matmorpher(["info", str(material / "tiles")], e)
        assert r.returncode == 0 and "tiles" in r.stdout
    assert _served(path) == before  # both ran on their own
    assert resident_server.socket_path(environ=dict(env, MATMORPHER_NO_JIT="1")) != path


def test_ctrl_c_reaches_the_served_command_and_leaves_no_output(server, material, tmp_path):
    env, path = server
    before = _served(path)
    out = tmp_path / "g.npz"
    # 300 outer iterations: ~10 s of work whatever the machine, so the Ctrl-C always lands inside it
    proc = subprocess.Popen([sys.executable, "-m", "matmorpher", "transport", str(material / "tiles"),
                             str(material / "planks"), "--iterations", "300", "--out", str(out)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while _served(path) == before and time.monotonic() < deadline:  # the server has forked its child
        time.sleep(0.05)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    _stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr and not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name != out.name and "g" in p.name]  # no temporary left


def test_server_status_and_a_second_start(server):
    env, path = server
    r = _matmorpher(["server", "status"], env)
    assert r.returncode == 0 and f"socket {path}" in r.stdout
    r = _matmorpher(["server", "start"], env)
    assert r.returncode == 0 and r.stdout.startswith("already running")


def test_a_socket_path_too_long_is_one_line_naming_the_setting(tmp_path):
    env = _env(tmp_path / ("d" * 120))
    r = _matmorpher(["server", "start"], env)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "too long" in r.stderr and "MATMORPHER_RUNTIME_DIR" in r.stderr
    assert not (tmp_path / ("d" * 120)).exists()


@pytest.mark.skipif(not resident_server.supported(), reason="no command server on this platform")
def test_a_ctrl_c_before_the_served_commands_pid_is_known_reaches_it():
    """A Ctrl-C that lands while the client still waits for the served command's pid is kept and sent on
    once the pid is known (it used to be lost: the client's handlers were installed only after the pid)."""
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        with resident_server._SignalForwarder() as forwarder:
            os.kill(os.getpid(), signal.SIGINT)  # before the pid: kept, this process goes on
            time.sleep(0.05)
            assert forwarder.pending == [signal.SIGINT]
            forwarder.to(child.pid)
        assert child.wait(timeout=10) == -signal.SIGINT
    finally:
        child.kill()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handlers are back


@pytest.mark.skipif(not resident_server.supported(), reason="no command server on this platform")
def test_a_ctrl_c_while_no_command_was_started_stops_the_client_itself():
    """When the server took no command (the client will run it itself), a Ctrl-C kept meanwhile is sent
    to the client again with its own handlers back: a KeyboardInterrupt, as without a server."""
    with pytest.raises(KeyboardInterrupt):
        with resident_server._SignalForwarder() as forwarder:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            forwarder.replay_here()
            time.sleep(0.5)

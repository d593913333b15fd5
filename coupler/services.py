"""Participant services: a participant (solid or fluid) served over ZeroMQ, and the coupler's launcher for them.

Service side
    serve(kind, endpoint, parent_pid=None, idle_grace=2.0) -> int
        Binds a REP socket at `endpoint` and answers requests (sphcore.wire, docs/protocol.md) until told to shut
        down, until its coupler has gone (every connection that completed a handshake closed and none came back
        within `idle_grace` seconds), or until the process `parent_pid` has died (also Linux PR_SET_PDEATHSIG).
        Never dies on a bad request: every request gets a reply, an error reply when it cannot be served.
        Run as `python -m solid_service --endpoint tcp://127.0.0.1:PORT [--parent-pid PID]` (or fluid_service,
        or `sphfsi serve solid|fluid --endpoint ...`).

Coupler side: how the runner gets remote participants

    from coupler.services import remote_participants
    kinds = [k for k in ("solid", "fluid") if getattr(case, k) is not None]   # what the scene declares
    with remote_participants(kinds, raw_case, source) as participants:
        infos = [p.initialise() for p in participants]
        ...  # participants: coupler.remote.RemoteParticipant objects, in the order of `kinds`, handshake done,
             # not yet initialised; used exactly as the in-process ones (p.kind, p.advance(t), ...)

    `raw_case` is the second value of sphcore.case.load_case (overrides applied), `source` the case file name.
    Keyword options (all optional, those of ServiceGroup): start_timeout [s] for a service to come up (60),
    timeout [s] per request (60), long_timeout [s] for initialise and advance (None: no limit; a dead service
    still ends the wait at once), stop_timeout [s] (5), log (a file for the services' output; default: inherited).

    On leaving the block, normally, on an exception or on Ctrl-C, every service is asked to shut down; one that
    does not exit within `stop_timeout` seconds is terminated, then killed. The services cannot outlive the
    coupler process either: they watch its pid and get SIGTERM from the kernel when it dies (PR_SET_PDEATHSIG),
    and a last atexit hook kills any launched child still running. Services are started in their own session,
    so a Ctrl-C at the terminal reaches only the coupler, which then stops them as above.

    The same with more control:

    with ServiceGroup(start_timeout=60.0, timeout=60.0, long_timeout=None, stop_timeout=5.0) as group:
        handle = group.launch("solid")                  # ServiceHandle: .kind, .endpoint, .process, .info
        solid = group.connect(handle, raw_case, source)  # RemoteParticipant bound to that process
        participants = group.participants(["solid", "fluid"], raw_case, source)  # launch all, then connect

    launch(kind, endpoint=None, timeout=60.0, ...) -> ServiceHandle starts one service without a group: the
    caller stops it with handle.stop(). Each launch picks a free loopback port (tcp://127.0.0.1:PORT), starts
    `python -m <kind>_service --endpoint ... --parent-pid <this pid> --quiet` and waits until the service
    answers the handshake (ServiceStartError naming the endpoint and the command if it exits first or does not
    answer within `timeout`). launch() with wait=False returns at once; handle.wait_ready(timeout) waits.

    Errors: ServiceStartError (a RemoteError, code "start_failed" or "timeout") when a service does not come up;
    the participant calls raise what coupler.remote documents (ParticipantFailure, CaseError, RemoteError:
    a runner should turn RemoteError into its own run failure). The kernel's parent-death signal follows the
    launching *thread*, so it is requested only for services launched from the main thread; from other threads
    the pid watch and the connection monitor remain.
"""
import argparse
import atexit
import ctypes
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import zmq
from zmq.utils.monitor import recv_monitor_message

from coupler.participant import ParticipantFailure
from coupler.remote import DEFAULT_TIMEOUT, Channel, RemoteError, RemoteParticipant, set_socket_options
from sphcore import wire
from sphcore.case import CaseError

KINDS = {"solid": ("solid_service.participant", "SolidParticipant"),
         "fluid": ("fluid_service.participant", "FluidParticipant")}
DEFAULT_START_TIMEOUT = 60.0   # [s] for a service to answer its first handshake
DEFAULT_IDLE_GRACE = 2.0       # [s] a service without any coupler connection waits this long for one to return
DEFAULT_STOP_TIMEOUT = 5.0     # [s] for a service to exit after shutdown (then SIGTERM, then SIGKILL)
EXIT_BIND_FAILED = 4           # exit status of a service that cannot bind its endpoint
_POLL_MS = 200
# How long libgomp's idle worker threads spin before sleeping, in a service process (libgomp's default is 300 000
# spins, some milliseconds). Services take turns on the cores: a fluid service's workers still spinning when
# the solid service starts its sub-cycles take a core from it, and the other way round. Short enough to sleep
# between coupling calls, long enough to bridge a solver's back-to-back parallel loops. Measured on the
# default gate over 0.08 s, one run each: 2 000 spins 147 s, 20 000 123 s, 100 000 139 s, the default 134 s.
SERVICE_SPINCOUNT = "20000"
_ALL_OPERATIONS = ", ".join(dict.fromkeys(wire.CONTROL_OPERATIONS + tuple(wire.OPERATIONS)))


class ServiceStartError(RemoteError):
    """A launched service did not come up (exited, or did not answer the handshake in time)."""


class ServiceError(Exception):
    """A request the service refuses; `code` is a wire error code."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code


def participant_class(kind: str):
    """The participant class served for `kind` (imported on demand)."""
    if kind not in KINDS:
        raise ValueError(f"unknown participant kind {kind!r} (expected one of {', '.join(KINDS)})")
    import importlib
    module, name = KINDS[kind]
    return getattr(importlib.import_module(module), name)


def capabilities(cls) -> list[str]:
    """The participant operations `cls` offers (methods it defines)."""
    return [op for op in wire.OPERATIONS if callable(getattr(cls, op, None))]


# ======================================================================================= service side
def _case_error_line(e, raw: dict, source: str) -> str:
    try:
        from sphcore.case.load import _format  # the one-line message load_case gives for the same problem
        return _format(e, source, raw, set())
    except Exception:
        return f"{source}: {str(e).splitlines()[0]}"


def _number(value, name: str, op: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ServiceError(wire.BAD_MESSAGE, f"{op}: argument '{name}' must be a number, got {type(value).__name__}")
    return float(value)


def _points(value, name: str, op: str) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        a = None
    if a is None or a.ndim != 2 or a.shape[1] != 2:
        shape = getattr(a, "shape", None)
        raise ServiceError(wire.BAD_MESSAGE, f"{op}: argument '{name}' must be an (n, 2) float array"
                                             f"{f', got shape {shape}' if shape is not None else ''}")
    return a


class _BatchItemFailed(Exception):
    def __init__(self, op: str, index: int, cause: Exception):
        super().__init__(str(cause))
        self.op, self.index, self.cause = op, index, cause


class Service:
    """The request handler of one service: holds at most one participant. handle(frames) -> reply bytes never
    raises (except BaseExceptions such as KeyboardInterrupt). `factory(case, source)` builds the participant
    (default: the class of `kind`)."""

    def __init__(self, kind: str, factory=None):
        self.kind = kind
        self.factory = participant_class(kind) if factory is None else factory
        self.capabilities = capabilities(self.factory)
        self.participant = None
        self.source = None
        self.stopping = False

    def handle(self, frames: list[bytes]) -> bytes:
        if len(frames) != 1:
            return wire.encode_error(None, wire.BAD_MESSAGE, f"a request is one frame, got {len(frames)}")
        try:
            req = wire.decode_request(frames[0])
        except wire.WireError as e:
            return wire.encode_error(e.seq, e.code, str(e))
        try:
            start = time.perf_counter()
            result = self.dispatch(req.op, req.args)
            return wire.encode_reply(req.seq, result, busy=time.perf_counter() - start)
        except _BatchItemFailed as failed:
            return self._error_reply(req.seq, failed.op, failed.cause, item=failed.index)
        except Exception as e:
            return self._error_reply(req.seq, req.op, e)

    def _error_reply(self, seq, op: str, e: Exception, item: int | None = None) -> bytes:
        """The error reply for exception `e` raised by operation `op` (item `item` of a batch)."""
        where = {} if item is None else {"op": op, "index": item}
        if isinstance(e, ServiceError):
            return wire.encode_error(seq, e.code, str(e), **where)
        name = type(e).__name__
        if isinstance(e, ParticipantFailure):
            return wire.encode_error(seq, wire.PARTICIPANT_FAILURE, str(e), time=e.time, exception=name, **where)
        if isinstance(e, CaseError):
            return wire.encode_error(seq, wire.BAD_INPUT, str(e), exception=name, **where)
        if isinstance(e, ValueError):
            message = str(e) if self.source is None or str(e).startswith(self.source) else f"{self.source}: {e}"
            return wire.encode_error(seq, wire.BAD_INPUT, message, exception=name, **where)
        if isinstance(e, NotImplementedError):
            return wire.encode_error(seq, wire.NOT_SUPPORTED, f"{op}: {e}", exception=name, **where)
        if isinstance(e, wire.WireError):  # the result could not be encoded
            return wire.encode_error(seq, wire.INTERNAL, f"{op}: result cannot be sent: {e}", exception=name,
                                     **where)
        return wire.encode_error(seq, wire.INTERNAL, f"{op}: {name}: {e}", exception=name, **where)

    def handshake_info(self) -> dict:
        return {"protocol": wire.PROTOCOL_VERSION, "kind": self.kind, "capabilities": list(self.capabilities),
                "service_operations": list(wire.CONTROL_OPERATIONS), "pid": os.getpid(),
                "initialised": self.participant is not None}

    def dispatch(self, op: str, args: list):
        if op == "handshake":
            return self.handshake_info()
        if op == "shutdown":
            self.stopping = True
            return None
        if op == "initialise":
            return self._initialise(args)
        if op == "batch":
            return self._batch(args)
        if op not in wire.OPERATIONS:
            raise ServiceError(wire.UNKNOWN_OPERATION, f"no operation {op!r}; operations: {_ALL_OPERATIONS}")
        if op not in self.capabilities:
            raise ServiceError(wire.UNKNOWN_OPERATION, f"the {self.kind} participant does not offer {op!r} (it "
                                                       f"offers: {', '.join(self.capabilities)})")
        if self.participant is None:
            raise ServiceError(wire.NOT_INITIALISED, f"{op}: the {self.kind} participant is not initialised "
                                                     f"(send 'initialise' with the case first)")
        names = wire.OPERATIONS[op]
        if len(args) != len(names):
            raise ServiceError(wire.BAD_MESSAGE, f"{op} takes {len(names)} argument(s) ({', '.join(names)}), "
                                                 f"got {len(args)}")
        values = [_number(a, n, op) if n == "t" else _points(a, n, op) for a, n in zip(args, names)]
        result = getattr(self.participant, op)(*values)
        return list(result) if isinstance(result, tuple) else result

    def _batch(self, args: list) -> list:
        """Participant operations run in order in one round trip (docs/protocol.md, `batch`): [[result, busy]]
        per item; the first failing item ends the batch (the items before it have taken effect)."""
        if len(args) != 1 or not isinstance(args[0], list):
            raise ServiceError(wire.BAD_MESSAGE, "batch takes 1 argument: a list of [op, args] requests")
        items = args[0]
        for index, item in enumerate(items):  # all well-formed before any takes effect
            if not (isinstance(item, list) and len(item) == 2 and isinstance(item[0], str)
                    and isinstance(item[1], list)):
                raise ServiceError(wire.BAD_MESSAGE, f"batch item {index}: expected [op, args] with op a string "
                                                     f"and args a list")
            if item[0] not in wire.OPERATIONS or item[0] == "initialise":
                raise ServiceError(wire.BAD_MESSAGE, f"batch item {index}: {item[0]!r} is not a participant "
                                                     f"operation that a batch can carry")
        results = []
        for index, (op, op_args) in enumerate(items):
            start = time.perf_counter()
            try:
                result = self.dispatch(op, op_args)
            except Exception as e:
                raise _BatchItemFailed(op, index, e) from None
            results.append([result, time.perf_counter() - start])
        return results

    def _initialise(self, args: list):
        if len(args) != 2 or not isinstance(args[0], dict) or not isinstance(args[1], str):
            raise ServiceError(wire.BAD_MESSAGE, "initialise takes 2 arguments: the raw case (a map) and the "
                                                 "source name (a string)")
        raw, source = args
        self.participant = None  # replaced, or none if this initialise fails
        self.source = source
        from pydantic import ValidationError
        from sphcore.case.schema import Case
        try:
            case = Case.model_validate(raw)
        except ValidationError as e:
            raise CaseError(_case_error_line(e, raw, source)) from None
        participant = self.factory(case, source)
        info = participant.initialise()
        self.participant = participant
        return info


def _libc_prctl_pdeathsig(sig: int) -> bool:
    """Ask the kernel to send `sig` to this process when its parent (thread) dies. Linux only."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(1, int(sig), 0, 0, 0) == 0  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        return False


def process_alive(pid: int) -> bool:
    """True while `pid` exists and is not a zombie."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as f:
            state = f.read().rsplit(")", 1)[1].split()[0]
        return state not in ("Z", "X")
    except (OSError, IndexError):
        return True


class _ParentWatch:
    def __init__(self, pid: int, pdeathsig: bool):
        self.pid = pid
        self.direct = os.getppid() == pid
        if pdeathsig and self.direct:
            _libc_prctl_pdeathsig(signal.SIGTERM)

    def alive(self) -> bool:
        if self.direct and os.getppid() != self.pid:  # re-parented: the parent is gone
            return False
        return process_alive(self.pid)


class _PeerWatch:
    """Coupler connections seen by the service's socket monitor: a connection counts once its ZMTP handshake
    succeeded (so stray TCP connections do not); `gone()` when all such connections closed."""

    EVENTS = zmq.EVENT_ACCEPTED | zmq.EVENT_HANDSHAKE_SUCCEEDED | zmq.EVENT_DISCONNECTED

    def __init__(self, monitor: zmq.Socket):
        self.monitor = monitor
        self.open = set()
        self.had_peer = False

    def update(self) -> None:
        while self.monitor.poll(0):
            try:
                event = recv_monitor_message(self.monitor)
            except zmq.ZMQError:
                return
            kind, fd = event["event"], event["value"]
            if kind == zmq.EVENT_ACCEPTED:
                self.open.add(fd)
            elif kind == zmq.EVENT_HANDSHAKE_SUCCEEDED:
                self.had_peer = True
            elif kind == zmq.EVENT_DISCONNECTED:
                self.open.discard(fd)

    def gone(self) -> bool:
        return self.had_peer and not self.open


def serve(kind: str, endpoint: str, *, parent_pid: int | None = None, idle_grace: float = DEFAULT_IDLE_GRACE,
          pdeathsig: bool = True, factory=None, quiet: bool = False, context: zmq.Context | None = None) -> int:
    """Serve one `kind` participant at `endpoint` (see the module docstring). Returns the exit status:
    0 after shutdown, 0 when the coupler has gone (connections or parent process), EXIT_BIND_FAILED when the
    endpoint cannot be bound. A `factory(case, source)` replaces the participant class (for tests)."""
    def log(message):
        if not quiet:
            print(f"{kind} service [{os.getpid()}]: {message}", file=sys.stderr, flush=True)

    service = Service(kind, factory)
    ctx = context or zmq.Context.instance()
    sock = ctx.socket(zmq.REP)
    set_socket_options(sock)
    monitor = sock.get_monitor_socket(_PeerWatch.EVENTS)
    peers = _PeerWatch(monitor)
    try:
        sock.bind(endpoint)
    except zmq.ZMQError as e:
        sock.disable_monitor()
        monitor.close(linger=0)
        sock.close(linger=0)
        print(f"{kind} service: cannot bind {endpoint}: {e}", file=sys.stderr, flush=True)
        return EXIT_BIND_FAILED
    parent = _ParentWatch(parent_pid, pdeathsig) if parent_pid else None
    log(f"serving at {endpoint}")
    empty_since = None
    try:
        while True:
            if sock.poll(_POLL_MS, zmq.POLLIN):
                frames = sock.recv_multipart()
                sock.send(service.handle(frames))
                if service.stopping:
                    log("shutdown requested")
                    return 0
            peers.update()
            if peers.gone():
                empty_since = empty_since or time.monotonic()
                if time.monotonic() - empty_since >= idle_grace:
                    log("coupler disconnected; exiting")
                    return 0
            else:
                empty_since = None
            if parent is not None and not parent.alive():
                log(f"coupler process {parent_pid} is gone; exiting")
                return 0
    finally:
        sock.disable_monitor()
        monitor.close(linger=0)
        sock.close(linger=1000)  # lets the last reply (shutdown) leave


def main(kind: str, argv=None) -> int:
    """Entry point of `python -m <kind>_service` and `sphfsi serve <kind>`."""
    ap = argparse.ArgumentParser(prog=f"python -m {kind}_service", description=f"serve the {kind} participant")
    add_serve_arguments(ap)
    args = ap.parse_args(argv)
    return run_serve(kind, args)


def add_serve_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--endpoint", required=True, help="ZeroMQ endpoint to bind, e.g. tcp://127.0.0.1:5601")
    ap.add_argument("--parent-pid", type=int, default=None,
                    help="exit when this process (the coupler) dies")
    ap.add_argument("--idle-grace", type=float, default=DEFAULT_IDLE_GRACE,
                    help="seconds without any coupler connection before exiting (after a first one)")
    ap.add_argument("--no-pdeathsig", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--quiet", action="store_true", help="no log lines on stderr")


def run_serve(kind: str, args) -> int:
    # before numba loads libgomp, which reads it once; a value the user set wins
    os.environ.setdefault("GOMP_SPINCOUNT", SERVICE_SPINCOUNT)
    try:
        return serve(kind, args.endpoint, parent_pid=args.parent_pid, idle_grace=args.idle_grace,
                     pdeathsig=not args.no_pdeathsig, quiet=args.quiet)
    except KeyboardInterrupt:
        return 130


# ======================================================================================= coupler side
_LAUNCHED: set = set()  # Popen objects of services still to be stopped (killed at exit as a last resort)


@atexit.register
def _kill_leftovers() -> None:
    for proc in list(_LAUNCHED):
        if proc.poll() is None:
            proc.kill()
            try:
                proc.wait(1.0)
            except subprocess.TimeoutExpired:
                pass
        _LAUNCHED.discard(proc)


def free_loopback_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _project_root() -> str:
    return str(Path(__file__).resolve().parent.parent)


class ServiceHandle:
    """A launched service process: kind, endpoint, process (subprocess.Popen), info (its handshake reply).
    The handle keeps a connection of its own open until stop(), so that the service never sees the coupler as
    gone between the launch handshake and the RemoteParticipant's connection."""

    def __init__(self, kind: str, endpoint: str | None = None, *, python: str | None = None,
                 env: dict | None = None, log=None, quiet: bool = True, context: zmq.Context | None = None):
        participant_class(kind)  # an unknown kind fails here, before anything starts
        self.kind = kind
        self.who = f"{kind} service"
        self.python = python or sys.executable
        self.env = env
        self.log = log
        self.quiet = quiet
        self.context = context
        self.picked = endpoint is None
        self.endpoint = endpoint
        self.process = None
        self.channel = None
        self.info = None
        self._start()

    @property
    def command(self) -> list[str]:
        cmd = [self.python, "-m", f"{self.kind}_service", "--endpoint", self.endpoint, "--parent-pid",
               str(os.getpid())]
        if threading.current_thread() is not threading.main_thread():
            cmd.append("--no-pdeathsig")
        if self.quiet:
            cmd.append("--quiet")
        return cmd

    def _start(self) -> None:
        if self.picked:
            self.endpoint = f"tcp://127.0.0.1:{free_loopback_port()}"
        env = dict(os.environ if self.env is None else self.env)
        env["PYTHONPATH"] = os.pathsep.join([_project_root()] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
        out = self.log
        self.process = subprocess.Popen(self.command, env=env, stdin=subprocess.DEVNULL, stdout=out,
                                        stderr=subprocess.STDOUT if out is not None else None,
                                        start_new_session=True)
        _LAUNCHED.add(self.process)
        self.channel = Channel(self.endpoint, self.who, self.context)

    def wait_ready(self, timeout: float = DEFAULT_START_TIMEOUT) -> dict:
        """Wait until the service answers the handshake; returns its reply. Raises ServiceStartError."""
        deadline = time.monotonic() + timeout
        for attempt in range(3):
            try:
                reply = self.channel.request("handshake", (), max(0.0, deadline - time.monotonic()), self.process)
            except RemoteError as e:
                if e.code == "service_exited" and self.process.returncode == EXIT_BIND_FAILED and self.picked \
                        and attempt < 2:
                    self._discard()
                    self._start()  # the port was taken meanwhile: another one
                    continue
                status = self.process.poll()
                self._reap(0.0)  # it did not answer: no shutdown request, terminate it
                if e.code == "timeout":
                    raise ServiceStartError("timeout", f"{self.who} at {self.endpoint} did not answer the handshake "
                                                       f"within {timeout:g} s (command: {' '.join(self.command)})",
                                            self.endpoint) from None
                raise ServiceStartError("start_failed", f"{self.who} at {self.endpoint} did not start: "
                                                        f"{e if status is None else f'exited with status {status}'}"
                                                        f" (command: {' '.join(self.command)})",
                                        self.endpoint) from None
            break
        info = reply.result if reply.ok else None
        if not reply.ok or not isinstance(info, dict) or info.get("kind") != self.kind:
            self._reap(0.0)
            raise ServiceStartError("start_failed", f"{self.who} at {self.endpoint}: unexpected handshake reply "
                                                    f"{reply.error if not reply.ok else info!r}", self.endpoint)
        self.info = info
        return info

    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def shutdown(self, timeout: float = 1.0) -> bool:
        """Send shutdown; True if the service acknowledged it."""
        if not self.alive() or self.channel is None:
            return False
        try:
            return self.channel.request("shutdown", (), timeout, self.process).ok
        except RemoteError:
            return False

    def stop(self, timeout: float = DEFAULT_STOP_TIMEOUT, shutdown: bool = True) -> int | None:
        """Shut the service down (shutdown request, then SIGTERM, then SIGKILL); returns its exit status."""
        if shutdown:
            self.shutdown(timeout=min(1.0, timeout))
        self._reap(timeout)
        return self.process.returncode

    def _reap(self, timeout: float) -> None:
        """Wait `timeout` seconds for the process to exit, then SIGTERM it, then SIGKILL it."""
        proc = self.process
        try:
            proc.wait(max(timeout, 0.05))
        except subprocess.TimeoutExpired:
            proc.terminate()
            try:
                proc.wait(2.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        self._discard()

    def _discard(self) -> None:
        if self.channel is not None:
            self.channel.close()
            self.channel = None
        if self.process is not None and self.process.poll() is not None:
            _LAUNCHED.discard(self.process)

    def __repr__(self):
        return f"ServiceHandle({self.kind!r}, {self.endpoint!r}, pid={self.process.pid if self.process else None})"


def launch(kind: str, *, endpoint: str | None = None, timeout: float = DEFAULT_START_TIMEOUT, wait: bool = True,
           python: str | None = None, env: dict | None = None, log=None, quiet: bool = True) -> ServiceHandle:
    """Start `python -m <kind>_service` at `endpoint` (default: a free loopback port) and, with wait=True, wait
    for its handshake. `log`: a file for the service's stdout and stderr (default: inherited)."""
    handle = ServiceHandle(kind, endpoint, python=python, env=env, log=log, quiet=quiet)
    if wait:
        handle.wait_ready(timeout)
    return handle


class ServiceGroup:
    """Launched services and their RemoteParticipants, all stopped on close() / leaving the with block."""

    def __init__(self, *, start_timeout: float = DEFAULT_START_TIMEOUT, timeout: float | None = DEFAULT_TIMEOUT,
                 long_timeout: float | None = None, stop_timeout: float = DEFAULT_STOP_TIMEOUT,
                 python: str | None = None, env: dict | None = None, log=None, quiet: bool = True):
        self.start_timeout = start_timeout
        self.timeout = timeout
        self.long_timeout = long_timeout
        self.stop_timeout = stop_timeout
        self.options = {"python": python, "env": env, "log": log, "quiet": quiet}
        self.handles: list[ServiceHandle] = []
        self.remotes: list[RemoteParticipant] = []

    def launch(self, kind: str, wait: bool = True) -> ServiceHandle:
        handle = ServiceHandle(kind, **self.options)
        self.handles.append(handle)
        if wait:
            handle.wait_ready(self.start_timeout)
        return handle

    def connect(self, handle: ServiceHandle, raw_case: dict, source: str) -> RemoteParticipant:
        if handle.info is None:
            handle.wait_ready(self.start_timeout)
        remote = RemoteParticipant(handle.endpoint, handle.kind, raw_case, source, timeout=self.timeout,
                                   long_timeout=self.long_timeout, process=handle.process)
        self.remotes.append(remote)
        return remote

    def participants(self, kinds, raw_case: dict, source: str) -> list[RemoteParticipant]:
        """Launch one service per kind (all starting at once), then connect to each, in the order of `kinds`."""
        handles = [self.launch(kind, wait=False) for kind in kinds]
        for handle in handles:
            handle.wait_ready(self.start_timeout)
        return [self.connect(handle, raw_case, source) for handle in handles]

    def close(self) -> None:
        """Shut every service down; terminate, then kill those that do not exit within stop_timeout."""
        for remote in self.remotes:
            remote.close()
        self.remotes = []
        for handle in self.handles:  # all asked first, so that they exit side by side
            if handle.alive():
                handle.shutdown(timeout=min(1.0, self.stop_timeout))
        deadline = time.monotonic() + self.stop_timeout
        for handle in self.handles:
            handle._reap(max(0.0, deadline - time.monotonic()))
        self.handles = []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


@contextmanager
def remote_participants(kinds, raw_case: dict, source: str, **options):
    """Yield RemoteParticipants for `kinds` (one launched service each); everything stopped on exit.
    `options`: those of ServiceGroup (start_timeout, timeout, long_timeout, stop_timeout, python, env, log,
    quiet)."""
    with ServiceGroup(**options) as group:
        yield group.participants(kinds, raw_case, source)


__all__ = ["serve", "main", "launch", "ServiceHandle", "ServiceGroup", "remote_participants", "ServiceStartError",
           "Service", "participant_class", "capabilities", "process_alive", "KINDS"]

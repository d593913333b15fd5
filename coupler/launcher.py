"""The coupler's side of participant services: launching them as child processes and connecting to them.

    from sphfsi.coupler.launcher import remote_participants
    with remote_participants(["solid", "fluid"], raw_case, source) as participants:
        infos = [p.initialise() for p in participants]
        ...   # RemoteParticipant objects in the order given, handshake done, not yet initialised; used exactly
              # as the in-process participants (p.kind, p.advance(t), ...)

`raw_case` is the second value of sphfsi.core.case.load_case (overrides applied), `source` the case file name.
Keyword options (all optional, those of ServiceGroup): start_timeout [s] for a service to come up (60), timeout
[s] per request (60), long_timeout [s] for initialise (None: no limit; a dead or silent service still ends the
wait), stop_timeout [s] (5), log (a file for the services' output; default: inherited), liveness (a dict of
RemoteParticipant's heartbeat_interval, coupler_timeout, advance_timeout), max_message_bytes (the services'
largest request).

On leaving the block, normally, on an exception or on Ctrl-C, every service is asked to shut down; one that does
not exit within `stop_timeout` seconds is terminated, then killed. The services cannot outlive the coupler process
either: they watch its pid and get SIGTERM from the kernel when it dies (PR_SET_PDEATHSIG), and a last atexit hook
kills any launched child still running. Services are started in their own session, so a Ctrl-C at the terminal
reaches only the coupler, which then stops them as above.

The same with more control:

    with ServiceGroup(start_timeout=60.0, timeout=60.0, long_timeout=None, stop_timeout=5.0) as group:
        handle = group.launch("solid")                   # ServiceHandle: .kind, .endpoint, .process, .info
        solid = group.connect(handle, raw_case, source)  # RemoteParticipant bound to that process
        participants = group.participants(["solid", "fluid"], raw_case, source)  # launch all, then connect

launch(kind, endpoint=None, timeout=60.0, ...) -> ServiceHandle starts one service without a group: the caller
stops it with handle.stop(). Each launch picks a free loopback port (tcp://127.0.0.1:PORT), starts `python -m
sphfsi.<kind>_service --endpoint ... --parent-pid <this pid> --quiet` with this interpreter (whose environment has
sphfsi installed) and waits until the service answers the handshake (ServiceStartError naming the endpoint and the
command if it exits first or does not answer within `timeout`). launch() with wait=False returns at once;
handle.wait_ready(timeout) waits.

Errors: ServiceStartError (a RemoteError, code "start_failed" or "timeout") when a service does not come up; the
participant calls raise what sphfsi.coupler.remote documents (ParticipantFailure, CaseError, RemoteError: a runner
should turn RemoteError into its own run failure). The kernel's parent-death signal follows the launching
*thread*, so it is requested only for services launched from the main thread; from other threads the pid watch
and the connection monitor remain.
"""
import atexit
import os
import socket
import subprocess
import sys
import threading
import time
from contextlib import contextmanager

import zmq

from sphfsi.core.protocol import security
from sphfsi.core.protocol.contract import KINDS
from sphfsi.core.protocol.service import EXIT_BIND_FAILED

from .remote import DEFAULT_TIMEOUT, INTRUSION, Channel, RemoteError, RemoteParticipant

DEFAULT_START_TIMEOUT = 60.0   # [s] for a service to answer its first handshake
DEFAULT_STOP_TIMEOUT = 5.0     # [s] for a service to exit after shutdown (then SIGTERM, then SIGKILL)


class ServiceStartError(RemoteError):
    """A launched service did not come up (exited, or did not answer the handshake in time)."""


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


class ServiceHandle:
    """A launched service process: kind, endpoint, process (subprocess.Popen), info (its handshake reply).
    The handle keeps a connection of its own open until stop(), so that the service never sees the coupler as
    gone between the launch handshake and the RemoteParticipant's connection."""

    _credentials_fd = None   # the read end of the credentials pipe while the service starts

    def __init__(self, kind: str, endpoint: str | None = None, *, python: str | None = None,
                 env: dict | None = None, log=None, quiet: bool = True, context: zmq.Context | None = None,
                 max_message_bytes: int | None = None, coupler_timeout: float | None = None):
        if kind not in KINDS:  # fails here, before anything starts
            raise ValueError(f"unknown participant kind {kind!r} (expected one of {', '.join(KINDS)})")
        self.kind = kind
        self.who = f"{kind} service"
        self.python = python or sys.executable
        self.env = env
        self.log = log
        self.quiet = quiet
        self.context = context
        self.max_message_bytes = max_message_bytes
        self.coupler_timeout = coupler_timeout
        self.server_keys = self.client_keys = self.secure = self.session = None
        self._credentials_fd = None
        self.picked = endpoint is None
        self.endpoint = endpoint
        self.process = None
        self.channel = None
        self.info = None
        self._start()

    @property
    def command(self) -> list[str]:
        cmd = [self.python, "-m", f"sphfsi.{self.kind}_service", "--endpoint", self.endpoint, "--parent-pid",
               str(os.getpid())]
        if threading.current_thread() is not threading.main_thread():
            cmd.append("--no-pdeathsig")
        if self.quiet:
            cmd.append("--quiet")
        if self.max_message_bytes is not None:
            cmd += ["--max-message-bytes", str(int(self.max_message_bytes))]
        if self.coupler_timeout is not None:
            cmd += ["--coupler-timeout", repr(float(self.coupler_timeout))]
        if self._credentials_fd is not None:   # a descriptor number: nothing secret on the command line
            cmd += ["--credentials-fd", str(self._credentials_fd)]
        return cmd

    def _start(self) -> None:
        if self.picked:
            self.endpoint = f"tcp://127.0.0.1:{free_loopback_port()}"
        # per-launch credentials: the service's reach it through an inherited pipe, the client's stay here; on
        # the loopback a password (nothing there to encrypt against, security.py), elsewhere CurveZMQ keys. The
        # session id binds the service to this coupler's sockets (all made with self.secure)
        if security.is_loopback(self.endpoint):
            self.server_keys = self.client_keys = security.ephemeral_password()
        else:
            self.server_keys, self.client_keys = security.ephemeral()
        self.session = security.new_session()
        self.secure = security.client_options(self.client_keys, self.session)
        out = self.log
        # the service runs from this interpreter's environment, where sphfsi is installed; its keys travel in
        # a pipe, never in its environment (/proc/PID/environ) or on its command line (ps)
        self._credentials_fd = security.hand_over(self.server_keys)
        try:
            self.process = subprocess.Popen(self.command, env=self.env, stdin=subprocess.DEVNULL, stdout=out,
                                            stderr=subprocess.STDOUT if out is not None else None,
                                            start_new_session=True, pass_fds=(self._credentials_fd,))
        finally:
            os.close(self._credentials_fd)
        _LAUNCHED.add(self.process)
        self.channel = Channel(self.endpoint, self.who, self.context, secure=self.secure)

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
        if info.get("pid") != self.process.pid:   # another process answers at the address this one was given
            self._reap(0.0)
            raise ServiceStartError(INTRUSION, f"{self.who} at {self.endpoint}: the handshake was answered by pid "
                                               f"{info.get('pid')}, not by the service started as pid "
                                               f"{self.process.pid}: another process holds the address",
                                    self.endpoint)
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
                 python: str | None = None, env: dict | None = None, log=None, quiet: bool = True,
                 liveness: dict | None = None, max_message_bytes: int | None = None):
        self.start_timeout = start_timeout
        self.timeout = timeout
        self.long_timeout = long_timeout
        self.stop_timeout = stop_timeout
        # heartbeat_interval, coupler_timeout, advance_timeout for the RemoteParticipants (their defaults if absent)
        self.liveness = dict(liveness or {})
        self.options = {"python": python, "env": env, "log": log, "quiet": quiet,
                        "max_message_bytes": max_message_bytes,
                        "coupler_timeout": self.liveness.get("coupler_timeout")}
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
                                   long_timeout=self.long_timeout, process=handle.process, secure=handle.secure,
                                   service_identity=handle.channel.service_identity, **self.liveness)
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
        # a service that stopped answering heartbeats cannot act on a shutdown request or on SIGTERM (a stopped
        # process keeps them pending): killed at once
        silent = {r.process for r in self.remotes if r.heartbeat is not None and r.heartbeat.problem()}
        for remote in self.remotes:
            remote.close()
        self.remotes = []
        for handle in self.handles:
            if handle.process in silent and handle.alive():
                handle.process.kill()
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


__all__ = ["launch", "ServiceHandle", "ServiceGroup", "remote_participants", "ServiceStartError",
           "free_loopback_port"]

"""Client side of the participant services: RemoteParticipant, a participant whose calls travel over ZeroMQ.

    from sphfsi.coupler.remote import RemoteParticipant
    p = RemoteParticipant("tcp://127.0.0.1:5601", "solid", raw_case, "cases/plate.toml")
    info = p.initialise()          # the service builds Case.model_validate(raw_case) and its participant
    p.advance(0.01); p.probe_values(); ...
    p.shutdown()                   # asks the service to exit (or p.close(): only drops the connection)

RemoteParticipant offers the operations of the participant contract (sphfsi.core.protocol.contract), one method
each, forwarded as requests (sphfsi.core.protocol.wire, docs/protocol.md). With
a service that takes batches (all of this project's) it saves round trips without changing what the participant
is asked, or in which order: the calls that answer nothing (set_interface_loads, set_interface_kinematics, save,
restore) are held back and sent in one `batch` with the next request, and an `advance` brings back in the same
batch the interface answers the coupler asks next (interface kinematics or loads, the fluid's time step: those it
has asked for once, so a fluid without a structure is never asked for loads), which are then answered locally
until the next state-changing call. An explicit coupling window costs 2 round trips instead of 7; an implicit
iteration 2 instead of 10, since advance_through() sends the solid's two advances of an evaluation, each with the
interface kinematics after it, in one batch. What the run loop reads at each instant it reaches (the probe row,
the step log) comes with the advance that reaches it, once the loop has said so (expect_after_advance). An error
in a held-back call (a setter's bad argument) is reported by the request it went with.

The constructor does the handshake: it checks the protocol version and the service's kind and learns the
service's capabilities: `offers(op)` (and contract.offers(p, op), which asks any participant) says whether the
participant behind the service has an operation; calling one it lacks raises RemoteUnsupported.

Errors: a participant failure in the service is raised here as ParticipantFailure(message, time) (the contract's);
bad input as sphfsi.core.case.CaseError(message); everything else as RemoteError (code, message naming the
endpoint), in particular: the service does not answer within the timeout (code "timeout"), the connection is
lost while waiting (service died or unreachable: "connection_lost"), the launched process has exited
("service_exited"), a protocol version or kind mismatch ("version_mismatch", "wrong_kind"), a reply from another
process than the one the first reply came from ("intrusion": every reply carries its service's id as connection
metadata, security.SERVICE_PROPERTY; a process that takes a dead service's address is not served the run). An
operation the participant lacks or refuses is a RemoteUnsupported (a RemoteError and a NotImplementedError).

Timeouts: `timeout` [s] bounds every request except initialise and advance; initialise waits `long_timeout`
(None: no limit), advance `advance_timeout` (None: ADVANCE_TIMEOUT_FACTOR times the slowest advance so far, at
least ADVANCE_TIMEOUT_FLOOR). Any wait ends as soon as the connection drops, the service process exits (when
`process` is given) or the service stops answering heartbeats for two intervals (code "unresponsive"; a thread
of this client sends them every quarter of `heartbeat_interval`, coupler/heartbeat.py; None: no heartbeats).
After a timeout the socket is closed with linger 0 and recreated, so the next request starts clean.

Not thread-safe: one RemoteParticipant per thread.
"""
import math
import time

import numpy as np
import zmq
from zmq.utils.monitor import recv_monitor_message

from sphfsi.core.case import CaseError
from sphfsi.core.protocol import security, wire
from sphfsi.core.protocol.contract import OPERATIONS, Kinematics, ParticipantFailure, Points, State, points
from sphfsi.core.protocol.service import DEFAULT_COUPLER_TIMEOUT
from sphfsi.core.protocol.sockets import heartbeat_address, set_socket_options

from .call_costs import TransportStats
from .heartbeat import DEFAULT_INTERVAL, Heartbeat

DEFAULT_TIMEOUT = 60.0   # [s] ordinary requests (numba may compile on a service's first call of an operation)
# The advance timeout unless the case sets one: generous, from the advances measured so far (the first ones may
# compile numba kernels, hence the floor); a service that computes without end is declared stuck after it
ADVANCE_TIMEOUT_FLOOR = 300.0
ADVANCE_TIMEOUT_FACTOR = 20.0
INTRUSION = "intrusion"  # error code: a reply from another process than the service's
_SLICE = 0.1             # [s] the longest wait between checks of the connection and of the service process


class RemoteError(RuntimeError):
    """A request to a participant service failed for a reason other than a participant failure or bad input.
    `code`: a wire error code (bad_message, version_mismatch, unknown_operation, not_supported, not_initialised,
    internal) or a client-side one (timeout, connection_lost, service_exited, wrong_kind, bad_endpoint,
    start_failed); str(error) names the endpoint."""

    def __init__(self, code: str, message: str, endpoint: str | None = None):
        super().__init__(message)
        self.code = code
        self.endpoint = endpoint


class RemoteUnsupported(RemoteError, NotImplementedError):
    """The participant behind the service lacks the operation (unknown_operation) or refuses it
    (not_supported)."""


class Channel:
    """One REQ connection to a service endpoint: request() sends one request and waits for its reply.
    `who` names the service in messages ("solid service")."""

    def __init__(self, endpoint: str, who: str = "service", context: zmq.Context | None = None, secure=None,
                 service_identity: str | None = None):
        self.endpoint = endpoint
        self.secure = secure   # callable(socket) setting CurveZMQ client options before connecting, or None
        self.who = who
        self.context = context or zmq.Context.instance()
        self.sock = None
        self.monitor = None
        self.seq = 0
        self.stats = TransportStats()
        self.last_round_trip = 0.0
        # the id the service's first reply carried (security.SERVICE_PROPERTY), or the one known from its launch:
        # every reply must carry it
        self.service_identity = service_identity
        self._open()

    def _open(self) -> None:
        sock = self.context.socket(zmq.REQ)
        set_socket_options(sock)
        if self.secure is not None:
            self.secure(sock)
        monitor = sock.get_monitor_socket(zmq.EVENT_DISCONNECTED)
        try:
            sock.connect(self.endpoint)
        except zmq.ZMQError as e:
            sock.disable_monitor()
            monitor.close(linger=0)
            sock.close(linger=0)
            raise RemoteError("bad_endpoint", f"{self.who}: cannot connect to {self.endpoint!r}: {e}",
                              self.endpoint) from None
        self.sock, self.monitor = sock, monitor
        self._receive_timeout = None   # the socket's RCVTIMEO [ms] as last set

    def _receive(self, wait: float):
        """The reply if it comes within `wait` seconds, else None: a blocking receive with a timeout, which costs
        a system call where a poll before each receive built a poller (about 20 us a request)."""
        ms = max(0, int(math.ceil(wait * 1000)))
        if ms != self._receive_timeout:
            self.sock.setsockopt(zmq.RCVTIMEO, ms)
            self._receive_timeout = ms
        try:
            return self.sock.recv(copy=False)
        except zmq.Again:
            return None

    def close(self) -> None:
        if self.sock is not None:
            try:
                self.sock.disable_monitor()
            except zmq.ZMQError:
                pass
            self.monitor.close(linger=0)
            self.sock.close(linger=0)
            self.sock = self.monitor = None

    def reset(self) -> None:
        """Drop the socket (a REQ socket waiting for a reply that will not come cannot send again)."""
        self.close()
        self._open()

    def _disconnected(self) -> bool:
        lost = False
        # the monitor's readiness read as a socket option: no poller built before every request
        while self.monitor.getsockopt(zmq.EVENTS) & zmq.POLLIN:
            try:
                event = recv_monitor_message(self.monitor)
            except zmq.ZMQError:
                break
            lost = lost or event["event"] == zmq.EVENT_DISCONNECTED
        return lost

    def request(self, op: str, args=(), timeout: float | None = DEFAULT_TIMEOUT, process=None,
                protocol: int | None = None, record: bool = True, watch=None, label: str | None = None,
                timeout_hint: str = "") -> wire.Reply:
        """Send op(*args), return the decoded reply (ok or error). Raises RemoteError on timeout, lost
        connection, exited process (`process`: a subprocess.Popen of the service), a service that stopped
        answering heartbeats (`watch`: its Heartbeat) or an unreadable reply; messages name the request by
        `label` (default `op`; a batch names the participant operation it carries). The round trip is kept in
        `last_round_trip` and, if `record`, added to `stats` under `op`."""
        label = label or op
        if self.sock is None:
            self._open()
        self.seq += 1
        seq = self.seq
        try:
            data = wire.encode_request(seq, op, args, protocol=protocol)
        except wire.WireError as e:
            raise RemoteError(wire.BAD_MESSAGE, f"{self.who} at {self.endpoint}: {op}: {e}", self.endpoint) from None
        self._disconnected()  # events from before this request do not concern it
        deadline = None if timeout is None else time.monotonic() + timeout
        sent = time.perf_counter()
        try:
            self.sock.send(data)
            while True:
                wait = _SLICE if deadline is None else max(0.0, min(_SLICE, deadline - time.monotonic()))
                answer = self._receive(wait)
                if answer is not None:
                    break
                if process is not None and process.poll() is not None:
                    raise self._fail("service_exited", f"{self.who} at {self.endpoint} (pid {process.pid}) exited "
                                                       f"with status {process.returncode} during '{label}'")
                if self._disconnected():
                    raise self._fail("connection_lost", f"{self.who} at {self.endpoint}: connection lost while "
                                                        f"waiting for the reply to '{label}'")
                problem = watch.problem() if watch is not None else None
                if problem:
                    raise self._fail("unresponsive", f"{self.who} at {self.endpoint} {problem}; the coupler was "
                                                     f"waiting for the reply to '{label}'")
                if deadline is not None and time.monotonic() >= deadline:
                    raise self._fail("timeout", f"{self.who} at {self.endpoint} did not answer '{label}' within "
                                                f"{timeout:g} s{timeout_hint}")
        except BaseException as e:  # also Ctrl-C: a REQ socket left waiting could not be used again
            if not isinstance(e, RemoteError) and self.sock is not None:
                self.reset()
            raise
        self._check_identity(security.frame_property(answer, security.SERVICE_PROPERTY), op)
        try:
            reply = wire.decode_reply(answer.buffer)
        except wire.WireError as e:
            if e.code == wire.VERSION_MISMATCH:
                raise RemoteError(wire.VERSION_MISMATCH,
                                  f"{self.who} at {self.endpoint} speaks protocol version {e.version}, this "
                                  f"coupler speaks version {wire.PROTOCOL_VERSION}", self.endpoint) from None
            raise RemoteError(wire.BAD_MESSAGE, f"{self.who} at {self.endpoint}: unreadable reply to '{op}': {e}",
                              self.endpoint) from None
        if reply.seq is not None and reply.seq != seq:
            raise RemoteError(wire.BAD_MESSAGE, f"{self.who} at {self.endpoint}: reply to request {reply.seq} "
                                                f"received for request {seq} ('{op}')", self.endpoint)
        self.last_round_trip = time.perf_counter() - sent
        if record:
            self.stats.add(op, self.last_round_trip, reply.busy)
        return reply

    def _check_identity(self, identity: str | None, op: str) -> None:
        """Every reply comes from the service process the first one came from: a REQ socket reconnects by itself
        to whatever listens at the endpoint, so a process that took the address after the service died (or a
        forged service) would otherwise be served the run."""
        if self.service_identity is None:
            self.service_identity = identity
            return
        if identity != self.service_identity:
            raise RemoteError(INTRUSION, f"{self.who} at {self.endpoint}: the reply to '{op}' comes from another "
                                         f"process than the service this run started with (its id changed): an "
                                         f"intrusion or a replaced service; the run stops", self.endpoint)

    def _fail(self, code: str, message: str) -> RemoteError:
        self.reset()
        return RemoteError(code, message, self.endpoint)


def raise_error(error: dict, who: str, endpoint: str, op: str):
    """The exception matching an error reply, raised on the coupler side (a batch's error names its item)."""
    code, message = error["code"], error["message"]
    if isinstance(error.get("op"), str):
        op = error["op"]
    if code == wire.PARTICIPANT_FAILURE:
        raise ParticipantFailure(message, float(error.get("time", math.nan)))
    if code == wire.BAD_INPUT:
        raise CaseError(message)
    text = f"{who} at {endpoint}: {op}: {message} [{code}]"
    if code in (wire.UNKNOWN_OPERATION, wire.NOT_SUPPORTED):
        raise RemoteUnsupported(code, text, endpoint)
    if code == wire.VERSION_MISMATCH:
        text = f"{who} at {endpoint} rejected this coupler's protocol version {wire.PROTOCOL_VERSION}: {message}"
    raise RemoteError(code, text, endpoint)


# Answers an `advance` reply brings along (in the same batch), so that the coupler's questions after a step
# need no round trip of their own; valid until the next operation that changes the participant's state.
FETCHED_WITH_ADVANCE = ("interface_kinematics", "interface_loads", "time_step")
# Calls that answer nothing (the contract's), held back and sent ahead of the next request (their effect comes
# before anything it asks); an error in one is reported by that request.
DEFERRED = tuple(op.name for op in OPERATIONS.values() if op.answer == "nothing")
_CHANGES_STATE = tuple(op.name for op in OPERATIONS.values() if op.changes_state)
# instants per round trip of advance_sampled: an advance and a probe reading each, within the batch's limit
SAMPLED_PER_BATCH = wire.MAX_BATCH_ITEMS // 2


def _fresh(value):
    """A copy of an answer kept for reuse, so that a caller changing it in place changes nothing kept."""
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, list):
        return [_fresh(v) for v in value]
    return value


class RemoteParticipant:
    """A participant served at `endpoint` (see the module docstring). `raw_case` (the raw case dict, second value
    of sphfsi.core.case.load_case) and `source` (the case file name, for messages) are sent by initialise()."""

    def __init__(self, endpoint: str, kind: str, raw_case: dict, source: str, *,
                 timeout: float | None = DEFAULT_TIMEOUT, long_timeout: float | None = None, process=None,
                 context: zmq.Context | None = None, heartbeat_interval: float | None = DEFAULT_INTERVAL,
                 coupler_timeout: float = DEFAULT_COUPLER_TIMEOUT, advance_timeout: float | None = None,
                 secure=None, service_identity: str | None = None):
        self.endpoint = endpoint
        self.kind = kind
        self.raw_case = raw_case
        self.source = source
        self.timeout = timeout
        self.long_timeout = long_timeout
        self.advance_timeout = advance_timeout   # None: ADVANCE_TIMEOUT_FACTOR x the slowest so far, at least
        self.slowest_advance = 0.0               # ADVANCE_TIMEOUT_FLOOR
        self.process = process
        self.heartbeat = None
        self.who = f"{kind} service"
        self.batching = False
        self._pending: list[list] = []    # held-back setter calls [op, args]
        self._answers: dict[str, list] = {}   # op -> [answer, service seconds not yet accounted]
        self._fetched: list[str] = []         # answers the coupler has asked for (and got) after an advance
        self._expected = None                 # (time, ops): read once after the advance that reaches time
        self._channel = Channel(endpoint, self.who, context, secure=secure, service_identity=service_identity)
        try:
            info = self._call("handshake", timeout=timeout)
            if not isinstance(info, dict) or not isinstance(info.get("capabilities"), list):
                raise RemoteError(wire.BAD_MESSAGE, f"{self.who} at {endpoint}: malformed handshake reply {info!r}",
                                  endpoint)
            if info.get("kind") != kind:
                raise RemoteError("wrong_kind", f"{endpoint} serves a {info.get('kind')!r} participant, expected "
                                                f"{kind!r}", endpoint)
        except BaseException:
            self._channel.close()
            raise
        self.service_info = info
        self.service_pid = info.get("pid")
        self.capabilities = tuple(op for op in info["capabilities"] if op in OPERATIONS)
        # with a service that takes batches: calls that answer nothing wait for the next request, an advance
        # brings back the interface answers (module docstring)
        self.batching = "batch" in (info.get("service_operations") or ())
        if heartbeat_interval is not None and "heartbeat" in (info.get("service_operations") or ()):
            self.heartbeat = Heartbeat(self._heartbeat_endpoint(info), self.who, interval=heartbeat_interval,
                                       coupler_timeout=coupler_timeout, context=context, secure=secure,
                                       identity=self._channel.service_identity)

    def _heartbeat_endpoint(self, info: dict) -> str:
        """Where the service answers heartbeats while it computes: its heartbeat endpoint (the handshake's; for tcp
        its port on the host this client reached it at), or the request endpoint if it names none."""
        bound = info.get("heartbeat_endpoint")
        if bound is None:
            return self.endpoint
        try:
            return heartbeat_address(self.endpoint, str(bound))
        except ValueError as e:
            self._channel.close()
            raise RemoteError(wire.BAD_MESSAGE, f"{self.who} at {self.endpoint}: handshake: {e}",
                              self.endpoint) from None

    def offers(self, op: str) -> bool:
        return op in self.capabilities

    def transport_stats(self) -> dict:
        """What the requests to this service cost so far (TransportStats.summary); a client-side measure."""
        return self._channel.stats.summary()

    def _timeout(self, op: str, timeout) -> tuple[float | None, str]:
        """The wait for `op` and what to say when it runs out: "default" is the request timeout, "long" that of
        a long-running operation: for advance the advance timeout, else `long_timeout`."""
        if timeout == "default":
            return self.timeout, ""
        if timeout != "long":
            return timeout, ""
        if op != "advance":
            return self.long_timeout, ""
        if self.advance_timeout is not None:
            return self.advance_timeout, " (the advance timeout, [services] advance_timeout)"
        auto = max(ADVANCE_TIMEOUT_FLOOR, ADVANCE_TIMEOUT_FACTOR * self.slowest_advance)
        return auto, (f" (the advance timeout: {ADVANCE_TIMEOUT_FACTOR:g} x its slowest advance so far, "
                      f"{self.slowest_advance:.2f} s, at least {ADVANCE_TIMEOUT_FLOOR:g} s; set [services] "
                      f"advance_timeout to change it)")

    def _request(self, op: str, args, timeout, label: str | None = None, record: bool = True) -> wire.Reply:
        timeout, hint = self._timeout(op, timeout)
        reply = self._channel.request("batch" if label else op, args, timeout, self.process, record=record,
                                      watch=self.heartbeat, label=label or op, timeout_hint=hint)
        if op == "advance":
            self.slowest_advance = max(self.slowest_advance, self._channel.last_round_trip)
        return reply

    def _call(self, op: str, *args, timeout="default"):
        if op in self._answers:   # brought by the last advance's reply, still valid
            entry = self._answers[op]
            if self._expected is not None and op in self._expected[1]:   # an expected answer is read once
                del self._answers[op]
                rest = tuple(q for q in self._expected[1] if q != op)
                self._expected = (self._expected[0], rest) if rest else None
            value, busy = entry
            entry[1] = 0.0        # the service's time on it counts once
            self._channel.stats.add(op, busy, busy, requests=0)
            return _fresh(value)
        if op == "initialise":
            self._pending.clear()
        if op in _CHANGES_STATE:
            self._answers.clear()
        if self.batching and op in DEFERRED:
            self._pending.append([op, list(args)])
            return None
        if self.batching and (self._pending or op == "advance"):
            return self._batch(op, list(args), timeout)
        reply = self._request(op, args, timeout)
        if reply.ok:
            if self.batching and op in FETCHED_WITH_ADVANCE and op not in self._fetched:
                self._fetched.append(op)   # from now on it comes with every advance
            return reply.result
        raise_error(reply.error, self.who, self.endpoint, op)

    def _batch(self, op: str, args: list, timeout):
        """One round trip: the held-back setters, `op`, and after an advance the answers in FETCHED_WITH_ADVANCE.
        Each call is accounted under its own operation; the transport's share goes to `op`."""
        items = self._pending + [[op, args]]
        main = len(items) - 1
        fetched = self._fetched + self._expected_at(args[0]) if op == "advance" else []
        items += [[q, []] for q in fetched]
        self._pending = []
        results, error = self._send_batch(items, main, timeout, kept=len(fetched))
        if error is not None:
            raise_error(error, self.who, self.endpoint, op)
        for q, (value, b) in zip(fetched, results[main + 1:]):
            self._answers[q] = [value, float(b)]
        return results[main][0]

    def _send_batch(self, items: list, main: int, timeout, kept: int = 0) -> tuple[list, dict | None]:
        """Send `items` in one batch: ([[result, busy]] of the items that ran, the error reply's error or None).
        Each item is accounted under its own operation, except the last `kept` (answers kept for later calls,
        accounted when those come); the transport's share goes to item `main`'s."""
        op = items[main][0]
        reply = self._request(op, [items], timeout, label=op, record=False)
        stats = self._channel.stats
        results = reply.result if reply.ok else reply.error.get("done", [])
        index = reply.error.get("index") if not reply.ok else None
        count = len(items) if reply.ok else (min(index, len(items)) if isinstance(index, int) else -1)
        if not (isinstance(results, list) and len(results) == count
                and all(isinstance(r, list) and len(r) == 2 and isinstance(r[1], (int, float)) for r in results)):
            if not reply.ok:   # an error without (well-formed) results of the items before it: none counted
                stats.add(op, self._channel.last_round_trip, None)
                return [], reply.error
            raise RemoteError(wire.BAD_MESSAGE, f"{self.who} at {self.endpoint}: malformed reply to a batch of "
                                                f"{len(items)} requests", self.endpoint)
        busy = [float(r[1]) for r in results]
        for k, ((item_op, _), b) in enumerate(zip(items[:len(items) - kept], busy)):
            if k != main:
                stats.add(item_op, b, b, requests=0)
        own = busy[main] if main < len(busy) else None
        stats.add(op, self._channel.last_round_trip - sum(busy) + (own or 0.0), own)
        return results, None if reply.ok else reply.error

    def advance_sampled(self, times) -> tuple[list, Exception | None]:
        """Advance through `times`, the probe values read at each, in batches of SAMPLED_PER_BATCH instants (one
        round trip each instead of two per instant): ([(steps, values)] of the instants reached, the
        ParticipantFailure that stopped it or None). Anything but a participant failure is raised. The last batch
        also brings what the coupler said it will read at the last instant (expect_after_advance), but the probe
        values, which come with every instant."""
        done = []
        times = [float(t) for t in times]
        expected = [q for q in self._expected_at(times[-1]) if q != "probe_values"] if times else []
        while len(done) < len(times):
            self._answers.clear()
            first = len(self._pending)   # held-back setters go first, in the first batch
            room = max(1, min(SAMPLED_PER_BATCH, (wire.MAX_BATCH_ITEMS - first - len(expected)) // 2))
            chunk = times[len(done):len(done) + room]
            fetched = expected if len(done) + len(chunk) == len(times) else []
            items = self._pending + [item for t in chunk for item in (["advance", [t]], ["probe_values", []])]
            items += [[q, []] for q in fetched]
            self._pending = []
            results, error = self._send_batch(items, first, "long", kept=len(fetched))
            sampled = results[first:first + 2 * len(chunk)]
            answers = [r[0] for r in sampled]
            done += [(answers[k], answers[k + 1]) for k in range(0, len(answers) - 1, 2)]
            for q, (value, b) in zip(fetched, results[first + 2 * len(chunk):]):
                self._answers[q] = [value, float(b)]
            if error is not None:
                try:
                    raise_error(error, self.who, self.endpoint, "advance")
                except ParticipantFailure as failure:
                    return done, failure
        return done, None

    def advance_through(self, times) -> list:
        """Advance through `times`, the interface kinematics read at each, in one round trip (the implicit
        scheme's solid, to the window's middle and its end): [(steps, (positions, velocities))]. The last
        kinematics, and the other answers an advance brings, are then answered here until the next state change.
        A participant failure is raised as advance() raises it."""
        times = [float(t) for t in times]
        if not times:
            return []
        self._answers.clear()
        first = len(self._pending)   # held-back setters go first
        fetched = [q for q in self._fetched if q != "interface_kinematics"] + self._expected_at(times[-1])
        if first + 2 * len(times) + len(fetched) > wire.MAX_BATCH_ITEMS:
            raise ValueError(f"advance_through: {len(times)} instants do not fit one batch")
        items = self._pending + [item for t in times for item in (["advance", [t]], ["interface_kinematics", []])]
        items += [[q, []] for q in fetched]
        self._pending = []
        results, error = self._send_batch(items, first, "long", kept=len(fetched))
        if error is not None:
            raise_error(error, self.who, self.endpoint, "advance")
        answers = [r[0] for r in results[first:first + 2 * len(times)]]
        done = [(answers[k], tuple(answers[k + 1])) for k in range(0, len(answers), 2)]
        self._answers["interface_kinematics"] = [list(done[-1][1]), 0.0]   # its time is accounted already
        for q, (value, b) in zip(fetched, results[first + 2 * len(times):]):
            self._answers[q] = [value, float(b)]
        if "interface_kinematics" not in self._fetched:
            self._fetched.append("interface_kinematics")
        return done

    def expect_after_advance(self, t: float, ops) -> None:
        """The coupler will read `ops` (of those the participant offers and that change nothing: probe_values,
        step_records, and at frames and checkpoints output_fields and get_state) once the participant has reached
        time `t`: they come back in the reply of the advance that reaches it, instead of a round trip each (the
        run loop's probe row and step log at every instant, about a fifth of a coupled run's requests). What the
        participant is asked, and in which order, does not change: each answer is what the call made right after
        that advance gives, and is given once (step_records drains what it answers); a
        state change before the read discards it, and the next advance to `t` brings it again (an implicit
        window's iterations)."""
        ops = tuple(op for op in ops if op in self.capabilities and OPERATIONS[op].answer != "nothing"
                    and not OPERATIONS[op].changes_state)
        self._expected = (float(t), ops) if self.batching and ops else None

    def _expected_at(self, t) -> list:
        """The expected answers an advance to `t` brings back (expect_after_advance), [] before their time."""
        if self._expected is None or not float(t) >= self._expected[0] * (1.0 - 1e-12) - 1e-15:
            return []
        return [q for q in self._expected[1] if q not in self._fetched]

    # ------------------------------------------------------------------------------- participant operations
    # One method per operation of the contract (core/protocol/contract.py; tests/unit/test_remote_surface.py
    # checks that each is here with the contract's arguments). One the served participant lacks raises
    # RemoteUnsupported; contract.offers(p, op) tells beforehand.
    def _forward(self, op: str, *args):
        """`op` with `args` checked as the contract says, sent (or held back), its answer in the contract's form."""
        spec = OPERATIONS[op]
        if op not in self.capabilities:
            raise RemoteUnsupported(wire.UNKNOWN_OPERATION, f"the {self.kind} participant at {self.endpoint} has no "
                                                      f"operation '{op}'", self.endpoint)
        values = [float(a) if kind == "number" else a if kind == "state" else points(a, name)
                  for a, (name, kind) in zip(args, spec.args)]
        answer = self._call(op, *values, timeout="long" if spec.long_running else "default")
        if spec.answer == "kinematics":
            return tuple(answer)
        if spec.answer == "number":
            return float(answer)
        return answer

    def interface_size(self) -> int:
        return self._forward("interface_size")

    def advance(self, t: float) -> dict:
        return self._forward("advance", t)

    def save(self) -> None:
        return self._forward("save")

    def restore(self) -> None:
        return self._forward("restore")

    def get_state(self) -> State:
        return self._forward("get_state")

    def set_state(self, state: State) -> float:
        return self._forward("set_state", state)

    def probe_columns(self) -> list[str]:
        return self._forward("probe_columns")

    def probe_values(self) -> list[float]:
        return self._forward("probe_values")

    def output_fields(self) -> dict:
        return self._forward("output_fields")

    def diagnostics(self) -> dict:
        return self._forward("diagnostics")

    def interface_kinematics(self) -> Kinematics:
        return self._forward("interface_kinematics")

    def set_interface_loads(self, forces: Points) -> None:
        return self._forward("set_interface_loads", forces)

    def set_interface_kinematics(self, positions: Points, velocities: Points) -> None:
        return self._forward("set_interface_kinematics", positions, velocities)

    def interface_loads(self) -> Points:
        return self._forward("interface_loads")

    def time_step(self) -> float:
        return self._forward("time_step")

    def status(self) -> str:
        return self._forward("status")

    def step_records(self) -> list[dict]:
        return self._forward("step_records")

    def thread_use(self) -> dict | None:
        """What the service's kernels computed on so far (policy, seconds per thread count, changes: its
        handshake's `thread_use`), None from a service that does not say."""
        reply = self._request("handshake", (), "default", record=False)
        info = reply.result if reply.ok else None
        return info.get("thread_use") if isinstance(info, dict) else None

    def initialise(self) -> dict:
        """Send the case; the service builds its participant from it and initialises it."""
        return self._call("initialise", self.raw_case, self.source, timeout="long")

    # ------------------------------------------------------------------------------------------- connection
    def shutdown(self, timeout: float = 2.0) -> bool:
        """Ask the service to exit; True if it acknowledged. The connection is closed either way."""
        try:
            reply = self._channel.request("shutdown", (), timeout, self.process)
            return reply.ok
        except RemoteError:
            return False
        finally:
            self.close()

    def close(self) -> None:
        """Drop the connection (a service left without any coupler connection exits by itself)."""
        if self.heartbeat is not None:
            self.heartbeat.close()
            self.heartbeat = None
        self._channel.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def __repr__(self):
        return f"RemoteParticipant({self.endpoint!r}, {self.kind!r})"

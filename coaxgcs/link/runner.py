"""The one thread that owns the MAVLink connection and the clock.

:class:`LinkRunner` reads frames, feeds the sans-IO :class:`~coaxgcs.link.protocol.LinkProtocol`
and :class:`~coaxgcs.params.client.ParamClient`, sends what they ask for, and hands everything to
its taps (:class:`LinkTap`: the recorder is one, :class:`coaxgcs.recorder.tap.LinkRecording`,
attached by whoever records). When the vehicle goes silent it keeps trying: a UDP
socket simply hears the vehicle again; TCP and serial connections are reopened every
``reopen_interval_s`` until the peer (a restarted SITL, a re-plugged radio) answers.

Other threads talk to it through thread-safe calls: :meth:`LinkRunner.send`,
:meth:`LinkRunner.call_soon`, the blocking parameter helpers, :meth:`LinkRunner.subscribe` for
events (dropped with :meth:`LinkRunner.unsubscribe`), :meth:`LinkRunner.add_listener` for
every decoded message (called on the link thread: listeners must be quick and must not block;
dropped with :meth:`LinkRunner.remove_listener`), and :meth:`LinkRunner.add_pass_listener` for
the end of each pass that read messages (everything waiting was read, nothing sent yet).

While a pass listener is attached (a card flying), the taps' share of a pass's frames up to
its control action (:meth:`LinkRunner.add_pass_listener`) is held back until that action was
taken and its command written, then done in the order it would have been, with the same
times: recording an ATTITUDE (its raw frame and its topic record) no longer delays the command
it causes, and every frame is still recorded, in the same order on each topic.
"""

from __future__ import annotations

import contextlib
import dataclasses
import queue
import select
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from coaxgcs.errors import LinkError, ParameterError
from coaxgcs.link import signing
from coaxgcs.link.health import LinkHealth
from coaxgcs.link.protocol import LinkConfig, LinkProtocol
from coaxgcs.link.transport import Endpoint, UdpServer, open_connection, parse_connection
from coaxgcs.params.client import (
    DownloadDone,
    DownloadProgress,
    ParamClient,
    ParamConfig,
    ParamEvent,
    ParamValue,
    ReadDone,
    SetDone,
)
from coaxgcs.wire.codec import mavlink
from coaxgcs.wire.events import (
    LinkEvent,
    LinkLost,
    LinkRegained,
    VehicleFound,
)
from coaxgcs.wire.samples import Sample, decode
from controller.params import InvalidParameter

Listener = Callable[[Any, int], None]
AnyEvent = LinkEvent | ParamEvent

#: Most messages read in one pass of the link loop before acting on them (see ``_step``).
MAX_PASS_MESSAGES = 5000
#: ... and the longest a pass reads before acting on what it read (s).
MAX_PASS_S = 0.002

#: Messages the taps see at once even while their share of a pass is held back (module
#: docstring): the recording tap reads the parameter client's value a PARAM_VALUE replaces.
TAPPED_AT_ONCE = frozenset({"PARAM_VALUE"})

#: Parameters only the coaxgcs SITL has: their presence marks a simulated vehicle.
SITL_MARKER_PARAMS = ("SIM_NOISE_ANG", "DIST_MODE")


@dataclass(frozen=True)
class RunnerConfig:
    """How the runner paces itself (seconds)."""

    reopen_interval_s: float = 1.0
    health_interval_s: float = 0.5
    idle_wait_s: float = 0.005


class LinkTap:
    """Sees everything the link does, on the link thread, in order; must be quick, never block.

    A tap is attached with :meth:`LinkRunner.add_tap` before :meth:`LinkRunner.start` so it
    misses nothing; the recorder is one (:class:`coaxgcs.recorder.tap.LinkRecording`). The
    methods here do nothing: a tap overrides what it needs.
    """

    def on_frame(self, direction: str, msg: Any, ground_ns: int) -> None:
        """Every frame: ``"rx"`` read (from anyone), ``"bad"`` a frame that failed its CRC or
        signature (pymavlink's BAD_DATA), ``"tx"`` written; in the order they were read and
        written, ``ground_ns`` the read's (the write's) time.

        A frame is shown before the link handles it, except while a card flies (a pass
        listener is attached): then the frames of a pass up to its control action are shown
        right after that action (module docstring). A PARAM_VALUE is always shown before the
        parameter client handles it (the recorder reads the value it replaces)."""

    def on_message(self, msg: Any, sample: Sample | None, ground_ns: int) -> None:
        """A message from the vehicle with its typed sample (None: a message type without one),
        after the link and the parameter client handled it, and after its :meth:`on_frame`;
        while a card flies the message listeners (:meth:`LinkRunner.add_listener`) may have
        seen it first (see :meth:`on_frame`)."""

    def on_event(self, event: AnyEvent, ground_ns: int) -> None:
        """A link or parameter event, before the subscribers' queues get it."""

    def on_health(self, health: LinkHealth, ground_ns: int) -> None:
        """The periodic health snapshot (every ``RunnerConfig.health_interval_s``)."""


class LinkRunner:
    """Owns the connection, the clock and the link thread; see the module docstring."""

    def __init__(
        self,
        connect: str | Endpoint,
        *,
        link_config: LinkConfig | None = None,
        param_config: ParamConfig | None = None,
        runner_config: RunnerConfig | None = None,
        signing_key: bytes | None = None,
    ) -> None:
        self.endpoint = connect if isinstance(connect, Endpoint) else parse_connection(connect)
        self.protocol = LinkProtocol(link_config)
        self.param_config = param_config or ParamConfig()
        self.config = runner_config or RunnerConfig()
        self.signing_key = signing_key
        self.params: ParamClient | None = None
        self.vehicle: VehicleFound | None = None
        self.last_error: str | None = None
        self.failed = False  # the link thread stopped on an unexpected exception
        #: The vehicle's last frame was signed (with no key of ours, it will refuse our commands).
        self.vehicle_signs = False
        self.opened = 0
        self._conn: Any = None
        self._next_open = 0.0
        self._inbox: queue.SimpleQueue[Callable[[float], None]] = queue.SimpleQueue()
        self._listeners: list[Listener] = []
        self._taps: list[LinkTap] = []
        self._pass_listeners: list[Callable[[float], None]] = []
        #: Link thread only: when (monotonic) the message now handed to the listeners was
        #: read off the connection (a pass reads everything waiting before handling any).
        self.message_read_s = time.monotonic()
        #: Link thread only: the typed sample of the vehicle message now handed to the taps and
        #: listeners (None for a message with none), decoded once here for all of them.
        self.message_sample: Sample | None = None
        #: Each returns True once its operation is over (and is then dropped).
        self._param_handlers: list[Callable[[ParamEvent], bool]] = []
        self._subscribers: list[queue.SimpleQueue[tuple[int, AnyEvent]]] = []
        self._attach_lock = threading.Lock()  # writers of the two lists above (any thread)
        self._health = self.protocol.health(time.monotonic())
        self._vehicle_found = threading.Event()
        self._link_up = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mavlink-link", daemon=True)
        self._next_health = 0.0
        self._listener_failed = False
        #: Link thread only: the taps' calls held back until the pass's control action (module
        #: docstring): (taps then attached, on_frame's direction or None for on_message,
        #: message, sample, ground ns). None when not holding back.
        self._held: list[tuple[list[LinkTap], str | None, Any, Sample | None, int]] | None = None

    # ------------------------------------------------------------------ lifecycle

    def start(self) -> LinkRunner:
        """Start the link thread (returns self)."""
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop the link thread and close the connection."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def __enter__(self) -> LinkRunner:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ any thread

    def health(self) -> LinkHealth:
        """The latest health snapshot (refreshed by the link thread several times a second)."""
        return self._health

    @property
    def link_up(self) -> bool:
        """The vehicle's heartbeat is fresh."""
        return self._link_up.is_set()

    def wait_for_vehicle(self, timeout_s: float) -> VehicleFound:
        """Block until the vehicle's first heartbeat; :class:`LinkError` with the reason if not."""
        if not self._vehicle_found.wait(timeout_s):
            raise LinkError(self._silence_reason(timeout_s))
        assert self.vehicle is not None
        return self.vehicle

    def subscribe(self) -> queue.SimpleQueue[tuple[int, AnyEvent]]:
        """A queue that receives every later event as ``(ground Unix ns, event)``."""
        q: queue.SimpleQueue[tuple[int, AnyEvent]] = queue.SimpleQueue()
        # Set here, not via the inbox, so no event after this call is missed. Subscribers and
        # listeners are copied on write: the link thread iterates whichever list it picked up,
        # and removing from a list while it is iterated would skip *another* entry's turn.
        with self._attach_lock:
            self._subscribers = [*self._subscribers, q]
        return q

    def unsubscribe(self, q: queue.SimpleQueue[tuple[int, AnyEvent]]) -> None:
        """Stop delivering events to ``q`` (a queue from :meth:`subscribe`; unknown: no-op)."""
        with self._attach_lock:
            self._subscribers = [s for s in self._subscribers if s is not q]

    def add_listener(self, listener: Listener) -> None:
        """Call ``listener(msg, ground_unix_ns)`` on the link thread for each vehicle message.

        Whoever adds a listener removes it with :meth:`remove_listener` when done (a console
        session runs many cards on one link).
        """
        with self._attach_lock:
            self._listeners = [*self._listeners, listener]

    def remove_listener(self, listener: Listener) -> None:
        """Stop calling ``listener`` (one added with :meth:`add_listener`; unknown: no-op).

        Compared with ``==``, so a bound method passed again as ``obj.method`` matches. A message
        being dispatched on the link thread at this moment may still reach it once.
        """
        with self._attach_lock:
            kept = list(self._listeners)
            with contextlib.suppress(ValueError):
                kept.remove(listener)
            self._listeners = kept

    def add_tap(self, tap: LinkTap) -> None:
        """Show ``tap`` every frame, vehicle message, event and health snapshot (see
        :class:`LinkTap`); attach it before :meth:`start` to miss nothing."""
        with self._attach_lock:
            self._taps = [*self._taps, tap]

    @property
    def taps(self) -> tuple[LinkTap, ...]:
        """The taps attached now."""
        return tuple(self._taps)

    def remove_tap(self, tap: LinkTap) -> None:
        """Stop showing ``tap`` anything (unknown: no-op)."""
        with self._attach_lock:
            self._taps = [t for t in self._taps if t is not tap]

    def add_pass_listener(self, listener: Callable[[float], None]) -> None:
        """Call ``listener(now)`` on the link thread once in each pass that read messages,
        right after the pass's newest ATTITUDE (else its last message) was handed to the
        message listeners: everything waiting up to the newest sample was handed over (the
        messages read after it are handed over after this call), and the pass's queued sends
        go out after it. A listener that batches samples acts here on the newest.
        Removed with :meth:`remove_pass_listener`."""
        with self._attach_lock:
            self._pass_listeners = [*self._pass_listeners, listener]

    def remove_pass_listener(self, listener: Callable[[float], None]) -> None:
        """Stop calling ``listener`` after each pass (unknown: no-op)."""
        with self._attach_lock:
            kept = list(self._pass_listeners)
            with contextlib.suppress(ValueError):
                kept.remove(listener)
            self._pass_listeners = kept

    def _end_of_pass(self, now: float) -> None:
        for listener in self._pass_listeners:
            try:
                listener(now)
            except Exception:  # as for message listeners: say it once, keep the link
                if not self._listener_failed:
                    self._listener_failed = True
                    traceback.print_exc(file=sys.stderr)

    @property
    def listener_count(self) -> int:
        """How many listeners are attached (for leak checks and diagnostics)."""
        return len(self._listeners)

    @property
    def subscriber_count(self) -> int:
        """How many event queues are subscribed (for leak checks and diagnostics)."""
        return len(self._subscribers)

    def request_intervals(self, rates_hz: Mapping[str, float]) -> None:
        """Ask the vehicle for these message rates (MAV_CMD_SET_MESSAGE_INTERVAL) in place of the
        configured rates of the same messages, kept after a regain (any thread).

        :class:`InvalidParameter` here, in the caller's thread, for an unknown message or a
        rate out of range; the request goes out on the link thread's next pass.
        """
        rates = {name: float(hz) for name, hz in rates_hz.items()}
        LinkConfig(intervals_hz=rates)  # validates, naming the message
        self.call_soon(lambda _now: self.protocol.request_intervals(rates))

    @property
    def requested_intervals_hz(self) -> dict[str, float]:
        """The message rates the link asks for now."""
        return dict(self.protocol.config.intervals_hz)

    @property
    def rates_measured(self) -> bool:
        """The protocol's rates are counted, now, over a whole window that began after every
        interval request was answered. Not :meth:`health`'s: that snapshot carries its own
        flag (``LinkHealth.rates_measured``), and its rates go with that one only."""
        return self.protocol.rates_measured

    def call_soon(self, fn: Callable[[float], None]) -> None:
        """Run ``fn(now)`` on the link thread (``now``: the runner's monotonic clock)."""
        self._inbox.put(fn)

    def send(self, msg: Any) -> None:
        """Send a pymavlink message (packed, numbered and signed on the link thread)."""
        self.call_soon(lambda now: self.protocol.send(msg, now))

    def send_now(self, msg: Any, now: float, still_wanted: Callable[[], bool]) -> bool:
        """Link thread only: pack ``msg`` and write it at once, unless ``still_wanted()`` (asked
        after packing, the last moment before the write) says no; True when written.

        For a command that must not leave late: queued (:meth:`send`), it would wait for the
        end of the pass, and a process stopped in between would send it stale on waking.
        """
        conn = self._conn
        if conn is None:
            return False
        mav = conn.mav
        try:
            buf = msg.pack(mav)
            if not still_wanted():
                return False
            conn.write(buf)
        except OSError as exc:
            self._drop_connection(str(exc))
            return False
        # What pymavlink's MAVLink.send does after its write.
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(buf)
        self.protocol.count_sent(msg, now)
        self._tap_frame("tx", msg, time.time_ns())
        return True

    def command_long(self, command: int, *params: float) -> None:
        """Send COMMAND_LONG ``command`` with up to seven parameters to the vehicle."""
        if self.vehicle is None:
            raise LinkError("no vehicle yet: wait_for_vehicle() first")
        p = [*params, *([0.0] * (7 - len(params)))]
        self.send(
            mavlink.MAVLink_command_long_message(
                self.vehicle.system_id, self.vehicle.component_id, command, 0, *p
            )
        )

    # ------------------------------------------------------------------ parameters (blocking)

    def pull_params(
        self,
        timeout_s: float = 120.0,
        progress: Callable[[int, int], None] | None = None,
    ) -> DownloadDone:
        """Download every parameter. ``progress(received, total)`` is called on the link thread."""
        done: list[DownloadDone] = []
        finished = threading.Event()

        def handler(event: ParamEvent) -> bool:
            if isinstance(event, DownloadProgress) and progress is not None:
                progress(event.received, event.total)
            elif isinstance(event, DownloadDone):
                done.append(event)
                finished.set()
                return True
            return False

        self._param_operation(handler, lambda client, now: client.download(now))
        if not finished.wait(timeout_s):
            raise ParameterError(
                f"parameter download did not finish within {timeout_s:g} s{self.signing_hint()}"
            )
        return done[0]

    def signing_hint(self) -> str:
        """A hint for error messages when a signing vehicle ignores our unsigned commands."""
        if self.vehicle_signs and self.signing_key is None:
            return " (the vehicle signs its frames: it ignores unsigned commands; --signing-key?)"
        return ""

    def read_param(self, name: str, timeout_s: float = 30.0) -> ParamValue:
        """Read one parameter; :class:`ParameterError` naming it if the vehicle never answers."""
        _check_names([name])  # refused here, in the caller's thread
        result: list[ReadDone] = []
        finished = threading.Event()

        def handler(event: ParamEvent) -> bool:
            if isinstance(event, ReadDone) and event.name == name:
                result.append(event)
                finished.set()
                return True
            return False

        self._param_operation(handler, lambda client, now: client.read(name, now))
        if not finished.wait(timeout_s) or result[0].value is None:
            raise ParameterError(f"{name}: no answer from the vehicle{self.signing_hint()}")
        value = result[0].value
        assert value is not None
        return value

    def set_params(
        self, values: Mapping[str, float], timeout_s: float = 120.0
    ) -> dict[str, SetDone]:
        """Set every value with read-back; the outcome per name (failures included, not raised).

        Raises :class:`ParameterError` only when outcomes are missing after ``timeout_s``.
        """
        wanted = dict(values)
        for name in wanted:
            _check_names([name])  # refused here, in the caller's thread
        results: dict[str, SetDone] = {}
        finished = threading.Event()
        if not wanted:
            return results

        def handler(event: ParamEvent) -> bool:
            if isinstance(event, SetDone) and event.name in wanted and event.name not in results:
                results[event.name] = event
                if len(results) == len(wanted):
                    finished.set()
                    return True
            return False

        def start(client: ParamClient, now: float) -> None:
            for name, value in wanted.items():
                client.set(name, value, now)

        self._param_operation(handler, start)
        if not finished.wait(timeout_s):
            missing = sorted(set(wanted) - set(results))
            raise ParameterError(f"no outcome within {timeout_s:g} s for: {', '.join(missing)}")
        return results

    def _param_operation(
        self,
        handler: Callable[[ParamEvent], bool],
        start: Callable[[ParamClient, float], None],
    ) -> None:
        if self.vehicle is None:
            raise LinkError("no vehicle yet: wait_for_vehicle() first")

        def begin(now: float) -> None:
            assert self.params is not None
            self._param_handlers.append(handler)
            start(self.params, now)

        self.call_soon(begin)

    # ------------------------------------------------------------------ the link thread

    def _silence_reason(self, timeout_s: float) -> str:
        where = str(self.endpoint)
        h = self.protocol
        if h.bad_signature:
            return (f"{where}: no valid heartbeat within {timeout_s:g} s; {h.bad_signature} frames "
                    "had a bad signature (do the signing keys match?)")  # fmt: skip
        if self.last_error is not None:
            return f"{where}: no heartbeat within {timeout_s:g} s ({self.last_error})"
        return f"{where}: no heartbeat from a vehicle within {timeout_s:g} s"

    def _open(self, now: float) -> None:
        self._next_open = now + self.config.reopen_interval_s
        try:
            conn = open_connection(
                self.endpoint, self.protocol.config.source_system,
                self.protocol.config.source_component,
            )  # fmt: skip
        except OSError as exc:
            self.last_error = exc.strerror or str(exc)
            return
        if self.signing_key is not None:
            conn.setup_signing(
                self.signing_key,
                sign_outgoing=True,
                allow_unsigned_callback=signing.allow_unsigned,
            )
            signing.install_checked_signing(conn.mav)
        self._conn = conn
        self.opened += 1
        self.last_error = None

    def _drop_connection(self, reason: str) -> None:
        self.last_error = reason
        if self._conn is not None:
            with contextlib.suppress(Exception):
                self._conn.close()
        self._conn = None

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                self._step()
        except Exception as exc:  # a bug: keep its traceback, and say so to the waiting threads
            traceback.print_exc(file=sys.stderr)
            self._drop_connection(f"the link thread failed: {type(exc).__name__}: {exc}")
            self.failed = True
            self._link_up.clear()
        finally:
            if not self.failed:
                self._drop_connection("closed")

    def _step(self) -> None:
        now = time.monotonic()
        while True:
            try:
                fn = self._inbox.get_nowait()
            except queue.Empty:
                break
            try:
                fn(now)
            except Exception:  # a caller's bug must not stop the link: keep its traceback
                traceback.print_exc(file=sys.stderr)
        if self._conn is None:
            if now >= self._next_open:
                self._open(now)
            if self._conn is None:
                # Time passes without a connection too: the link times out, and what the
                # protocol wanted to send is dropped (the vehicle could not hear it anyway).
                self._dispatch(self.protocol.poll(now))
                if self.params is not None:
                    self._dispatch(self.params.poll(now))
                    self.params.take_outgoing()
                self.protocol.take_outgoing()
                self._health = self.protocol.health(now)
                self._stop.wait(0.05)
                return
        # Drain what is waiting (a backlog after a stall, too) before acting on any of it:
        # pass listeners then see the newest sample. Reading is only parsing; the handling
        # (protocol, taps, listeners) comes after, and the pass listeners run right after
        # the pass's newest ATTITUDE was handled: the messages that came with it in the same
        # burst (SERVO_OUTPUT_RAW, ATTITUDE_TARGET) are handled after the command went out,
        # not before (they held each command back by their handling: 0.44 ms median, 2.7 ms
        # p90 at 100 Hz, against 0.16 / 0.25 ms when every ATTITUDE was acted on at once).
        # The bounds keep a flood, or a steady stream read more slowly than it comes on a
        # loaded machine, from holding back the listeners, the inbox and the sends: samples'
        # ages are judged on the vehicle clock anyway, a pass only saves commands from
        # samples already superseded.
        # Each frame with its read time and, for udpin, its datagram's address (the vehicle is
        # locked onto the sender of *its* message, not of the last datagram read).
        frames: list[tuple[Any, float, Any]] = []
        failure: OSError | None = None
        try:
            pass_ends = time.monotonic() + MAX_PASS_S
            while len(frames) < MAX_PASS_MESSAGES and (not frames or time.monotonic() < pass_ends):
                msg = self._conn.recv_msg()
                if msg is None:
                    break
                frames.append((msg, time.monotonic(), getattr(self._conn, "sender", None)))
        except OSError as exc:
            failure = exc
        received = len(frames)
        act_after = max(
            (i for i, (msg, _, _) in enumerate(frames) if msg.get_type() == "ATTITUDE"),
            default=received - 1,
        )
        # With a card flying, the taps' share of the frames up to the control action waits
        # until the command was written (module docstring).
        self._held = [] if received and self._pass_listeners and self._taps else None
        try:
            for i, (msg, read_s, sender) in enumerate(frames):
                self.message_read_s = read_s
                self._on_message(msg, read_s, sender)
                if i == act_after:
                    self._end_of_pass(time.monotonic())
                    self._release_taps()
        finally:
            self._release_taps()
        if failure is not None:
            self._drop_connection(str(failure) or type(failure).__name__)
            return
        now = time.monotonic()
        self._dispatch(self.protocol.poll(now))
        if self.params is not None:
            self._dispatch(self.params.poll(now))
        self._flush_outgoing(now)
        if not self.protocol.link_up:
            self._link_up.clear()
            if (
                self.endpoint.reconnects_by_reopening
                and self.vehicle is not None
                and now >= self._next_open
            ):
                self._drop_connection("link lost: reopening")
                self._next_open = now  # reopen at once, then every reopen_interval_s
                return
        if now >= self._next_health:
            self._next_health = now + self.config.health_interval_s
            self._health = self.protocol.health(now)
            ground_ns = time.time_ns()
            for tap in self._taps:
                tap.on_health(self._health, ground_ns)
        if received == 0:
            self._wait_readable(self.config.idle_wait_s)

    def _wait_readable(self, timeout_s: float) -> None:
        fd = getattr(self._conn, "fd", None)
        if fd is None:
            port = getattr(self._conn, "port", None)
            fd = port.fileno() if port is not None and hasattr(port, "fileno") else None
        if fd is None:
            time.sleep(timeout_s)
            return
        try:
            select.select([fd], [], [], timeout_s)
        except (OSError, ValueError):
            time.sleep(timeout_s)

    def _on_message(self, msg: Any, now: float, sender: Any = None) -> None:
        """One frame read at ``now`` (monotonic); ``sender``: udpin, its datagram's address."""
        # Log time is when the frame was read (``now``, monotonic), not when this pass got to
        # it: a pass reads every waiting frame first, and the session's silence clock starts
        # at the read, so stamping later made a 0.3 s silence look shorter in the log.
        ground_ns = time.time_ns() - max(0, int((time.monotonic() - now) * 1e9))
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.protocol.bad_frame(str(getattr(msg, "reason", "")))
            self._tap_frame("bad", msg, ground_ns)
            return
        if self._held is not None and kind in TAPPED_AT_ONCE:
            self._release_taps()  # what came before it first, then this one at once
            try:
                self._handle_message(msg, now, sender, ground_ns)
            finally:
                self._held = []
            return
        self._handle_message(msg, now, sender, ground_ns)

    def _handle_message(self, msg: Any, now: float, sender: Any, ground_ns: int) -> None:
        self._tap_frame("rx", msg, ground_ns)
        self._dispatch(self.protocol.receive(msg, now))
        vehicle = self.protocol.vehicle
        if vehicle is None or (msg.get_srcSystem(), msg.get_srcComponent()) != vehicle:
            return
        if isinstance(self._conn, UdpServer):
            # udpin replies to the vehicle, not to whoever sent last
            self._conn.heard_vehicle(sender)
        buf = msg.get_msgbuf()
        # incompat_flags bit 0 marks a signed MAVLink 2 frame (get_signed() is only True when
        # we checked the signature, i.e. when we have a key)
        self.vehicle_signs = len(buf) > 2 and buf[0] == 0xFD and bool(buf[2] & 0x01)
        if self.params is not None:
            self._dispatch(self.params.receive(msg, now))
        sample = self.message_sample = decode(msg)
        if self._held is not None:
            self._held.append((self._taps, None, msg, sample, ground_ns))
        else:
            for tap in self._taps:
                tap.on_message(msg, sample, ground_ns)
        for listener in self._listeners:
            try:
                listener(msg, ground_ns)
            except Exception:  # a listener's bug must not stop the link; say it once
                if not self._listener_failed:
                    self._listener_failed = True
                    traceback.print_exc(file=sys.stderr)

    def _flush_outgoing(self, now: float) -> None:
        out = self.protocol.take_outgoing()
        if self.params is not None:
            for msg in self.params.take_outgoing():
                self.protocol.send(msg, now)
            out += self.protocol.take_outgoing()
        if self._conn is None:
            return
        for msg in out:
            try:
                self._conn.mav.send(msg)
            except OSError as exc:
                self._drop_connection(str(exc))
                return
            self._tap_frame("tx", msg, time.time_ns())

    def _tap_frame(self, direction: str, msg: Any, ground_ns: int) -> None:
        if self._held is not None:
            self._held.append((self._taps, direction, msg, None, ground_ns))
            return
        for tap in self._taps:
            tap.on_frame(direction, msg, ground_ns)

    def _release_taps(self) -> None:
        """Make the taps' calls held back in this pass, in their order; stop holding back."""
        held, self._held = self._held, None
        for taps, direction, msg, sample, ground_ns in held or ():
            for tap in taps:
                if direction is None:
                    tap.on_message(msg, sample, ground_ns)
                else:
                    tap.on_frame(direction, msg, ground_ns)

    def _dispatch(self, events: list[Any]) -> None:
        for event in events:
            self._handle_event(event)

    def _handle_event(self, event: AnyEvent) -> None:
        ground_ns = time.time_ns()
        if isinstance(event, VehicleFound):
            self.vehicle = event
            pc = self.param_config
            if event.autopilot == mavlink.MAV_AUTOPILOT_PX4 and not pc.bytewise:
                pc = dataclasses.replace(pc, bytewise=True)
            self.params = ParamClient((event.system_id, event.component_id), pc)
            self._vehicle_found.set()
        if isinstance(event, VehicleFound | LinkRegained):
            self._health = self.protocol.health(time.monotonic())
            self._link_up.set()
        elif isinstance(event, LinkLost):
            self._link_up.clear()
            self._health = self.protocol.health(time.monotonic())
        if isinstance(event, DownloadProgress | DownloadDone | ReadDone | SetDone):
            self._param_handlers = [h for h in self._param_handlers if not h(event)]
        for tap in self._taps:
            tap.on_event(event, ground_ns)
        for q in self._subscribers:
            q.put((ground_ns, event))


def _check_names(names: Iterable[str]) -> None:
    for name in names:
        try:
            ParamClient.check_name(name)
        except InvalidParameter as exc:
            raise ParameterError(exc.problem) from None


def is_sitl(values: Mapping[str, Any]) -> bool:
    """Whether a parameter set is the coaxgcs SITL's (it has the simulation's own parameters)."""
    return all(name in values for name in SITL_MARKER_PARAMS)

"""The onboard decision loop: telemetry in, supervised task commands out, health and events always visible.

Components, wired here and testable alone: the signed link
(:class:`interfaces.mavlink.signing.MavLink2Endpoint`), the snapshot assembler
(:class:`interfaces.mavlink.codec.TelemetryAssembler`), the policy (anything with
``spec`` and ``decide(obs, mask) -> (action, logits)``: :class:`DecisionPolicy`, e.g.
``flight.policy.FlightPolicy`` or :class:`flight.rules.GreedyPolicy`), the supervisor and
safe-mode machine (:mod:`flight.supervisor`), events (:mod:`flight.events`), housekeeping
(:mod:`flight.health`) and the state file (:mod:`flight.state`).

How a simulator (the SITL harness) talks to a flight process
============================================================

Processes, addresses, ids, keys
    - One ``eomarl-flight`` process per satellite ``i``. It binds ``--connect
      udpin:HOST:PORT`` (PORT 0 picks a free port) and prints one line on stderr once it
      listens: ``eomarl-flight: sat I listening on udpin:HOST:PORT`` (also in the STARTED
      event). It answers every snapshot at the snapshot's source address, so the simulator
      may send from any socket (one socket per satellite link is simplest).
    - The flight process of satellite ``i`` is MAVLink system ``i + 1``, component 191
      (MAV_COMP_ID_ONBOARD_COMPUTER), signing link id ``i`` (``[link]`` table of flight.toml).
      The simulator may use any ids except that pair (frames claiming the receiver's own
      ids are dropped as reflections); system 250, component 1 is a fine choice, with
      signing link id ``i`` on link ``i`` (what :class:`flight.peer.SimPeer`, the reference
      simulator end of a link used by the tests and the benchmark, does).
    - Link ``i`` has its own 32-byte key (``--key FILE``, mode 0600). Everything is MAVLink 2
      and signed with a wall-clock signing timestamp (``SigningClock``); unsigned, wrongly
      signed and replayed frames are dropped and counted (``rx_*`` of EOMARL_HEALTH). Sending
      the same bytes twice is a replay: always re-pack.

Simulator -> flight
    1. *Optional* signed HEARTBEAT (any rate): a new authenticated peer is answered at once
       with HEARTBEAT + EOMARL_HEALTH, so a HEARTBEAT / HEARTBEAT exchange is a readiness
       handshake; afterwards housekeeping reaches every peer heard within ``peer_timeout_s``
       (10 s): a listen-only client (ground station) sends a signed HEARTBEAT more often than that.
    2. One telemetry snapshot per decision: EOMARL_SAT_STATE, EOMARL_OPPORTUNITIES,
       EOMARL_STATION_WINDOW, EOMARL_ECLIPSE_WINDOW of one epoch, best in **one datagram**::

           sim.send_many(codec.telemetry_to_messages(tel, sat_id=i, epoch=e, decision_seq=n))

       ``decision_seq`` ``n`` names the decision requested. It must increase (uint32,
       serial-number arithmetic; gaps are fine) for the whole life of the flight process's
       state file, across episodes too: a value not newer than the last one answered is
       refused (counted ``duplicate`` / ``out_of_order``, event SEQ_REJECTED). Use a fresh
       state file for a fresh mission. ``epoch`` ``e`` must increase per satellite (the
       assembler drops parts of epochs not newer than the last completed one); one new
       epoch per (re)transmission is simplest. ``OPPORTUNITIES.count`` must equal the
       policy's K (4 for the default spec); fewer slots is an incomplete opportunity set.
       ``SAT_STATE.mode`` is informational: the runtime's own mode is what HEARTBEAT reports.
    3. EOMARL_COMMAND_ACK for every EOMARL_TASK_COMMAND received, carrying its
       ``decision_seq``: ACCEPTED, or REJECTED with an EOMARL_REJECT_REASON and the action
       executed instead. A TASK_COMMAND repeated for a decision already acknowledged must be
       acknowledged again with the same answer and not executed twice.

Flight -> simulator
    - EOMARL_TASK_COMMAND, once per decision, to the source address of the snapshot:
      ``target_system`` / ``target_component`` = the snapshot's source ids, ``sat_id`` ``i``,
      ``decision_seq`` ``n``, ``action`` in EOMARL_ACTION numbering (0-3 capture slot,
      4 downlink, 5 desaturate, 6 charge), ``target_id`` = the id of the opportunity in the
      captured slot (-1 for other actions). Every command already passed the supervisor.
    - HEARTBEAT + EOMARL_HEALTH every ``heartbeat_period_s`` (1 s) to every active peer, an
      extra HEARTBEAT at once on every mode change, EOMARL_EVENT as events happen (see
      :mod:`flight.health` for the HEARTBEAT fields: safe mode is ``custom_mode & 0xFF == 1``
      and ``system_status == MAV_STATE_CRITICAL``; the reason is ``custom_mode >> 8``).

Reliability and timing (``[decision]`` table)
    - Latency: the command is handed to the socket ~0.5 ms after the snapshot's datagram is
      read (target p99 < 2 ms on loopback; ``bench/flight_bench.py``); ``decision_budget_s``
      counts the slower ones.
    - Lost command: an unacknowledged TASK_COMMAND is re-sent every ``ack_timeout_s``
      (0.25 s), at most ``command_retries`` (2) times. The simulator may also ask again: a
      SAT_STATE whose ``decision_seq`` equals the last answered one re-sends that command
      while it is unacknowledged (never re-decides).
    - Lost / partial snapshot: the simulator re-sends it (same ``decision_seq``, re-packed)
      within ``assembly_timeout_s`` (0.5 s). A SAT_STATE whose snapshot is still incomplete
      after that is answered with charge and enters safe mode (INVALID_TELEMETRY).
    - Stale snapshot: older than ``telemetry_max_age_s`` (2 s) on arrival, judged by its
      SAT_STATE signing timestamp against our wall clock: answered with charge, safe mode
      (LINK_LOSS).
    - Silence: no valid snapshot for ``link_timeout_s`` (10 s, counted from start too):
      safe mode (LINK_LOSS), left on the next fresh valid snapshot. A simulator pacing
      decisions slower than that (``--realtime``) re-sends the current snapshot (same
      ``decision_seq``, new epoch) often enough, or raises the timeout.
    - Restart: with ``--state-file`` a restarted process resumes after the last decision it
      answered (and re-sends that command if asked as above); a lockstep simulator just
      re-sends the pending snapshot after its command timeout. The signing clock is persisted
      beside the state file (``STATE_FILE.signing``), so the restarted process's frames are
      never taken for replays by the simulator.
    - Network duplicates are byte-identical signed frames: they are dropped as replays
      (``rx_replay``), exactly like a recorded-and-replayed attack.
    - Parity with an in-process evaluation: the supervisor may override the policy
      (:mod:`flight.supervisor`; every override is an OVERRIDE event and counted). An
      evaluation that must match the SITL mission decision for decision either applies the
      same :class:`~flight.supervisor.Supervisor` with the same ``[supervisor]`` table, or
      the SITL flight processes run with those rules switched off in their flight.toml.

Telemetry content
    Each snapshot is validated (``SatelliteTelemetry.validate``: no NaN, positive
    capacities, no closed windows, ...). An invalid, malformed or conflicting snapshot is
    counted by reason and answered with charge (safe mode INVALID_TELEMETRY); telemetry for
    another satellite is ignored (WRONG_SATELLITE). Nothing received ever stops the loop.
"""

from __future__ import annotations

import math
import select
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from flight.config import FlightConfig
from flight.errors import ConfigError
from flight.events import EventId, EventLog
from flight.health import LatencyWindow, RuntimeCounters, Watchdog, heartbeat_message
from flight.link import Peers
from flight.state import LastCommand, RuntimeState, StateStore
from flight.supervisor import Rule, SafeMode, Supervisor, Transition, Verdict
from interfaces.actions import action_names
from interfaces.errors import EomarlError
from interfaces.mavlink import codec
from interfaces.mavlink.dialect import MAX_SLOTS, CommandResult, Mode, SafeModeReason
from interfaces.mavlink.errors import CodecError, LinkError, TelemetryRejected
from interfaces.mavlink.generated import eomarl as mavlink
from interfaces.mavlink.signing import (
    TIMESTAMP_UNITS_PER_S,
    Address,
    MavLink2Endpoint,
    Rejection,
    SigningClock,
    wall_timestamp,
)
from interfaces.observation import ObservationSpec, action_mask, encode
from interfaces.telemetry import SatelliteTelemetry

_U32 = 1 << 32
_MAX_REQUESTS = 16
_MAX_OUTSTANDING = 8
_RECV_BATCH = 64
_MAX_WAIT_S = 0.1


@runtime_checkable
class DecisionPolicy(Protocol):
    """What the runtime needs from a policy (``flight.policy.FlightPolicy`` satisfies it).

    ``decide`` gets the float32 observation (obs_dim,) and the bool action mask (K+3,) and
    returns the chosen action (spec numbering) and the logits it came from.
    """

    spec: ObservationSpec

    def decide(self, obs: np.ndarray, mask: np.ndarray) -> tuple[int, np.ndarray]: ...


def serial_newer(a: int, b: int) -> bool:
    """True when uint32 ``a`` comes after ``b`` (RFC 1982 serial-number arithmetic)."""
    d = (a - b) % _U32
    return 0 < d < (1 << 31)


@dataclass
class _Request:
    """A decision request seen in an EOMARL_SAT_STATE, until its snapshot completes or times out."""

    decision_seq: int
    epoch: int
    t_first: float
    addr: Address
    src_system: int
    src_component: int
    age_s: float
    """Age on arrival: our wall clock minus its signing timestamp [s] (<= 0: fresh or clock ahead)."""


@dataclass
class _Outstanding:
    """A TASK_COMMAND waiting for its COMMAND_ACK."""

    decision_seq: int
    message: mavlink.MAVLink_message
    addr: Address
    deadline: float
    retries_left: int
    t_sent: float


class FlightRuntime:
    """One satellite's runtime on one UDP socket (see the module docstring for the protocol).

    Args:
        policy: the policy (:class:`DecisionPolicy`).
        sat_id: satellite index (0..255).
        key: the 32-byte signing key of this satellite's link.
        sock: a bound UDP socket; the runtime owns it from now on (closed by :meth:`close`).
        config: the parameter table.
        fixed_peer: an address that always gets housekeeping (``udpout``), or None.
        state_file: resume file (None: ``config.files.state_file`` or no persistence).
        event_log: JSON-lines event log (None: ``config.files.event_log`` or none).
        signing_state_file: persisted signing clock (None: derived from the state file).
        clock: monotonic clock [s] for budgets and timers.
        wall: Unix wall clock [s] (telemetry age, event time stamps).
        environ: environment for the systemd watchdog (None: ``os.environ``).
        on_decision: called after every command is sent with ``(decision_seq, telemetry, verdict)``;
            telemetry is None for a safe answer to a snapshot that could not be used (a decision
            log for tests, replay tools and in-process harnesses).

    Raises:
        ConfigError: ids that do not fit MAVLink.
        StateError: the state file belongs to another satellite.
        SigningError: bad key or signing state.
    """

    def __init__(
        self,
        policy: DecisionPolicy,
        *,
        sat_id: int,
        key: bytes,
        sock: socket.socket,
        config: FlightConfig | None = None,
        fixed_peer: Address | None = None,
        state_file: Path | str | None = None,
        event_log: Path | str | None = None,
        signing_state_file: Path | str | None = None,
        clock: Callable[[], float] = time.perf_counter,
        wall: Callable[[], float] = time.time,
        environ: dict[str, str] | None = None,
        on_decision: Callable[[int, SatelliteTelemetry | None, Verdict], None] | None = None,
    ) -> None:
        self.config = cfg = config or FlightConfig()
        if isinstance(sat_id, bool) or not isinstance(sat_id, int) or not 0 <= sat_id <= 255:
            raise ConfigError(f"sat_id must be an integer in [0, 255], got {sat_id!r}")
        self.sat_id = sat_id
        self.system_id = cfg.link.system_id or sat_id + 1
        if not 1 <= self.system_id <= 255:
            raise ConfigError(f"satellite {sat_id} needs an explicit [link] system_id (sat_id + 1 > 255)")
        self.component_id = cfg.link.component_id
        self.link_id = cfg.link.link_id if cfg.link.link_id >= 0 else sat_id
        self.policy = policy
        self.spec: ObservationSpec = policy.spec
        if not 1 <= self.spec.k <= MAX_SLOTS:
            raise ConfigError(f"the policy's spec {self.spec.name!r} has K = {self.spec.k} opportunity slots; "
                              f"EOMARL_OPPORTUNITIES carries at most {MAX_SLOTS}")  # fmt: skip
        self._clock, self._wall = clock, wall
        self._t_start = clock()
        self._closed = False

        state_path = state_file if state_file is not None else (cfg.files.state_file or None)
        log_path = event_log if event_log is not None else (cfg.files.event_log or None)
        if signing_state_file is None and state_path is not None:
            signing_state_file = Path(state_path).with_name(Path(state_path).name + ".signing")
        self.state_path = None if state_path is None else Path(state_path)

        self.events = EventLog(sat_id, cfg.events, path=log_path, to_bus=self._event_to_bus, monotonic=clock, wall=wall)
        self.sock = sock
        self.sock.setblocking(False)
        self.endpoint = MavLink2Endpoint(
            key,
            src_system=self.system_id,
            src_component=self.component_id,
            link_id=self.link_id,
            sock=sock,
            clock=SigningClock(signing_state_file),
            on_reject=self._on_frame_rejected,
        )
        self.address: Address = sock.getsockname()
        self.peers = Peers(timeout_s=cfg.link.peer_timeout_s, max_peers=cfg.link.max_peers, fixed=fixed_peer)
        self.assembler = codec.TelemetryAssembler(sat_ids=[sat_id], max_pending=4)
        self.supervisor = Supervisor(self.spec, cfg.supervisor)
        self.counters = RuntimeCounters()
        self.policy_latency = LatencyWindow(cfg.housekeeping.latency_window)
        self.decision_latency = LatencyWindow(cfg.housekeeping.latency_window)
        self.ack_latency = LatencyWindow(cfg.housekeeping.latency_window)
        self.watchdog = Watchdog(environ)
        self._names = action_names(self.spec.k)
        self.on_decision = on_decision

        self.store = StateStore(self.state_path, sat_id, fsync=cfg.files.fsync)
        try:
            loaded = self.store.load()
        except Exception:
            self.events.close()
            raise
        st = loaded.state
        self._last_seq: int | None = st.last_decision_seq
        self._last_command: LastCommand | None = st.last_command
        self._decisions_total = st.decisions_total
        self._boots = st.boots + 1
        restore = st.safe_mode_reason if st.mode == Mode.SAFE else None
        self.safe = SafeMode(cfg.safe_mode, restore=restore)
        if loaded.moved_aside is not None:
            self.events.emit(
                EventId.STATE_RESET, f"state file unreadable, moved to {loaded.moved_aside.name}",
                force=True, problem=loaded.problem, moved_to=str(loaded.moved_aside),
            )  # fmt: skip
        elif loaded.restored:
            self.events.emit(
                EventId.STATE_RESTORED,
                f"resumed after decision {st.last_decision_seq}, mode {st.mode.name}",
                arg=-1 if st.last_decision_seq is None else st.last_decision_seq,
                force=True,
                state=st.to_json(),
            )

        self._requests: dict[int, _Request] = {}
        self._outstanding: dict[int, _Outstanding] = {}
        self._last_snapshot_t: float | None = None
        self._link_lost = False
        self._last_resend_t = -math.inf
        self._next_housekeeping = self._t_start
        self._stop = False
        self._operator_requests: list[bool] = []
        self._announce: list[Address | None] = []
        """Where to send a HEARTBEAT after the current input (None: every active peer)."""
        self._state_dirty = False
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._save_state()

    # ------------------------------------------------------------------ properties

    @property
    def mode(self) -> Mode:
        """NOMINAL or SAFE."""
        return Mode.SAFE if self.safe.active else Mode.NOMINAL

    @property
    def safe_mode_reason(self) -> SafeModeReason:
        """The active safe-mode reason (NONE when nominal)."""
        return self.safe.reason

    @property
    def last_decision_seq(self) -> int | None:
        """The last decision answered (None: none yet)."""
        return self._last_seq

    @property
    def uptime_s(self) -> float:
        return self._clock() - self._t_start

    def stats(self) -> dict[str, Any]:
        """Counters, latencies and mode as plain data (the STOPPED event records the same)."""
        asm = self.assembler.stats
        return {
            "sat_id": self.sat_id,
            "mode": self.mode.name,
            "safe_mode_reason": self.safe.reason.name,
            "safe_mode_reasons": [r.name for r in self.safe.reasons],
            "safe_mode_entries": self.safe.entries,
            "last_decision_seq": self._last_seq,
            "uptime_s": self.uptime_s,
            "counters": self.counters.to_dict(),
            "assembler": {k: getattr(asm, k) for k in asm.__dataclass_fields__},
            "link": {k: getattr(self.endpoint.counters, k) for k in self.endpoint.counters.__dataclass_fields__},
            "policy_latency": self.policy_latency.summary(),
            "decision_latency": self.decision_latency.summary(),
            "ack_latency": self.ack_latency.summary(),
            "events": self.events.counts,
            "state_writes": self.store.writes,
            "state_write_errors": self.store.write_errors,
        }

    # ------------------------------------------------------------------ loop

    def run(self, *, duration_s: float | None = None) -> None:
        """Serve until :meth:`stop` (or ``duration_s``), then shut down cleanly (final HEARTBEAT, state)."""
        end = None if duration_s is None else self._clock() + duration_s
        self.watchdog.notify("READY=1")
        self.events.emit(
            EventId.STARTED,
            f"sat {self.sat_id} up on {self.address[0]}:{self.address[1]}",
            arg=self.sat_id, force=True, address=list(self.address), boots=self._boots,
            system_id=self.system_id, component_id=self.component_id, link_id=self.link_id,
            spec=self.spec.name, spec_hash=self.spec.hash, policy=_describe(self.policy),
            config=self.config.to_dict(),
        )  # fmt: skip
        try:
            while not self._stop:
                now = self._clock()
                if end is not None and now >= end:
                    break
                wait = max(0.0, min(self._next_deadline(now) - now, _MAX_WAIT_S))
                if end is not None:
                    wait = min(wait, max(0.0, end - now))
                try:
                    ready, _, _ = select.select([self.sock, self._wake_r], [], [], wait)
                except InterruptedError:  # pragma: no cover - PEP 475 retries select
                    ready = []
                if self._wake_r in ready:
                    self._drain_wake()
                while self._operator_requests:
                    self._guarded(self.command_safe_mode, self._operator_requests.pop(0))
                if self.sock in ready:
                    self._receive()
                self._guarded(self.tick)
        finally:
            self.shutdown()

    def stop(self) -> None:
        """Ask :meth:`run` to return (safe to call from a signal handler or another thread)."""
        self._stop = True
        try:
            self._wake_w.send(b"x")
        except OSError:
            pass

    def request_safe_mode(self, enter: bool) -> None:
        """Queue an operator safe-mode command for the loop (safe from a signal handler or another thread)."""
        self._operator_requests.append(bool(enter))
        try:
            self._wake_w.send(b"o")
        except OSError:
            pass

    def _drain_wake(self) -> None:
        try:
            while self._wake_r.recv(64):
                pass
        except OSError:
            pass

    def _receive(self) -> None:
        for _ in range(_RECV_BATCH):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionRefusedError:
                continue  # ICMP port unreachable after an earlier send: the peer is not up
            except OSError as exc:
                self.counters.internal_errors += 1
                self.events.emit(EventId.SEND_FAILED, f"receive failed: {exc}")
                return
            self.handle_datagram(data, addr, self._clock())

    def _guarded(self, fn: Callable[..., None], *args: Any) -> None:
        try:
            fn(*args)
        except Exception as exc:  # noqa: BLE001 - bad input must never stop the loop
            self.counters.internal_errors += 1
            self.events.emit(EventId.INTERNAL_ERROR, f"internal error: {type(exc).__name__}: {exc}"[:200])

    def _next_deadline(self, now: float) -> float:
        deadline = self._next_housekeeping
        for out in self._outstanding.values():
            deadline = min(deadline, out.deadline)
        if self._requests:
            first = min(r.t_first for r in self._requests.values())
            deadline = min(deadline, first + self.config.decision.assembly_timeout_s)
        return deadline

    # ------------------------------------------------------------------ input

    def handle_datagram(self, data: bytes, addr: Address, t_rx: float | None = None) -> None:
        """Process one received datagram (never raises)."""
        t_rx = self._clock() if t_rx is None else t_rx
        self.events.hold()  # event I/O and mode announcements wait until the command is out
        try:
            msgs = self.endpoint.decode(data)
            if msgs:
                if self.peers.heard(addr, t_rx):
                    self.events.emit(EventId.PEER_NEW, f"new peer {addr[0]}:{addr[1]}", address=list(addr))
                    self._announce.append(addr)
                for msg in msgs:
                    self._dispatch(msg, addr, t_rx)
        except Exception as exc:  # noqa: BLE001 - bad input must never stop the loop
            self.counters.internal_errors += 1
            self.events.emit(EventId.INTERNAL_ERROR, f"internal error: {type(exc).__name__}: {exc}"[:200])
        finally:
            self._after_input()

    def _after_input(self) -> None:
        """Deferred work of an input: held events, mode announcements, the state file."""
        try:
            if self._announce:
                targets = self.peers.active(self._clock()) if None in self._announce else []
                targets += [a for a in self._announce if a is not None and a not in targets]
                self._announce.clear()
                self._send_housekeeping(targets)
            self.events.release()
            if self._state_dirty:
                self._state_dirty = False
                self._save_state()
        except Exception as exc:  # noqa: BLE001
            self.counters.internal_errors += 1
            self.events.release()
            self.events.emit(EventId.INTERNAL_ERROR, f"internal error: {type(exc).__name__}: {exc}"[:200])

    def _dispatch(self, msg: mavlink.MAVLink_message, addr: Address, t_rx: float) -> None:
        name = msg.get_type()
        if name in codec.TELEMETRY_PARTS:
            self._on_part(msg, addr, t_rx)
        elif name == "EOMARL_COMMAND_ACK":
            self._on_ack(msg, t_rx)
        elif name == "HEARTBEAT":
            pass  # the peer is alive; already recorded
        else:
            self.counters.messages_ignored[name] += 1
            self.events.emit(EventId.MESSAGE_IGNORED, f"ignored {name}", arg=msg.get_msgId())

    def _on_frame_rejected(self, rej: Rejection) -> None:
        self.events.emit(
            EventId.FRAME_REJECTED,
            f"{rej.reason.value}: {rej.detail}"[:120],
            arg=-1 if rej.msg_id is None else rej.msg_id,
            reason=rej.reason.value, size=rej.size, src_system=rej.src_system,
        )  # fmt: skip

    def _on_part(self, msg: mavlink.MAVLink_message, addr: Address, t_rx: float) -> None:
        if msg.get_type() == codec.SAT_STATE and int(msg.sat_id) == self.sat_id:
            self._track_request(msg, addr, t_rx)
            self._check_epoch_restart(msg)
        try:
            frame = self.assembler.add(msg)
        except TelemetryRejected as exc:
            self._on_rejected(exc, t_rx)
            return
        if frame is not None:
            self._on_snapshot(frame, addr, t_rx)

    def _track_request(self, msg: mavlink.MAVLink_message, addr: Address, t_rx: float) -> None:
        seq, epoch = int(msg.decision_seq), int(msg.opportunities_epoch)
        buf = msg.get_msgbuf()
        signed_ts = int.from_bytes(bytes(buf[-12:-6]), "little") if len(buf) >= 12 else 0
        age = (wall_timestamp(self._wall()) - signed_ts) / TIMESTAMP_UNITS_PER_S
        self._requests.pop(epoch, None)
        self._requests[epoch] = _Request(seq, epoch, t_rx, addr, msg.get_srcSystem(), msg.get_srcComponent(), age)
        while len(self._requests) > _MAX_REQUESTS:
            del self._requests[next(iter(self._requests))]
        if self._last_seq is not None and seq == self._last_seq:
            self._resend_last(addr, msg.get_srcSystem(), msg.get_srcComponent(), t_rx, asked=True)

    def _check_epoch_restart(self, msg: mavlink.MAVLink_message) -> None:
        """A new decision under an old epoch: the sender restarted its epoch counter; start over.

        ``decision_seq`` is the authority on freshness; epochs only group the parts of one
        snapshot. Without this a restarted simulator would be ignored until its epochs caught up.
        """
        epoch, last = int(msg.opportunities_epoch), self.assembler.last_epoch(self.sat_id)
        if last is None or serial_newer(epoch, last) or self._seq_verdict(int(msg.decision_seq)) is not None:
            return
        self.assembler.reset(self.sat_id)
        self.counters.epoch_resets += 1
        self.events.emit(
            EventId.EPOCH_RESET, f"epoch {epoch} after {last} with new decision {msg.decision_seq}: sender restarted",
            arg=epoch, epoch=epoch, last_epoch=last, decision_seq=int(msg.decision_seq),
        )  # fmt: skip

    def _seq_verdict(self, seq: int) -> str | None:
        """None when ``seq`` may be answered, else the refusal reason."""
        if self._last_seq is None or serial_newer(seq, self._last_seq):
            return None
        return "duplicate" if seq == self._last_seq else "out_of_order"

    def _refuse_seq(self, seq: int, why: str) -> None:
        self.counters.seq_rejected[why] += 1
        last = self._last_command
        if why == "duplicate" and last is not None and last.decision_seq == seq and last.acked:
            return  # a status repeat of a decision already answered and acknowledged: counted, no event
        self.events.emit(
            EventId.SEQ_REJECTED, f"decision_seq {seq} {why} (last answered {self._last_seq})",
            arg=seq, decision_seq=seq, reason=why, last_decision_seq=self._last_seq,
        )  # fmt: skip

    def _on_rejected(self, exc: TelemetryRejected, t_rx: float) -> None:
        self.counters.telemetry_rejected[exc.reason] += 1
        if exc.reason == "wrong_satellite":
            self.events.emit(
                EventId.WRONG_SATELLITE, f"telemetry for satellite {exc.sat_id}",
                arg=-1 if exc.sat_id is None else exc.sat_id,
            )  # fmt: skip
            return
        req = self._requests.pop(exc.epoch, None) if exc.epoch is not None else None
        seq = -1 if req is None else req.decision_seq
        self.events.emit(
            EventId.TELEMETRY_REJECTED, f"{exc.reason}: {exc}"[:200], arg=seq,
            decision_seq=None if req is None else seq, epoch=exc.epoch, reason=exc.reason,
        )  # fmt: skip
        if req is None:
            self._transitions([self.safe.bad_snapshot(SafeModeReason.INVALID_TELEMETRY)])
            return
        self._safe_answer(req, Rule.INVALID_TELEMETRY, SafeModeReason.INVALID_TELEMETRY, t_rx)

    def _safe_answer(self, req: _Request, rule: Rule, reason: SafeModeReason, t_rx: float) -> None:
        """Answer a request that cannot be decided on with charge; count the bad snapshot."""
        why = self._seq_verdict(req.decision_seq)
        if why is not None:
            self._refuse_seq(req.decision_seq, why)
            return
        self._transitions([self.safe.bad_snapshot(reason)])
        self._command(
            req.decision_seq, self.supervisor.safe_answer(rule), -1, req.addr,
            req.src_system, req.src_component, t_rx, None,
        )  # fmt: skip

    def _on_snapshot(self, frame: codec.TelemetryFrame, addr: Address, t_rx: float) -> None:
        req = self._requests.pop(frame.epoch, None)
        tel = frame.telemetry
        self.events.mission_time_s = float(tel.mission_time_s)
        seq = frame.decision_seq
        if req is None:  # its SAT_STATE was evicted from the request table: answer where it came from
            req = _Request(seq, frame.epoch, t_rx, addr, 0, 0, 0.0)
        max_age = self.config.decision.telemetry_max_age_s
        fresh = req.age_s <= max_age
        why = self._seq_verdict(seq)
        if why is not None:
            if fresh and tel.k == self.spec.k:
                self._mark_alive(t_rx)  # a repeated snapshot still proves the link works
            self._refuse_seq(seq, why)
            return
        if not fresh:
            self.counters.telemetry_rejected["stale"] += 1
            self.events.emit(
                EventId.TELEMETRY_STALE, f"snapshot {seq} is {req.age_s:.3f} s old (max {max_age:g} s)",
                arg=min(int(req.age_s * 1e3), (1 << 31) - 1), decision_seq=seq, age_s=req.age_s,
            )  # fmt: skip
            self._safe_answer(req, Rule.STALE_TELEMETRY, SafeModeReason.LINK_LOSS, t_rx)
            return
        if tel.k != self.spec.k:
            self.counters.telemetry_rejected["incomplete_opportunities"] += 1
            self.events.emit(
                EventId.SNAPSHOT_INCOMPLETE,
                f"snapshot {seq} lists {tel.k} opportunity slots, spec needs {self.spec.k}",
                arg=seq, decision_seq=seq, slots=tel.k,
            )  # fmt: skip
            self._safe_answer(req, Rule.INCOMPLETE_SNAPSHOT, SafeModeReason.INVALID_TELEMETRY, t_rx)
            return
        self.counters.snapshots += 1
        self._mark_alive(t_rx)
        self._decide(seq, tel, req, addr, t_rx)

    def _mark_alive(self, t_rx: float) -> None:
        self._last_snapshot_t = t_rx
        self._link_lost = False
        self._transitions(self.safe.good_snapshot())

    # ------------------------------------------------------------------ decision

    def _check_output(self, action: Any, logits: Any) -> str | None:
        if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
            return f"action {action!r} is not an integer"
        if not 0 <= int(action) < self.spec.n_actions:
            return f"action {int(action)} outside [0, {self.spec.n_actions})"
        arr = np.asarray(logits)
        if arr.dtype.kind not in "fiu":
            return f"logits have dtype {arr.dtype}"
        if arr.dtype.kind == "f" and np.isnan(arr).any():
            return "logits contain NaN"
        return None

    def _decide(self, seq: int, tel: SatelliteTelemetry, req: _Request, addr: Address, t_rx: float) -> None:
        try:
            obs = encode(tel, self.spec)
            mask = action_mask(tel)
        except (EomarlError, ValueError) as exc:
            self.counters.telemetry_rejected["unencodable"] += 1
            self.events.emit(EventId.TELEMETRY_REJECTED, f"cannot encode: {exc}"[:200], arg=seq, decision_seq=seq)
            self._safe_answer(req, Rule.INVALID_TELEMETRY, SafeModeReason.INVALID_TELEMETRY, t_rx)
            return
        problem: str | None = None
        action: Any = None
        t0 = self._clock()
        try:
            action, logits = self.policy.decide(obs, mask)
            dt = self._clock() - t0
            problem = self._check_output(action, logits)
        except Exception as exc:  # noqa: BLE001 - a policy failure is a fault, never a crash
            dt = self._clock() - t0
            problem = f"raised {type(exc).__name__}: {exc}"
        self.policy_latency.add(dt)
        proposed: int | None = None
        no_proposal = Rule.POLICY_FAULT
        budget = self.config.decision.policy_budget_s
        if problem is not None:
            self.counters.policy_faults += 1
            self.events.emit(EventId.POLICY_FAULT, problem[:200], arg=seq, decision_seq=seq)
            self._transitions([self.safe.policy_fault()])
        elif dt > budget:
            self.counters.policy_overruns += 1
            self.counters.deadline_overruns += 1
            no_proposal = Rule.POLICY_OVERRUN
            self.events.emit(
                EventId.POLICY_OVERRUN, f"policy took {dt * 1e3:.3f} ms (budget {budget * 1e3:g} ms)",
                arg=min(int(dt * 1e6), (1 << 31) - 1), decision_seq=seq, latency_s=dt, discarded=int(action),
            )  # fmt: skip
            self._transitions([self.safe.overrun()])
        else:
            proposed = int(action)
            self._transitions(self.safe.healthy_decision())
        verdict = self.supervisor.review(
            tel, mask, proposed, safe_mode=self.safe.active, no_proposal=no_proposal, obs=obs
        )
        target_id = int(tel.target_id[verdict.action]) if verdict.action < self.spec.k else -1
        self._command(seq, verdict, target_id, addr, req.src_system, req.src_component, t_rx, tel)

    # ------------------------------------------------------------------ output

    def _command(
        self, seq: int, verdict: Verdict, target_id: int, addr: Address, dst_system: int, dst_component: int,
        t_rx: float, tel: SatelliteTelemetry | None,
    ) -> None:  # fmt: skip
        cmd = codec.TaskCommand(self.sat_id, seq, verdict.action, target_id)
        msg = codec.task_command_message(
            cmd, k=self.spec.k, target_system=dst_system, target_component=dst_component
        )
        data = self.endpoint.pack(msg)
        if self._last_seq is not None:
            self.counters.decision_gaps += max(0, (seq - self._last_seq) % _U32 - 1)
        self._last_seq = seq
        self._last_command = LastCommand(seq, verdict.action, target_id, acked=False)
        self._decisions_total += 1
        self.counters.decisions += 1
        self.counters.commands_sent += 1
        if verdict.overridden:
            self.counters.overrides += 1
            self.counters.overrides_by_rule[verdict.rule.name] += 1
        # Latency ends when the frame is handed to the socket: on loopback, sendto() runs the
        # receiver's side in our context and the woken peer may preempt us before it returns.
        t_sent = self._clock()
        try:
            self.endpoint.send_bytes(data, addr)
        except LinkError as exc:
            self.counters.send_errors += 1
            self.events.emit(EventId.SEND_FAILED, str(exc)[:200], arg=seq)
        # --- everything below is off the telemetry -> command latency path
        latency = t_sent - t_rx
        self.decision_latency.add(latency)
        ack_timeout = self.config.decision.ack_timeout_s
        self._outstanding[seq] = _Outstanding(
            seq, msg, addr, t_sent + ack_timeout, self.config.decision.command_retries, t_sent
        )
        while len(self._outstanding) > _MAX_OUTSTANDING:
            del self._outstanding[next(iter(self._outstanding))]
        budget = self.config.decision.decision_budget_s
        if latency > budget:
            self.counters.decision_overruns += 1
            self.counters.deadline_overruns += 1
            self.events.emit(
                EventId.DECISION_OVERRUN, f"decision {seq} took {latency * 1e3:.3f} ms (budget {budget * 1e3:g} ms)",
                arg=min(int(latency * 1e6), (1 << 31) - 1), decision_seq=seq, latency_s=latency,
            )  # fmt: skip
        if verdict.overridden:
            proposed = "none" if verdict.proposed is None else self._action_name(verdict.proposed)
            self.events.emit(
                EventId.OVERRIDE,
                f"{verdict.rule.name.lower()}: {proposed} -> {self._action_name(verdict.action)}",
                arg=int(verdict.rule), decision_seq=seq, rule=verdict.rule.name,
                rules=[r.name for r in verdict.fired], proposed=verdict.proposed, action=verdict.action,
                detail=verdict.detail,
            )  # fmt: skip
        self._state_dirty = True
        if self.on_decision is not None:
            self.on_decision(seq, tel, verdict)

    def _action_name(self, action: int) -> str:
        return self._names[action] if 0 <= action < len(self._names) else str(action)

    def _resend_last(self, addr: Address, dst_system: int, dst_component: int, now: float, *, asked: bool) -> None:
        """Re-send the last command when the peer asks for its decision again and no ACK came yet."""
        last = self._last_command
        if last is None or last.acked or last.decision_seq != self._last_seq:
            return
        if now - self._last_resend_t < self.config.decision.ack_timeout_s / 2:
            return  # a burst of requests gets one re-send
        out = self._outstanding.get(last.decision_seq)
        if out is not None:
            msg = out.message
        else:  # after a restart: rebuild it from the state file
            cmd = codec.TaskCommand(self.sat_id, last.decision_seq, last.action, last.target_id)
            msg = codec.task_command_message(
                cmd, k=self.spec.k, target_system=dst_system, target_component=dst_component
            )
        self._send_command_again(msg, last.decision_seq, addr, now, asked=asked)

    def _send_command_again(
        self, msg: mavlink.MAVLink_message, seq: int, addr: Address, now: float, *, asked: bool
    ) -> None:
        self._last_resend_t = now
        self.counters.commands_resent += 1
        try:
            self.endpoint.send(msg, addr)  # re-packed: a new signing timestamp, never a replay
        except LinkError as exc:
            self.counters.send_errors += 1
            self.events.emit(EventId.SEND_FAILED, str(exc)[:200], arg=seq)
            return
        why = "peer asked again" if asked else "no ACK"
        self.events.emit(EventId.COMMAND_RESENT, f"command {seq} re-sent ({why})", arg=seq, decision_seq=seq)

    def _on_ack(self, msg: mavlink.MAVLink_message, t_rx: float) -> None:
        try:
            ack = codec.parse_command_ack(msg, k=self.spec.k)
        except CodecError as exc:
            self.counters.acks_unexpected += 1
            self.events.emit(EventId.UNEXPECTED_ACK, f"malformed ack: {exc}"[:200], arg=int(msg.decision_seq))
            return
        if ack.sat_id != self.sat_id:
            self.counters.acks_unexpected += 1
            self.events.emit(EventId.UNEXPECTED_ACK, f"ack for satellite {ack.sat_id}", arg=ack.decision_seq)
            return
        out = self._outstanding.pop(ack.decision_seq, None)
        last = self._last_command
        if out is None:
            if last is not None and last.decision_seq == ack.decision_seq and last.acked:
                return  # a second ACK after a re-send: already recorded
            if last is not None and last.decision_seq == ack.decision_seq:
                pass  # the ACK of a command re-sent after a restart
            else:
                self.counters.acks_unexpected += 1
                self.events.emit(
                    EventId.UNEXPECTED_ACK, f"ack for decision {ack.decision_seq}: no such command",
                    arg=ack.decision_seq,
                )  # fmt: skip
                return
        else:
            self.ack_latency.add(t_rx - out.t_sent)
        if last is not None and last.decision_seq == ack.decision_seq:
            self._last_command = replace(last, acked=True)
        if ack.result == CommandResult.ACCEPTED:
            self.counters.acks_accepted += 1
            return
        self.counters.acks_rejected[ack.reason.name] += 1
        executed = self._action_name(ack.executed_action)
        self.events.emit(
            EventId.COMMAND_REJECTED,
            f"command {ack.decision_seq} rejected: {ack.reason.name}, executing {executed}",
            arg=int(ack.reason), decision_seq=ack.decision_seq, reason=ack.reason.name,
            executed_action=ack.executed_action,
        )  # fmt: skip

    # ------------------------------------------------------------------ periodic

    def tick(self, now: float | None = None) -> None:
        """Timers: link loss, incomplete snapshots, ACK re-sends, housekeeping, watchdog."""
        now = self._clock() if now is None else now
        self.events.hold()
        try:
            self._timers(now)
        finally:
            self._after_input()
        if now >= self._next_housekeeping:
            self._send_housekeeping(self.peers.active(now))
            period = self.config.housekeeping.heartbeat_period_s
            self._next_housekeeping += period
            if self._next_housekeeping <= now:
                self._next_housekeeping = now + period
        self.watchdog.feed(now)

    def _timers(self, now: float) -> None:
        dcfg = self.config.decision
        since = self._last_snapshot_t if self._last_snapshot_t is not None else self._t_start
        if not self._link_lost and now - since > dcfg.link_timeout_s:
            self._link_lost = True
            self.counters.link_losses += 1
            self.events.emit(
                EventId.LINK_LOST, f"no valid telemetry for {now - since:.1f} s",
                arg=min(int((now - since) * 1e3), (1 << 31) - 1), force=True,
            )  # fmt: skip
            self._transitions([self.safe.link_lost()])
        for epoch, req in list(self._requests.items()):
            if now - req.t_first <= dcfg.assembly_timeout_s:
                continue
            del self._requests[epoch]
            if self._seq_verdict(req.decision_seq) is not None:
                continue  # a repeat of a decision already answered: nothing is missing
            missing = next((m for s, e, m in self.assembler.pending() if s == self.sat_id and e == epoch), None)
            if missing is None:  # its other parts were dropped (epoch not newer than the last completed)
                missing = tuple(p for p in codec.TELEMETRY_PARTS if p != codec.SAT_STATE)
            self.counters.telemetry_rejected["incomplete"] += 1
            self.events.emit(
                EventId.SNAPSHOT_INCOMPLETE,
                f"snapshot {req.decision_seq} incomplete after {dcfg.assembly_timeout_s:g} s, missing {list(missing)}",
                arg=req.decision_seq, decision_seq=req.decision_seq, epoch=epoch, missing=list(missing),
            )  # fmt: skip
            self._safe_answer(req, Rule.INCOMPLETE_SNAPSHOT, SafeModeReason.INVALID_TELEMETRY, now)
        for seq, out in list(self._outstanding.items()):
            if now < out.deadline:
                continue
            if out.retries_left > 0:
                out.retries_left -= 1
                out.deadline = now + dcfg.ack_timeout_s
                self._send_command_again(out.message, seq, out.addr, now, asked=False)
            else:
                del self._outstanding[seq]
                self.counters.acks_timed_out += 1
                self.events.emit(EventId.ACK_TIMEOUT, f"command {seq} never acknowledged", arg=seq)

    def _health(self) -> codec.HealthReport:
        return codec.HealthReport(
            sat_id=self.sat_id,
            mode=self.mode,
            safe_mode_reason=self.safe.reason,
            uptime_s=self.uptime_s,
            policy_latency_last_s=self.policy_latency.last,
            policy_latency_p50_s=self.policy_latency.percentile(50),
            policy_latency_p99_s=self.policy_latency.percentile(99),
            decisions=self.counters.decisions,
            overrides=self.counters.overrides,
            deadline_overruns=self.counters.deadline_overruns,
            commands_rejected=self.counters.commands_rejected,
            link=self.endpoint.counters,
        )

    def _send_housekeeping(self, peers: list[Address], *, stopping: bool = False) -> None:
        if not peers:
            return
        hb = heartbeat_message(self.mode, self.safe.reason, started=self.counters.snapshots > 0, stopping=stopping)
        try:
            data = self.endpoint.pack(hb) + self.endpoint.pack(codec.health_message(self._health()))
        except (LinkError, CodecError) as exc:
            self.counters.internal_errors += 1
            self.events.emit(EventId.INTERNAL_ERROR, f"housekeeping: {exc}"[:200])
            return
        for addr in peers:
            try:
                self.endpoint.send_bytes(data, addr)
            except LinkError:
                self.counters.send_errors += 1

    def _event_to_bus(self, record: codec.EventRecord) -> None:
        if self._closed:
            return
        peers = self.peers.active(self._clock())
        if not peers:
            return
        data = self.endpoint.pack(codec.event_message(record))
        for addr in peers:
            try:
                self.endpoint.send_bytes(data, addr)
            except LinkError:
                self.counters.send_errors += 1

    def _transitions(self, transitions: list[Transition | None]) -> None:
        changed = False
        for t in transitions:
            if t is None:
                continue
            changed = True
            if t.entered:
                self.events.emit(
                    EventId.SAFE_MODE_ENTERED, f"safe mode: {t.reason.name}", arg=int(t.reason), force=True,
                    reason=t.reason.name, reasons=[r.name for r in self.safe.reasons],
                )  # fmt: skip
            else:
                self.events.emit(
                    EventId.SAFE_MODE_EXITED,
                    f"{t.reason.name} recovered" + ("" if self.safe.active else ": nominal"),
                    arg=int(t.reason), force=True, reason=t.reason.name,
                    reasons=[r.name for r in self.safe.reasons],
                )  # fmt: skip
        if changed and None not in self._announce:
            self._announce.append(None)  # announce the mode to every peer right after this input

    def command_safe_mode(self, enter: bool) -> None:
        """Operator command: enter safe mode (GROUND_COMMAND) or leave it (clears every reason)."""
        self.events.hold()
        try:
            self.events.emit(EventId.GROUND_COMMAND, f"ground command: {'enter' if enter else 'leave'} safe mode",
                             arg=int(enter), force=True)  # fmt: skip
            self._transitions(list(self.safe.command(enter)))
            self._state_dirty = True
        finally:
            self._after_input()

    # ------------------------------------------------------------------ state and shutdown

    def _save_state(self) -> None:
        state = RuntimeState(
            sat_id=self.sat_id,
            last_decision_seq=self._last_seq,
            last_command=self._last_command,
            mode=self.mode,
            safe_mode_reason=self.safe.reason,
            boots=self._boots,
            decisions_total=self._decisions_total,
            updated_unix=self._wall(),
        )
        if not self.store.save(state):
            self.events.emit(EventId.STATE_WRITE_FAILED, f"cannot write {self.state_path}")

    def shutdown(self) -> None:
        """Final HEARTBEAT (MAV_STATE_POWEROFF), STOPPED event, state file, watchdog STOPPING=1."""
        if self._closed:
            return
        self.watchdog.notify("STOPPING=1")
        self._send_housekeeping(self.peers.active(self._clock()), stopping=True)
        self._save_state()
        self.events.emit(EventId.STOPPED, f"sat {self.sat_id} stopped", force=True, stats=self.stats())
        self.close()

    def close(self) -> None:
        """Close the socket, the wake pipe and the event log (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self.events.close()
        for s in (self.sock, self._wake_r, self._wake_w):
            try:
                s.close()
            except OSError:
                pass


def _describe(policy: Any) -> dict[str, Any]:
    manifest = getattr(policy, "manifest", None)
    info: dict[str, Any] = {"type": type(policy).__name__}
    if isinstance(manifest, dict):
        for key in ("kind", "name", "algorithm", "scenario", "format_version", "spec", "source_run"):
            if key in manifest:
                info[key] = manifest[key]
    return info

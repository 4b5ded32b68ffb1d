"""``eomarl-flight`` / ``python -m flight``: run one satellite's autonomy runtime.

::

    eomarl-flight --bundle bundles/NAME --sat-id 2 --connect udpin:127.0.0.1:14562 \\
        --key /etc/eomarl/sat-2.key [--config flight.toml] [--state-file /var/lib/eomarl/sat-2.state] \\
        [--event-log /var/log/eomarl/sat-2.jsonl]

``--rule-policy greedy`` replaces ``--bundle`` with the built-in greedy rule policy (link
bring-up without a trained model). ``--check`` loads and verifies everything (config, key,
bundle, state file, socket) and exits without serving. Once listening, one line goes to
stderr: ``eomarl-flight: sat I listening on udpin:HOST:PORT`` (with the real port when PORT
was 0). The protocol is documented in ``interfaces/mavlink/PROTOCOL.md``.

Signals: SIGTERM / SIGINT shut down cleanly (final HEARTBEAT with MAV_STATE_POWEROFF, state
file, STOPPED event, exit 0); SIGUSR1 enters safe mode by ground command, SIGUSR2 leaves it.

A bundle must be signed by a key listed in the config's ``[bundle] trusted_keys``
(:mod:`flight.bundle_trust`); with none listed, every bundle is refused.

Exit status: 0 clean shutdown (or ``--check`` passed), 2 bad usage or config, 3 policy bundle
refused (also: unsigned, or signed by an untrusted or revoked key), 4 signing key refused, 5 state
file refused, 6 socket cannot be bound, 1 anything else.
"""

from __future__ import annotations

import argparse
import gc
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from flight.config import ConfigError, FlightConfig, load_config
from flight.errors import StateError
from flight.link import Connection, open_socket, parse_connection
from flight.rules import RULE_POLICIES, rule_policy
from flight.runtime import FlightRuntime
from interfaces.errors import EomarlError, SpecError
from interfaces.mavlink.errors import SigningError
from interfaces.mavlink.signing import load_key

EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_BUNDLE, EXIT_KEY, EXIT_STATE, EXIT_SOCKET = 0, 1, 2, 3, 4, 5, 6


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="eomarl-flight",
        description="Onboard autonomy runtime of one Earth-observation satellite (MAVLink 2, signed).",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--bundle", type=Path, metavar="DIR", help="policy bundle directory (eomarl export)")
    src.add_argument("--rule-policy", choices=sorted(RULE_POLICIES), help="built-in rule policy instead of a bundle")
    p.add_argument("--sat-id", type=int, required=True, metavar="I", help="satellite index (0-based)")
    p.add_argument("--connect", required=True, metavar="udpin:HOST:PORT", help="udpin:HOST:PORT or udpout:HOST:PORT")
    p.add_argument("--key", type=Path, required=True, metavar="FILE", help="32-byte signing key file (mode 0600)")
    p.add_argument("--config", type=Path, metavar="FILE", help="flight.toml parameter table")
    p.add_argument("--state-file", type=Path, metavar="FILE", help="resume state (overrides [files] state_file)")
    p.add_argument("--event-log", type=Path, metavar="FILE", help="JSON-lines event log (overrides [files])")
    p.add_argument("--signing-state", type=Path, metavar="FILE",
                   help="signing clock state (default: STATE_FILE.signing)")  # fmt: skip
    p.add_argument("--spec", default="eomarl-v1", help="observation spec of --rule-policy (default eomarl-v1)")
    p.add_argument("--check", action="store_true", help="verify config, key, bundle, state and socket, then exit")
    p.add_argument("--duration", type=float, metavar="S", help="serve for S seconds, then shut down (tests)")
    return p


def _fail(code: int, message: str) -> int:
    print(f"eomarl-flight: error: {message}", file=sys.stderr, flush=True)
    return code


def _load_policy(args: argparse.Namespace, config: FlightConfig):
    if args.rule_policy is not None:
        return rule_policy(args.rule_policy, sat_id=args.sat_id, spec_name=args.spec)
    from flight.policy import load_bundle  # onnxruntime is imported only when a bundle is used

    return load_bundle(args.bundle, args.sat_id, trust=config.bundle.trust_store())


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``eomarl-flight``; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        config: FlightConfig = load_config(args.config)
        conn: Connection = parse_connection(args.connect)
        if not 0 <= args.sat_id <= 255:
            raise ConfigError(f"--sat-id must be in [0, 255], got {args.sat_id}")
    except ConfigError as exc:
        return _fail(EXIT_USAGE, str(exc))
    try:
        key = load_key(args.key)
    except SigningError as exc:
        return _fail(EXIT_KEY, str(exc))
    try:
        policy = _load_policy(args, config)
    except SpecError as exc:
        return _fail(EXIT_BUNDLE if args.bundle is not None else EXIT_USAGE, str(exc))
    except (EomarlError, OSError) as exc:
        return _fail(EXIT_BUNDLE, f"policy bundle refused: {exc}")
    try:
        sock = open_socket(conn)
    except ConfigError as exc:
        return _fail(EXIT_SOCKET, str(exc))
    try:
        runtime = FlightRuntime(
            policy, sat_id=args.sat_id, key=key, sock=sock, config=config,
            fixed_peer=conn.address if conn.mode == "udpout" else None,
            state_file=args.state_file, event_log=args.event_log, signing_state_file=args.signing_state,
        )  # fmt: skip
    except StateError as exc:
        sock.close()
        return _fail(EXIT_STATE, str(exc))
    except SigningError as exc:
        sock.close()
        return _fail(EXIT_KEY, str(exc))
    except ConfigError as exc:
        sock.close()
        return _fail(EXIT_USAGE, str(exc))
    host, port = runtime.address[:2]
    if args.check:
        print(f"eomarl-flight: check passed: sat {args.sat_id}, {type(policy).__name__}, spec {policy.spec.name}, "
              f"{conn.mode}:{host}:{port}", file=sys.stderr, flush=True)  # fmt: skip
        runtime.close()
        return EXIT_OK

    signal.signal(signal.SIGTERM, lambda *_: runtime.stop())
    signal.signal(signal.SIGINT, lambda *_: runtime.stop())
    if hasattr(signal, "SIGUSR1"):
        signal.signal(signal.SIGUSR1, lambda *_: runtime.request_safe_mode(True))
        signal.signal(signal.SIGUSR2, lambda *_: runtime.request_safe_mode(False))
    if config.housekeeping.gc_freeze:
        gc.collect()
        gc.freeze()  # start-up objects leave the collector's generations: shorter pauses in the loop
    print(f"eomarl-flight: sat {args.sat_id} listening on {conn.mode}:{host}:{port}", file=sys.stderr, flush=True)
    try:
        runtime.run(duration_s=args.duration)
    except Exception as exc:  # noqa: BLE001 - report, exit non-zero; systemd restarts us
        return _fail(EXIT_ERROR, f"runtime failed: {type(exc).__name__}: {exc}")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())

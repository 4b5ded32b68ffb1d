"""The onboard package a satellite runs: numpy, onnxruntime and pymavlink only (plus ``interfaces``).

Telemetry in, supervised commands out, health and events always visible. Components, each
testable alone:

- :mod:`flight.runtime`    the decision loop wiring the components below (protocol:
                            ``interfaces/mavlink/PROTOCOL.md``)
- :mod:`flight.intake`     snapshot assembly, freshness and decision-sequence checks
- :mod:`flight.decision`   the one decision function: telemetry -> encode -> policy -> supervisor
- :mod:`flight.commanding` TASK_COMMAND out, COMMAND_ACK in, re-sends
- :mod:`flight.housekeeping` HEARTBEAT + EOMARL_HEALTH to the peers, events on the bus
- :mod:`flight.sequence`   decision sequence numbers (serial-number arithmetic, forward window)
- :mod:`flight.admission`  per-source token buckets in front of the parser (floods)
- :mod:`flight.modes`      safe-mode transitions reported as events
- :mod:`flight.persistence` the state file at start and after each change
- :mod:`flight.recovery`   the ground's EOMARL_LINK_RESET and the start-up clock check
- :mod:`flight.service`    the socket loop (kernel receive timestamps, wake pipe)
- :mod:`flight.preflight`  ``--check`` without side effects
- :mod:`flight.reset_link` ``python -m flight.reset_link``: send a link reset from the ground
- :mod:`flight.supervisor` safety rules and the safe-mode machine
- :mod:`flight.policy`     verified policy bundles (ONNX) and onboard inference
- :mod:`flight.rules`      rule policies with the same interface (``--rule-policy greedy``)
- :mod:`flight.events`     event table, throttling, rotating JSON-lines log
- :mod:`flight.health`     HEARTBEAT contents, latency statistics, counters, systemd watchdog
- :mod:`flight.state`      the atomic state file a restarted process resumes from
- :mod:`flight.config`     ``flight.toml``
- :mod:`flight.link`       connection strings and housekeeping peers
- :mod:`flight.peer`       the simulator's end of a link (tests, benchmarks, SITL reference)
- :mod:`flight.__main__`   ``eomarl-flight`` / ``python -m flight``

Importing ``flight`` imports nothing else: submodules are imported where they are used, so
a rule-policy process never loads onnxruntime.
"""

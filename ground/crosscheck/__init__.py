"""Cross-check of our simulator against Basilisk / BSK-RL (the simulator the paper used).

- :mod:`ground.crosscheck.offline`: Basilisk support data without network access.
- :mod:`ground.crosscheck.bsk_env`: a BSK-RL ``ConstellationTasking`` env configured like one
  of our scenarios, reset into the same episode as our simulator.
- :mod:`ground.crosscheck.adapter`: BSK-RL state -> our telemetry -> our observation encoder.
- :mod:`ground.crosscheck.physics`: positions, eclipses, access windows, battery and storage.
- :mod:`ground.crosscheck.transfer`: policies in both simulators on the same episodes.
- :mod:`ground.crosscheck.compare` / :mod:`ground.crosscheck.report`: pure-numpy matching,
  statistics, tolerances, tables and plots (no Basilisk needed).

Basilisk is imported lazily, inside functions: ``import ground.crosscheck`` works without it.
Results: ``results/crosscheck/``; discussion: ``docs/fidelity.md``.
"""

"""Software-in-the-loop mission harness: the simulator + one ``eomarl-flight`` process per satellite.

:func:`ground.sitl.mission.run_mission` runs a whole mission over signed MAVLink on loopback
(lockstep), with optional fault injection (:mod:`ground.sitl.faults`);
:func:`ground.sitl.inprocess.run_inprocess` makes the same decisions without processes or a
bus (the parity reference); :mod:`ground.sitl.report` writes report.json/report.md and plots.
"""

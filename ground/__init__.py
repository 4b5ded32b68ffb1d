"""Ground segment: everything that runs on the ground, by job.

======================  ===============================================================
package / module        job
======================  ===============================================================
``rl/``                 trainers (PPO, centralised PPO, IPPO, MAPPO, HAPPO), checkpoints, evaluation
``cli/``                the ``eomarl`` command line, one module per command group
``export``              trained policy -> ONNX flight bundle (manifest, self-test)
``deploy/``             flight package for embedded Linux (wheelhouse, systemd unit)
``sitl/``               software-in-the-loop mission harness (flight processes over MAVLink)
``experiments/``        the paper's studies: scheduling, aggregation, plots
``crosscheck/``         comparison with Basilisk / BSK-RL
``demo``                ``make demo``: train, export, fly, in a few minutes
``io``                  atomic file writes
======================  ===============================================================
"""

"""Ground segment: training (PPO, centralised PPO, IPPO, MAPPO, HAPPO), evaluation, checkpoints.

======================  ===============================================================
module                  role
======================  ===============================================================
``ppo_core``            masked categorical, GAE, ValueNorm, rollout buffer, PPO losses
``nets``                Actor / SharedActor / JointActor / Critic MLPs
``algos/``              one short file per algorithm over ``algos/base.py``
``config``              TrainConfig; defaults and presets in ``configs/algorithms.toml``
``train``               rollout + update loop, logging, checkpoints, ``--resume``
``checkpoint``          run-directory layout, checkpoint format, ``load_policy`` contract
``evaluate``            seeded evaluation of runs and baselines
``cli_train``           ``eomarl train`` / ``eomarl eval`` (``register(app)``)
======================  ===============================================================
"""

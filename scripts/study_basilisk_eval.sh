#!/bin/bash
# The trained runs of the four-satellite studies in BSK-RL (docs/results.md, "In BSK-RL"): each IPPO,
# MAPPO and HAPPO run of multi and coordination is exported to a bundle (.venv, eomarl export) and
# played one episode (seed 0, greedy actions) in our simulator and in BSK-RL (the crosscheck venv,
# eomarl crosscheck transfer). Cent. PPO's joint policy needs every satellite's observation at once,
# which the per-satellite BSK-RL adapter does not give, so it is left out.
# Usage: scripts/study_basilisk_eval.sh [RUNS_ROOT (runs/experiments/full)] [OUT (results/basilisk-eval)]
# Resumes: a run whose OUT/<study>-<scenario>-<algo>-s<seed>/transfer.json exists is skipped.
set -u
RUNS=${1:-runs/experiments/full}
OUT=${2:-results/basilisk-eval}
BSK_PY=${BSK_PY:-.venv-bsk/bin/python}
export BSK_SUPPORT_DATA_CACHE=${BSK_SUPPORT_DATA_CACHE:-$PWD/.bsk-cache}
BUNDLES=$(mktemp -d)
trap 'rm -rf "$BUNDLES"' EXIT
for study in multi coordination; do
  for cond_dir in "$RUNS/$study"/*/; do
    scenario=$(basename "$cond_dir")
    for run in "$cond_dir"{ippo,mappo,happo}-s*-*; do
      [ -d "$run" ] || continue
      name="$study-$scenario-$(basename "$run" | cut -d- -f1,2)"
      [ -f "$OUT/$name/transfer.json" ] && continue
      echo "== $name $(date -u +%H:%M:%S)"
      .venv/bin/eomarl export "$run" --out "$BUNDLES/$name" --parity-samples 1000 --force > /dev/null || exit 1
      PYTHONPATH=$PWD "$BSK_PY" -m ground.cli.crosscheck transfer --scenario "$scenario" --bundle "$BUNDLES/$name" \
        --policy bundle --episodes 1 --seed 0 --out "$OUT/$name" | grep "episode 1/1" || exit 1
    done
  done
done

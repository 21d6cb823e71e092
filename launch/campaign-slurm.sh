#!/usr/bin/env bash
# A Monte Carlo campaign as a Slurm job array: one shard per array task.
#
#   mkdir -p runs/mc-slurm && sbatch launch/campaign-slurm.sh   # 16 shards of 10,000 one-orbit runs
#   sbatch --dependency=afterok:JOBID --wrap "atitude mc merge runs/mc-slurm"   # when they are done
#
# The array's size is the number of shards: --array=0-15 makes 16, and
# each task reads its index from $SLURM_ARRAY_TASK_ID (--shard auto/K).
# Run it from the atitude folder, on a filesystem every node sees.
#SBATCH --job-name=atitude-mc
#SBATCH --array=0-15
#SBATCH --cpus-per-task=2
#SBATCH --mem=512M
#SBATCH --time=01:00:00
#SBATCH --output=runs/mc-slurm/shard-%a.log
set -euo pipefail
atitude mc launch/nominal.toml --runs 10000 --duration 6180 --shard "auto/${SLURM_ARRAY_TASK_COUNT:-16}" --jobs "${SLURM_CPUS_PER_TASK:-1}" --out runs/mc-slurm

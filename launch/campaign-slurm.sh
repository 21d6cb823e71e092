#!/usr/bin/env bash
# A Monte Carlo campaign as a Slurm job array: one shard per array task.
#
#   mkdir -p runs/mc-slurm && sbatch launch/campaign-slurm.sh   # 16 shards of 10,000 one-orbit runs
#   sbatch --dependency=afterok:JOBID --wrap "atitude mc merge runs/mc-slurm"   # when they are done
#
# The array's size is the number of shards: --array=0-15 makes 16, the 16
# of --shard auto/16, and each task reads its index from
# $SLURM_ARRAY_TASK_ID. Change both together. (K is written out, not taken
# from $SLURM_ARRAY_TASK_COUNT: a resubmission of failed tasks,
# --array=3,7, has a count of 2 but is still a part of the 16.)
# Run it from the atitude folder, on a filesystem every node sees.
#SBATCH --job-name=atitude-mc
#SBATCH --array=0-15
#SBATCH --cpus-per-task=2
#SBATCH --mem=512M
#SBATCH --time=01:00:00
#SBATCH --output=runs/mc-slurm/shard-%a.log
set -euo pipefail
atitude mc launch/nominal.toml --runs 10000 --duration 6180 --shard auto/16 --jobs "${SLURM_CPUS_PER_TASK:-1}" --out runs/mc-slurm

#!/usr/bin/env bash
# A Monte Carlo campaign as K shards run by GNU parallel, then merged:
#
#   launch/campaign-parallel.sh SCENARIO RUNS SHARDS OUT [ATITUDE-MC-OPTIONS...]
#   launch/campaign-parallel.sh launch/nominal.toml 10000 16 runs/mc-big --duration 6180
#
# One shard per job slot, each on one thread (--jobs 1); GNU parallel runs
# as many at once as this host has CPUs. On several hosts, set GNU
# parallel's own options in $PARALLEL, e.g.
#   PARALLEL="--sshlogin 8/host1,8/host2 --workdir /shared/atitude" launch/campaign-parallel.sh ...
# with atitude, the scenario and OUT at the same path on every host (a
# shared folder); docs/campaigns.md shows the variant without one.
# $ATITUDE is the atitude binary [default: atitude on $PATH].
set -euo pipefail
if [ $# -lt 4 ]; then
  awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0" >&2
  exit 2
fi
scenario=$1 runs=$2 shards=$3 out=$4
shift 4
atitude=${ATITUDE:-atitude}
command -v parallel >/dev/null || { echo "GNU parallel is not installed (launch/setup.sh installs it)" >&2; exit 2; }
# the job: one line, the shard index from GNU parallel's {}
seq 0 $((shards - 1)) | parallel --will-cite --halt now,fail=1 \
  "$atitude" mc "$scenario" --runs "$runs" --shard {}/"$shards" --jobs 1 --out "$out" "$@"
"$atitude" mc merge "$out"

#!/bin/bash
# A survey as a SLURM array job: task I of N measures the manifest rows with row % N == I
# into one shared folder (Hive partition shard=I), then the last step checks the whole.
#
#   sbatch --array=0-15 deploy/slurm-array.sh survey/manifest.csv /shared/tables
#   # when all tasks are done:
#   binast verify --data /shared/tables --manifest survey/manifest.csv
#
# Every task must see the same manifest, configuration and baselines (the run record of each
# shard checks it); a task that fails or is preempted is resubmitted with the same index and
# resumes from its last complete chunk. Tables are complete when `verify` passes.
#
# OUT may be an object store's prefix instead of a shared folder (no shared file system
# needed): with the AWS variables in the job's environment,
#   sbatch --array=0-15 --export=ALL deploy/slurm-array.sh survey/manifest.csv s3://bucket/tables
#   binast verify --data s3://bucket/tables --manifest survey/manifest.csv
# each task stages its shard in $TMPDIR (node-local) and uploads it chunk by chunk; a
# resubmitted task resumes from what the store holds, on any node. MANIFEST may be in the
# store too (s3://bucket/survey/manifest.csv): its rows' images are then objects below its
# prefix, read into memory, and no node needs the survey on disk.
#SBATCH --job-name=binast
#SBATCH --cpus-per-task=2
#SBATCH --mem=2G
#SBATCH --time=04:00:00
#SBATCH --requeue
set -euo pipefail
manifest=${1:?usage: slurm-array.sh MANIFEST OUT [binast measure options]}
out=${2:?usage: slurm-array.sh MANIFEST OUT [binast measure options]}
shift 2
count=${SLURM_ARRAY_TASK_COUNT:?run as an array job (sbatch --array=0-N)}
index=${SLURM_ARRAY_TASK_ID:?}
exec binast measure --manifest "$manifest" --out "$out" \
    --shard "$index/$count" --threads "${SLURM_CPUS_PER_TASK:-2}" --resume "$@"

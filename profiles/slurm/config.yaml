# SLURM: pip install snakemake-executor-plugin-slurm, set slurm_partition below, then
#   snakemake --workflow-profile profiles/slurm
# (used instead of profiles/default). Each rule's `threads` and `resources` (mem_mb, runtime in
# minutes; the table in README.md, "On a cluster") become its job request; override one rule's
# request under set-resources, e.g. more memory and time for stage 3 of long chunks.
executor: slurm
jobs: 100
keep-going: true
rerun-incomplete: true
show-failed-logs: true
latency-wait: 60
default-resources:
  slurm_partition: ""      # set your partition
  mem_mb: 4000
  runtime: 60
set-resources:
  stage3:
    mem_mb: 6000
    runtime: 120

# SLURM: pip install snakemake-executor-plugin-slurm, then
#   snakemake --profile workflow/profiles/slurm
# Each rule's `threads` and `resources` (mem_mb, runtime in minutes) become the job request.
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

# The workflow profile. Snakemake 9 reads `profiles/default/` beside the Snakefile (or in the
# working directory) for every `snakemake` run in this checkout, so a plain `snakemake --cores 2`
# gets these settings; `--workflow-profile none` turns them off, `--workflow-profile <dir>` uses
# another one instead (profiles/slurm). Command-line options override them.
cores: 2
keep-going: true          # one bad sequence does not stop the others (results/<dataset>/failures.csv lists it)
rerun-incomplete: true    # a job a killed run left half-done is rerun, not an IncompleteFilesException
printshellcmds: false
show-failed-logs: true
latency-wait: 10

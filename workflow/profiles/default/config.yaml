# Used automatically by `snakemake` in this folder (Snakemake >= 8 reads workflow/profiles/default).
cores: 2
keep-going: true          # one bad sequence must not stop a dataset run
rerun-incomplete: true    # a run killed mid-way resumes cleanly
printshellcmds: false
show-failed-logs: true
latency-wait: 10

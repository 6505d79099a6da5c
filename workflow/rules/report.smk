rule report:
    """Tables (CSV, Markdown) and plots of one dataset from all its evaluated chunks -> results/<dataset>/."""
    input:
        report_inputs,
    output:
        md=f"{RESULTS}/{{dataset}}/metrics.md",
        csv=f"{RESULTS}/{{dataset}}/metrics.csv",
    log:
        f"{LOGS}/{{dataset}}/report.log",
    benchmark:
        f"{BENCH}/{{dataset}}/report.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    conda:
        ENV
    shell:
        'slahmr report {input:q} "$(dirname "$(dirname {output.md:q})")" 2> {log:q}'

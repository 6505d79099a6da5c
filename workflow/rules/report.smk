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


rule tracking:
    """The tracking table of a dataset whose tracks come from the open front end and which has
    ground-truth identities: ID switches, MOTA, IDF1 with camera-frame cues / + cameras / + cameras and alpha -> results/<dataset>/tracking.md."""
    input:
        unpack(tracking_inputs),
    output:
        f"{RESULTS}/{{dataset}}/tracking.md",
    params:
        spec=dataset_spec,
        step=tracking_params,
        sequences=tracking_args,
    log:
        f"{LOGS}/{{dataset}}/tracking.log",
    benchmark:
        f"{BENCH}/{{dataset}}/tracking.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    conda:
        ENV
    shell:
        "slahmr tracking --dataset-spec {params.spec:q} {params.sequences} --params {params.step:q} --out {output:q} > {log:q} 2>&1"

rule evaluate:
    """Metrics of every phase of one chunk against its ground truth -> evaluate.h5."""
    input:
        unpack(evaluate_inputs),
    output:
        f"{WORK}/{{dataset}}/{{seq}}/{{chunk}}/evaluate.h5",
    params:
        spec=dataset_spec,
        step=evaluate_params,
        body=body_section,
        stages=stage_args,
    log:
        f"{LOGS}/{{dataset}}/{{seq}}/{{chunk}}/evaluate.log",
    benchmark:
        f"{BENCH}/{{dataset}}/{{seq}}/{{chunk}}/evaluate.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    conda:
        ENV
    shell:
        "slahmr evaluate --dataset-spec {params.spec:q} --seq {wildcards.seq} --chunk {wildcards.chunk} "
        "--frames {input.frames:q} --keypoints {input.keypoints:q} {params.stages} --out {output:q} "
        "--params {params.step:q} --body {params.body:q} 2> {log:q}"


rule export:
    """world_results.npz per phase, BVH per person and the overlay video of one chunk -> results/."""
    input:
        unpack(export_inputs),
    output:
        main=f"{RESULTS}/{{dataset}}/{{seq}}/{{chunk}}/world_results_{LAST_STAGE}.npz",
        video=f"{RESULTS}/{{dataset}}/{{seq}}/{{chunk}}/overlay.mp4",
    params:
        body=body_section,
        stages=stage_args,
    log:
        f"{LOGS}/{{dataset}}/{{seq}}/{{chunk}}/export.log",
    benchmark:
        f"{BENCH}/{{dataset}}/{{seq}}/{{chunk}}/export.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    conda:
        ENV
    shell:
        'slahmr export --frames {input.frames:q} {params.stages} --out-dir "$(dirname {output.main:q})" '
        "--body {params.body:q} 2> {log:q}"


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
        'slahmr report {input:q} --out "$(dirname "$(dirname {output.md:q})")" 2> {log:q}'

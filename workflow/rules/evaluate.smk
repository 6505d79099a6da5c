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
        "slahmr evaluate {input.frames:q} {input.keypoints:q} {input.stage1:q} {output:q} {params.stages} "
        "--dataset-spec {params.spec:q} --seq {wildcards.seq:q} --chunk {wildcards.chunk:q} "
        "--params {params.step:q} --body {params.body:q} 2> {log:q}"

rule keypoints:
    """2D keypoints (COCO-17) per track and frame of one sequence -> keypoints.h5."""
    input:
        unpack(keypoints_inputs),
    output:
        f"{WORK}/{{dataset}}/{{seq}}/keypoints.h5",
    params:
        step=keypoints_params,
    log:
        f"{LOGS}/{{dataset}}/{{seq}}/keypoints.log",
    benchmark:
        f"{BENCH}/{{dataset}}/{{seq}}/keypoints.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    conda:
        ENV
    shell:
        "slahmr keypoints {input.tracks:q} {input.frames:q} {output:q} --params {params.step:q} 2> {log:q}"

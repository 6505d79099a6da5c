rule stitch:
    """The windows of a long sequence (config `windows`) joined into one world, scale and floor -> stitch.h5, and its
    exports (world_results npz, BVH, camera.glb) -> results/<dataset>/<seq>/stitched/ (docs/long_videos.md)."""
    input:
        frames=f"{WORK}/{{dataset}}/{{seq}}/frames.h5",
        windows=stitch_inputs,
    output:
        main=f"{WORK}/{{dataset}}/{{seq}}/stitch.h5",
        export=f"{RESULTS}/{{dataset}}/{{seq}}/stitched/world_results_{LAST_STAGE}.npz",
        camera=f"{RESULTS}/{{dataset}}/{{seq}}/stitched/camera.glb",
    params:
        windows=stitch_window_args,
        stage=LAST_STAGE,
        align=config["windows"]["align"],
        body=body_section,
    log:
        f"{LOGS}/{{dataset}}/{{seq}}/stitch.log",
    benchmark:
        f"{BENCH}/{{dataset}}/{{seq}}/stitch.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    conda:
        ENV
    shell:
        "slahmr stitch --frames {input.frames:q} {params.windows} --stage {params.stage} --align {params.align} "
        '--out {output.main:q} --export-dir "$(dirname {output.export:q})" --body {params.body:q} 2> {log:q}'


rule stitch_evaluate:
    """A stitched long sequence's metrics over all its frames against its ground truth -> stitch_evaluate.h5 (a table
    of its own in the report)."""
    input:
        stitch=f"{WORK}/{{dataset}}/{{seq}}/stitch.h5",
        frames=f"{WORK}/{{dataset}}/{{seq}}/frames.h5",
        keypoints=f"{WORK}/{{dataset}}/{{seq}}/keypoints.h5",
        gt=stitch_ground_truth,
    output:
        f"{WORK}/{{dataset}}/{{seq}}/stitch_evaluate.h5",
    params:
        spec=dataset_spec,
        step=evaluate_params,
        body=body_section,
    log:
        f"{LOGS}/{{dataset}}/{{seq}}/stitch_evaluate.log",
    benchmark:
        f"{BENCH}/{{dataset}}/{{seq}}/stitch_evaluate.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    conda:
        ENV
    shell:
        "slahmr stitch-evaluate {input.stitch:q} {input.frames:q} {input.keypoints:q} {output:q} --dataset-spec {params.spec:q} "
        "--seq {wildcards.seq:q} --params {params.step:q} --body {params.body:q} 2> {log:q}"

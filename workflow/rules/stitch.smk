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

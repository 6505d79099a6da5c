rule cameras:
    """Relative cameras of one chunk: SfM on keyframes with people masked (track boxes, or the front
    end's per-person masks), or an import -> cameras.h5.

    COLMAP works in a temporary folder beside cameras.h5, removed unless steps.cameras.keep_work."""
    input:
        unpack(cameras_inputs),
    output:
        f"{WORK}/{{dataset}}/{{seq}}/{{chunk}}/cameras.h5",
    params:
        step=cameras_params,
        tracks=cameras_tracks_arg,
    log:
        f"{LOGS}/{{dataset}}/{{seq}}/{{chunk}}/cameras.log",
    benchmark:
        f"{BENCH}/{{dataset}}/{{seq}}/{{chunk}}/cameras.tsv"
    threads: cameras_threads
    resources:
        mem_mb=4000,
        runtime=30,
    conda:
        ENV
    shell:
        "slahmr cameras {input.frames:q} {output:q} {params.tracks} --chunk {wildcards.chunk} "
        "--params {params.step:q} 2> {log:q}"

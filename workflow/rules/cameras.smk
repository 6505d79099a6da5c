rule cameras:
    """Relative cameras of one chunk: SfM on keyframes with people masked, or an import -> cameras.h5."""
    input:
        unpack(cameras_inputs),
    output:
        h5=f"{WORK}/{{dataset}}/{{seq}}/{{chunk}}/cameras.h5",
        colmap=temp(directory(f"{WORK}/{{dataset}}/{{seq}}/{{chunk}}/colmap")),
    params:
        step=cameras_params,
        tracks=cameras_tracks_arg,
    log:
        f"{LOGS}/{{dataset}}/{{seq}}/{{chunk}}/cameras.log",
    benchmark:
        f"{BENCH}/{{dataset}}/{{seq}}/{{chunk}}/cameras.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    conda:
        ENV
    shell:
        "slahmr cameras {input.frames:q} {output.h5:q} {params.tracks} --chunk {wildcards.chunk} "
        "--params {params.step:q} --work-dir {output.colmap:q} 2> {log:q}"

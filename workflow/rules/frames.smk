rule frames:
    """Extract the frames of one sequence (video or image folder) -> frames.h5 + frames/."""
    input:
        unpack(frames_inputs),
    output:
        h5=f"{WORK}/{{dataset}}/{{seq}}/frames.h5",
        frames=directory(f"{WORK}/{{dataset}}/{{seq}}/frames"),
    params:
        step=frames_params,
    log:
        f"{LOGS}/{{dataset}}/{{seq}}/frames.log",
    benchmark:
        f"{BENCH}/{{dataset}}/{{seq}}/frames.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    conda:
        ENV
    shell:
        "slahmr frames {input.source:q} {output.h5:q} --frames-dir {output.frames:q} --params {params.step:q} 2> {log:q}"

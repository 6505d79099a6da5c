rule tracks:
    """Import the tracker output of one sequence (PHALP/4D-Humans pkl or track_preds JSON) -> tracks.h5."""
    input:
        unpack(tracks_inputs),
    output:
        f"{WORK}/{{dataset}}/{{seq}}/tracks.h5",
    params:
        step=tracks_params,
    log:
        f"{LOGS}/{{dataset}}/{{seq}}/tracks.log",
    benchmark:
        f"{BENCH}/{{dataset}}/{{seq}}/tracks.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    conda:
        ENV
    shell:
        "slahmr tracks {input.frames:q} {input.source:q} {output:q} --params {params.step:q} 2> {log:q}"

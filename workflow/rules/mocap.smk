rule mocap_import:
    """Retarget one motion-capture source set (BVH folder/file or AMASS .npz) -> a clip store."""
    input:
        mocap_source,
    output:
        f"{MOCAP_DIR}/{{source}}.h5",
    params:
        step=mocap_params,
        body=mocap_body,
    log:
        f"{LOGS}/mocap/{{source}}.log",
    benchmark:
        f"{BENCH}/mocap/{{source}}.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=120,
    conda:
        ENV
    shell:
        "slahmr mocap import {input:q} {output:q} --params {params.step:q} --body {params.body:q} --threads {threads} > {log:q} 2>&1"


rule mocap_all:
    """Every clip store of config `mocap.sources` (not part of the default run)."""
    input:
        expand(f"{MOCAP_DIR}/{{source}}.h5", source=sorted(MOCAP_SOURCES)),

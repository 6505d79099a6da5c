rule export:
    """world_results.npz per phase, BVH per person, the camera (camera.glb) and the overlay video of one chunk -> results/."""
    input:
        unpack(export_inputs),
    output:
        main=f"{RESULTS}/{{dataset}}/{{seq}}/{{chunk}}/world_results_{LAST_STAGE}.npz",
        camera=f"{RESULTS}/{{dataset}}/{{seq}}/{{chunk}}/camera.glb",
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
        'slahmr export {input.frames:q} {input.stage1:q} "$(dirname {output.main:q})" {params.stages} '
        "--body {params.body:q} --outputs npz bvh camera video 2> {log:q}"


rule export_glb:
    """The people of one chunk as animated body-model meshes with the camera -> scene.glb (not a default target: ask for the file)."""
    input:
        unpack(export_inputs),
    output:
        f"{RESULTS}/{{dataset}}/{{seq}}/{{chunk}}/scene.glb",
    params:
        body=body_section,
        stages=stage_args,
    log:
        f"{LOGS}/{{dataset}}/{{seq}}/{{chunk}}/export_glb.log",
    benchmark:
        f"{BENCH}/{{dataset}}/{{seq}}/{{chunk}}/export_glb.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=10,
    conda:
        ENV
    shell:
        'slahmr export {input.frames:q} {input.stage1:q} "$(dirname {output:q})" {params.stages} '
        "--body {params.body:q} --outputs glb 2> {log:q}"

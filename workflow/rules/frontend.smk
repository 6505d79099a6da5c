# The open CPU front end, for sequences whose tracks are not imported (steps.tracks.source: detect,
# or auto with no tracker output; docs/frontend.md):
#   frames.h5 -> detect -> detections.h5 -> (people masks) cameras -> associate -> tracks.h5 + keypoints.h5
# The tracks and keypoints rules write the same files for imported tracks; each pair's input
# functions leave the other rule unscheduled for a sequence (slahmr.pipeline.Plan.unscheduled).


rule detect:
    """People in every frame of one sequence (BlazePose detector, tiles, landmarker, masks) -> detections.h5."""
    input:
        frames=f"{WORK}/{{dataset}}/{{seq}}/frames.h5",
    output:
        f"{WORK}/{{dataset}}/{{seq}}/detections.h5",
    params:
        step=detect_params,
    log:
        f"{LOGS}/{{dataset}}/{{seq}}/detect.log",
    benchmark:
        f"{BENCH}/{{dataset}}/{{seq}}/detect.tsv"
    threads: detect_threads
    resources:
        mem_mb=2000,
        runtime=60,
    conda:
        ENV
    shell:
        "slahmr detect {input.frames:q} {output:q} --params {params.step:q} 2> {log:q}"


rule associate:
    """Per-frame people -> tracks (overlap, keypoints, world location from the cameras) with initial bodies -> tracks.h5 + keypoints.h5."""
    input:
        unpack(associate_inputs),
    output:
        tracks=f"{WORK}/{{dataset}}/{{seq}}/tracks.h5",
        keypoints=f"{WORK}/{{dataset}}/{{seq}}/keypoints.h5",
    params:
        step=associate_params,
        cameras=associate_cameras_arg,
        alpha=associate_alpha,
        bodies=associate_bodies_arg,
        body=body_section,
    log:
        f"{LOGS}/{{dataset}}/{{seq}}/associate.log",
    benchmark:
        f"{BENCH}/{{dataset}}/{{seq}}/associate.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    conda:
        ENV
    shell:
        "slahmr associate {input.frames:q} {input.detections:q} {output.tracks:q} {output.keypoints:q} {params.cameras} "
        "--alpha {params.alpha} {params.bodies} --params {params.step:q} --body {params.body:q} 2> {log:q}"

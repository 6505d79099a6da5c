rule stage1:
    """Stage 1 (root fit) of one chunk: world initialisation, root orientation and translation -> stage1.h5."""
    input:
        unpack(stage1_inputs),
    output:
        f"{WORK}/{{dataset}}/{{seq}}/{{chunk}}/stage1.h5",
    params:
        fit=fit_params,
        body=body_section,
        priors=priors_section,
        seed=config["seed"],
    log:
        f"{LOGS}/{{dataset}}/{{seq}}/{{chunk}}/stage1.log",
    benchmark:
        f"{BENCH}/{{dataset}}/{{seq}}/{{chunk}}/stage1.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    conda:
        ENV
    shell:
        "slahmr fit --stage 1 --frames {input.frames:q} --tracks {input.tracks:q} --keypoints {input.keypoints:q} "
        "--cameras {input.cameras:q} --out {output:q} --params {params.fit:q} --body {params.body:q} "
        "--priors {params.priors:q} --seed {params.seed} 2> {log:q}"


rule stage2:
    """Stage 2 (smooth fit) of one chunk: pose, shape and camera scale -> stage2.h5."""
    input:
        unpack(stage2_inputs),
    output:
        f"{WORK}/{{dataset}}/{{seq}}/{{chunk}}/stage2.h5",
    params:
        fit=fit_params,
        body=body_section,
        priors=priors_section,
        seed=config["seed"],
    log:
        f"{LOGS}/{{dataset}}/{{seq}}/{{chunk}}/stage2.log",
    benchmark:
        f"{BENCH}/{{dataset}}/{{seq}}/{{chunk}}/stage2.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    conda:
        ENV
    shell:
        "slahmr fit --stage 2 --frames {input.frames:q} --tracks {input.tracks:q} --keypoints {input.keypoints:q} "
        "--cameras {input.cameras:q} --init {input.init:q} --out {output:q} --params {params.fit:q} "
        "--body {params.body:q} --priors {params.priors:q} --seed {params.seed} 2> {log:q}"


rule stage3:
    """Stage 3 (motion prior) of one chunk: HuMoR rollout, floors, contacts -> stage3.h5 (falls back to stage 2, flagged)."""
    input:
        unpack(stage3_inputs),
    output:
        f"{WORK}/{{dataset}}/{{seq}}/{{chunk}}/stage3.h5",
    params:
        fit=fit_params,
        body=body_section,
        priors=priors_section,
        seed=config["seed"],
    log:
        f"{LOGS}/{{dataset}}/{{seq}}/{{chunk}}/stage3.log",
    benchmark:
        f"{BENCH}/{{dataset}}/{{seq}}/{{chunk}}/stage3.tsv"
    threads: 1
    resources:
        mem_mb=6000,
        runtime=120,
    conda:
        ENV
    shell:
        "slahmr fit --stage 3 --frames {input.frames:q} --tracks {input.tracks:q} --keypoints {input.keypoints:q} "
        "--cameras {input.cameras:q} --init {input.init:q} --out {output:q} --params {params.fit:q} "
        "--body {params.body:q} --priors {params.priors:q} --seed {params.seed} 2> {log:q}"

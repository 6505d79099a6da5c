# The fitting stages of one chunk: one definition, one rule per stage (stage1, stage2, stage3),
# so `--forcerun stage3` and `--until stage2` name a stage. Each stage starts from the previous one.
#   stage1: root fit (world initialisation, root orientation and translation);
#   stage2: smooth fit (pose, shape and the camera scale);
#   stage3: motion prior (HuMoR rollout, floors, contacts; falls back to stage 2, flagged).
FIT_RESOURCES = {1: dict(mem_mb=4000, runtime=30), 2: dict(mem_mb=4000, runtime=60), 3: dict(mem_mb=6000, runtime=120)}
# Snakemake runs a rule's shell expression when the job runs, after this loop has ended: the
# command must not read the loop variable, so the stage and the --init argument are params.

for _stage in FIT_STAGES:

    rule:
        """A fitting stage of one chunk (stage1: root fit, stage2: smooth fit, stage3: motion prior) -> stage<n>.h5."""
        name:
            f"stage{_stage}"
        input:
            unpack(stage_inputs(_stage)),
        output:
            f"{WORK}/{{dataset}}/{{seq}}/{{chunk}}/stage{_stage}.h5",
        params:
            stage=_stage,
            init=fit_init_args,
            fit=fit_params,
            body=body_section,
            priors=priors_section,
            seed=config["seed"],
        log:
            f"{LOGS}/{{dataset}}/{{seq}}/{{chunk}}/stage{_stage}.log",
        benchmark:
            f"{BENCH}/{{dataset}}/{{seq}}/{{chunk}}/stage{_stage}.tsv"
        threads: fit_threads
        resources:
            mem_mb=FIT_RESOURCES[_stage]["mem_mb"],
            runtime=FIT_RESOURCES[_stage]["runtime"],
        conda:
            ENV
        shell:
            "slahmr fit {input.frames:q} {input.tracks:q} {input.keypoints:q} {input.cameras:q} {output:q} --stage {params.stage} "
            "{params.init} --params {params.fit:q} --body {params.body:q} --priors {params.priors:q} --seed {params.seed} "
            "--threads {threads} 2> {log:q}"

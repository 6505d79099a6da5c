# The fitting stages of one chunk: one definition, one rule per stage (stage1, stage2, stage3),
# so `--forcerun stage3` and `--until stage2` name a stage. Each stage starts from the previous one.
#   stage1: root fit (world initialisation, root orientation and translation);
#   stage2: smooth fit (pose, shape and the camera scale);
#   stage3: motion prior (HuMoR rollout, floors, contacts; falls back to stage 2, flagged).
FIT_RESOURCES = {1: dict(mem_mb=4000, runtime=30), 2: dict(mem_mb=4000, runtime=60), 3: dict(mem_mb=6000, runtime=120)}
# One command for every stage: the stage and its --init come from params, fixed when each rule is
# defined (a shell directive's Python expression is evaluated when the job runs, after the loop:
# a loop variable in it would be the last stage's for every rule).
FIT_SHELL = (
    "slahmr fit --stage {params.stage} --frames {input.frames:q} --tracks {input.tracks:q} --keypoints {input.keypoints:q} "
    "--cameras {input.cameras:q} {params.init} --out {output:q} --params {params.fit:q} --body {params.body:q} "
    "--priors {params.priors:q} --seed {params.seed} 2> {log:q}"
)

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
            init=optional_input_arg("init"),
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
            FIT_SHELL

# Generated datasets (type synth): one rule per dataset, one job per sequence, writing the
# sequence's generic-layout folder (frames/, track_preds/, shot_idcs.json, gt.npz, cameras_gt.npz,
# meta.json) that the frames, tracks, keypoints and evaluate rules read. Datasets sharing a root
# share one rule (Plan.generated_roots).
for _root, _ds in PLAN.generated_roots().items():

    rule:
        name:
            synth_rule_name(_ds)
        output:
            frames=directory(f"{_root}/{{seq}}/frames"),
            track_preds=directory(f"{_root}/{{seq}}/track_preds"),
            shots=f"{_root}/{{seq}}/shot_idcs.json",
            gt=f"{_root}/{{seq}}/gt.npz",
            cameras=f"{_root}/{{seq}}/cameras_gt.npz",
            meta=f"{_root}/{{seq}}/meta.json",
        params:
            spec=synth_spec(_ds),
            out=lambda wildcards, output: os.path.dirname(output.gt),
        log:
            f"{LOGS}/{_ds}/{{seq}}/synth.log",
        benchmark:
            f"{BENCH}/{_ds}/{{seq}}/synth.tsv"
        threads: 1
        resources:
            mem_mb=3000,
            runtime=30,
        conda:
            ENV
        shell:
            "slahmr synth generate {params.out:q} --spec {params.spec:q} --overwrite 2> {log:q}"

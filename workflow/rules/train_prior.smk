rule train_prior:
    """The open motion prior, initial-state GMM and pose GMM from the mocap clip stores (offline target)."""
    input:
        stores=train_prior_stores,
    output:
        motion=f"{PRIORS_DIR}/motion_prior.pt",
        init_gmm=f"{PRIORS_DIR}/init_state_gmm.npz",
        pose=f"{PRIORS_DIR}/pose_gmm.npz",
        curve=f"{PRIORS_DIR}/training_curve.png",
        record=f"{PRIORS_DIR}/training.json",
    params:
        step=train_prior_params,
        seed=config["seed"],
    log:
        f"{LOGS}/train_prior.log",
    benchmark:
        f"{BENCH}/train_prior.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=120,
    conda:
        ENV
    shell:
        "slahmr train-prior {input.stores:q} $(dirname {output.motion:q}) --params {params.step:q} --seed {params.seed} --threads {threads} > {log:q} 2>&1"

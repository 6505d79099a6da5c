# Shared set-up: config validation, the plan, wildcard constraints and input functions.
from snakemake.utils import validate

from slahmr.pipeline import Plan


validate(config, schema="../schemas/config.schema.yaml")

PLAN = Plan(config)
WORK = str(PLAN.work_dir)
LOGS = f"{WORK}/logs"
BENCH = f"{WORK}/benchmarks"
ENV = "../../envs/slahmr.yaml"


def final_targets():
    """Targets of the default run: keypoints.h5 per sequence with tracker output, else frames.h5."""
    return PLAN.final_targets()


def frames_source(wildcards):
    return PLAN.frame_source(wildcards.dataset, wildcards.seq)


def frames_params(wildcards):
    return PLAN.params_json("frames", wildcards.dataset, wildcards.seq)


def tracks_inputs(wildcards):
    return PLAN.tracks_inputs(wildcards.dataset, wildcards.seq)


def tracks_params(wildcards):
    return PLAN.params_json("tracks", wildcards.dataset, wildcards.seq)


def keypoints_inputs(wildcards):
    return PLAN.keypoints_inputs(wildcards.dataset, wildcards.seq)


def keypoints_params(wildcards):
    return PLAN.params_json("keypoints", wildcards.dataset, wildcards.seq)
# ---- motion capture clip stores (offline: `snakemake mocap_all`) ----
MOCAP_SOURCES = config["mocap"]["sources"]
MOCAP_DIR = config["mocap"]["store_dir"] or f"{WORK}/mocap"


def mocap_source(wildcards):
    return MOCAP_SOURCES[wildcards.source]


def mocap_params(wildcards):
    return PLAN.global_params_json("mocap")


def mocap_body(wildcards):
    return PLAN.section_json("body")


# ---- the open priors (offline: `snakemake train_prior`) ----
PRIORS_DIR = f"{WORK}/priors"


def train_prior_stores(wildcards):
    """The clip stores of `mocap_all`; the target needs `mocap.sources` in the config."""
    if not MOCAP_SOURCES:
        raise ValueError("train_prior trains on the clip stores of mocap.sources; the config has none (docs/priors.md)")
    return [f"{MOCAP_DIR}/{name}.h5" for name in sorted(MOCAP_SOURCES)]


def train_prior_params(wildcards):
    return PLAN.global_params_json("train_prior")

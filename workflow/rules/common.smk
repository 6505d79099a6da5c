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

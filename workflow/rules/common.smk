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
    """Targets of the default run: the last implemented step for every sequence of every dataset."""
    return PLAN.targets("frames")


def frames_source(wildcards):
    return PLAN.frame_source(wildcards.dataset, wildcards.seq)


def frames_params(wildcards):
    return PLAN.params_json("frames", wildcards.dataset, wildcards.seq)


# ---- motion capture clip stores (offline: `snakemake mocap_all`) ----
MOCAP_SOURCES = config["mocap"]["sources"]
MOCAP_DIR = config["mocap"]["store_dir"] or f"{WORK}/mocap"


def mocap_source(wildcards):
    return MOCAP_SOURCES[wildcards.source]


def mocap_params(wildcards):
    return PLAN.global_params_json("mocap")


def mocap_body(wildcards):
    return PLAN.section_json("body")

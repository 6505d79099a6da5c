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
    return PLAN.targets("cameras")


def has_rule(name):
    """Whether the workflow defines a rule of that name (steps merged from other branches)."""
    return any(r.name == name for r in workflow.rules)


def frames_source(wildcards):
    return PLAN.frame_source(wildcards.dataset, wildcards.seq)


def frames_params(wildcards):
    return PLAN.params_json("frames", wildcards.dataset, wildcards.seq)


def cameras_inputs(wildcards):
    """frames.h5, plus tracks.h5 (person masks, shots) once the workflow has a tracks rule."""
    d, s = wildcards.dataset, wildcards.seq
    inputs = {"frames": PLAN.artifact("frames", d, s)}
    if has_rule("tracks"):
        inputs["tracks"] = PLAN.artifact("tracks", d, s, wildcards.chunk)
    return inputs


def cameras_params(wildcards):
    return PLAN.params_json("cameras", wildcards.dataset, wildcards.seq, wildcards.chunk)


def cameras_tracks_arg(wildcards, input):
    return f"--tracks '{input.tracks}'" if "tracks" in input.keys() else ""

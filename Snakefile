# slahmr: people and camera trajectories in one world frame, from monocular video.
#
# This file is a table of contents. Each rule file holds one step; all logic lives in the
# `slahmr` package (one module per step), and `workflow/rules/common.smk` asks
# `slahmr.pipeline.Plan` for sequences, chunks, paths and parameters.
#
# Layout:  {work_dir}/{dataset}/{seq}/frames.h5 (+ frames/), tracks.h5, keypoints.h5
#          {work_dir}/{dataset}/{seq}/{chunk}/<step>.h5   {work_dir}/{dataset}/{seq}/stitch.h5 (long videos)
#          {work_dir}/logs/...  {work_dir}/benchmarks/...   {results_dir}/{dataset}/...

from snakemake.utils import min_version

min_version("9.0")


configfile: "config.yaml"


include: "workflow/rules/common.smk"


wildcard_constraints:
    dataset=r"[A-Za-z0-9_.-]+",
    seq=r"[A-Za-z0-9_.+-]+",
    chunk=r"all|[0-9]+-[0-9]+|shot-[0-9]+",


include: "workflow/rules/synth.smk"
include: "workflow/rules/frames.smk"
include: "workflow/rules/tracks.smk"
include: "workflow/rules/keypoints.smk"
include: "workflow/rules/frontend.smk"
include: "workflow/rules/mocap.smk"
include: "workflow/rules/cameras.smk"
include: "workflow/rules/fit.smk"
include: "workflow/rules/stitch.smk"
include: "workflow/rules/evaluate.smk"
include: "workflow/rules/export.smk"
include: "workflow/rules/report.smk"
include: "workflow/rules/train_prior.smk"


rule all:
    input:
        final_targets(),
    default_target: True

# Shared set-up: config validation, the plan, wildcard constraints and input functions.
import os
import re
import shlex

from snakemake.exceptions import WorkflowError

from slahmr import SlahmrError, failures
from slahmr._util import canonical_json
from slahmr.pipeline import FIT_STAGES, Plan
from slahmr.runlock import release_stale_locks
from slahmr.safe_pickle import TRUST_ENV


if workflow.is_main_process and getattr(workflow.execution_settings, "lock", True):
    release_stale_locks(os.getcwd())  # a killed run's Snakemake locks (slahmr.runlock)

try:  # validates against src/slahmr/schemas/config.schema.yaml: one line per error, not a schema dump
    PLAN = Plan(config)
except SlahmrError as e:
    raise WorkflowError(str(e)) from None
config.update(PLAN.config)  # defaults filled
if config["trust_pickles"]:
    os.environ[TRUST_ENV] = "1"  # the jobs' opt-in to full unpickling (slahmr.safe_pickle)
WORK = str(PLAN.work_dir)


# results/<dataset>/failures.csv after every run; a failed run still builds each report from the
# chunks that were evaluated (slahmr.failures)
onstart:
    failures.clear(PLAN)


onsuccess:
    failures.record_run(PLAN, failed=False)


onerror:
    failures.record_run(PLAN, failed=True)


LOGS = f"{WORK}/logs"
BENCH = f"{WORK}/benchmarks"
ENV = "../../envs/slahmr.yaml"
# what envs/slahmr.yaml installs (its copy lives in .snakemake/conda/); set here, not read, so
# no envvars: directive (the linter takes os.environ[...] for a read)
os.environ.update(SLAHMR_ROOT=workflow.basedir)


def synth_rule_name(dataset):
    """The generator's name for one synth dataset: synth_<dataset>, other characters as _."""
    name = re.sub(r"\W", "_", dataset)
    return f"synth_{name}"


def synth_spec(dataset):
    """Params function: the sequence spec JSON of one generated sequence."""
    return lambda wildcards: PLAN.generator_spec_json(dataset, wildcards.seq)


def final_targets():
    """Targets of the default run: see slahmr.pipeline.Plan.final_targets."""
    return PLAN.final_targets()


def frames_inputs(wildcards):
    """The frame source, and the files of an image folder (an edited image reruns the step)."""
    return PLAN.frames_inputs(wildcards.dataset, wildcards.seq)


def frames_params(wildcards):
    return PLAN.params_json("frames", wildcards.dataset, wildcards.seq)


def tracks_inputs(wildcards):
    """frames.h5, the tracker output and its files (a track_preds JSON edited in place reruns the step)."""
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


def cameras_inputs(wildcards):
    """frames.h5, plus the people to mask: tracks.h5 (boxes, shots) or the front end's detections.h5 (masks)."""
    return PLAN.cameras_inputs(wildcards.dataset, wildcards.seq)


def cameras_params(wildcards):
    return PLAN.params_json("cameras", wildcards.dataset, wildcards.seq, wildcards.chunk)


def cameras_threads(wildcards):
    """steps.cameras.threads of the dataset: COLMAP's threads are the job's threads."""
    return PLAN.params("cameras", wildcards.dataset)["threads"]


def optional_input_arg(name):
    """Params function: ``--<name> <path>`` (shell-quoted) when the rule has input ``name``, else ""."""
    return lambda wildcards, input: f"--{name} {shlex.quote(input[name])}" if name in input.keys() else ""


def cameras_tracks_arg(wildcards, input):
    """``--tracks <path>`` (imported tracks) or ``--detections <path>`` (the front end): the people SfM masks."""
    return optional_input_arg("tracks")(wildcards, input) or optional_input_arg("detections")(wildcards, input)


# ---- the open front end (steps.tracks.source: detect, or auto without a tracker output) ----
def detect_params(wildcards):
    return PLAN.params_json("detect", wildcards.dataset)


def detect_threads(wildcards):
    """steps.detect.threads of the dataset: the TFLite interpreters' threads are the job's threads."""
    return PLAN.params("detect", wildcards.dataset)["threads"]


def associate_inputs(wildcards):
    """frames.h5, detections.h5 and the cameras of chunk all (world cues); unscheduled for imported tracks."""
    return PLAN.associate_inputs(wildcards.dataset, wildcards.seq)


def associate_params(wildcards):
    return canonical_json(PLAN.associate_params(wildcards.dataset, wildcards.seq))


def associate_alpha(wildcards):
    return PLAN.params("associate", wildcards.dataset)["alpha"]


def associate_bodies_arg(wildcards):
    return "" if PLAN.params("associate", wildcards.dataset)["bodies"] else "--no-bodies"


associate_cameras_arg = optional_input_arg("cameras")


# ---- fits, evaluation, exports and report ----
RESULTS = str(PLAN.results_dir)
LAST_STAGE = f"stage{FIT_STAGES[-1]}"


def stage_inputs(stage):
    """Input function of the stage ``stage`` fit: frames, tracks, keypoints, cameras (+ the previous stage as init)."""
    return lambda wildcards: PLAN.stage_inputs(wildcards.dataset, wildcards.seq, wildcards.chunk, stage)


def fit_threads(wildcards):
    """The fit rule's threads: ``steps.fit.threads`` of the dataset, the torch threads the fit sets
    from its ``--params`` (Snakemake lowers a rule's threads to --cores: keep --cores >= it)."""
    return PLAN.params("fit", wildcards.dataset)["threads"]


def fit_params(wildcards):
    return PLAN.params_json("fit", wildcards.dataset)


def body_section(wildcards):
    return PLAN.section_json("body")


def priors_section(wildcards):
    return PLAN.section_json("priors")


def dataset_spec(wildcards):
    return PLAN.dataset_spec_json(wildcards.dataset)


def evaluate_params(wildcards):
    return PLAN.params_json("evaluate", wildcards.dataset)


def stage_args(wildcards):
    """``--stage2 <path> --stage3 ...`` of the chunk's later stage artifacts, shell-quoted (stage 1's is an input of its own)."""
    arts = PLAN.stage_artifacts(wildcards.dataset, wildcards.seq, wildcards.chunk)
    return " ".join(f"--{k} {shlex.quote(v)}" for k, v in arts.items() if k != "stage1")


def evaluate_inputs(wildcards):
    d, s, c = wildcards.dataset, wildcards.seq, wildcards.chunk
    out = {"frames": PLAN.artifact("frames", d, s), "keypoints": PLAN.artifact("keypoints", d, s)}
    out.update(PLAN.stage_artifacts(d, s, c))
    out["gt"] = PLAN.ground_truth_files(d, s)
    return out


def export_inputs(wildcards):
    out = {"frames": PLAN.artifact("frames", wildcards.dataset, wildcards.seq)}
    out.update(PLAN.stage_artifacts(wildcards.dataset, wildcards.seq, wildcards.chunk))
    return out


def fit_init_args(wildcards, input):
    """A fit's ``--init <path>`` (stages 2 and 3), and ``--allow-empty`` for a window of a long sequence: a window
    without people is fitted as its cameras alone (docs/long_videos.md). One params value, unchanged for other chunks."""
    empty = " --allow-empty" if wildcards.chunk in PLAN.windows(wildcards.dataset, wildcards.seq) else ""
    return (optional_input_arg("init")(wildcards, input) + empty).strip()


def stitch_inputs(wildcards):
    """The last stage's artifact of every window of a long sequence (slahmr.pipeline.Plan.stitch_windows)."""
    return list(PLAN.stitch_windows(wildcards.dataset, wildcards.seq).values())


def stitch_ground_truth(wildcards):
    """The ground-truth files of a stitched sequence (inputs of its evaluation)."""
    return PLAN.ground_truth_files(wildcards.dataset, wildcards.seq)


def stitch_window_args(wildcards):
    """``--window <chunk>=<path> ...`` of the windows, shell-quoted."""
    wins = PLAN.stitch_windows(wildcards.dataset, wildcards.seq)
    return " ".join(f"--window {shlex.quote(f'{c}={p}')}" for c, p in wins.items())


def report_inputs(wildcards):
    return PLAN.report_inputs(wildcards.dataset)


def tracking_inputs(wildcards):
    return PLAN.tracking_inputs(wildcards.dataset)


def tracking_args(wildcards):
    return PLAN.tracking_args(wildcards.dataset)


def tracking_params(wildcards):
    return canonical_json(PLAN.association_params(wildcards.dataset))


# ---- the open priors (offline: `snakemake train_prior`) ----
PRIORS_DIR = f"{WORK}/priors"


def train_prior_stores(wildcards):
    """The clip stores of `mocap_all`; the target needs `mocap.sources` in the config."""
    if not MOCAP_SOURCES:
        raise ValueError("train_prior trains on the clip stores of mocap.sources; the config has none (docs/priors.md)")
    return [f"{MOCAP_DIR}/{name}.h5" for name in sorted(MOCAP_SOURCES)]


def train_prior_params(wildcards):
    return PLAN.global_params_json("train_prior")

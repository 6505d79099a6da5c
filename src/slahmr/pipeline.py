"""The plan behind the Snakefile: datasets, sequences, chunks, artifact paths and step parameters.

``workflow/rules/common.smk`` builds one :class:`Plan` from the validated config; every input
function and ``rule all`` ask it. Keeping this here (not in the ``.smk`` files) makes the DAG logic
importable and unit-testable without Snakemake.

Artifact layout under ``work_dir``::

    {work}/{dataset}/{seq}/frames.h5           + frames/   (per sequence)
    {work}/{dataset}/{seq}/tracks.h5, keypoints.h5          (per sequence)
    {work}/{dataset}/{seq}/detections.h5                    (per sequence, the open front end)
    {work}/{dataset}/{seq}/{chunk}/<step>.h5                (per chunk: "all", "0-100", "shot-0")
    {work}/{dataset}/{seq}/stitch.h5                        (a windowed sequence's windows joined)
    {work}/logs/{dataset}/{seq}/<step>.log    {work}/benchmarks/{dataset}/{seq}/<step>.tsv
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from . import ConfigError, InputError
from ._util import canonical_json
from .config import dataset_step_params, step_params, validate_config
from .datasets import Adapter, DataSource, Intrinsics, Sequence, get_adapter
from .datasets.base import window_chunk_names

PER_SEQUENCE_STEPS = ("frames", "detections", "tracks", "keypoints")
PER_CHUNK_STEPS = ("cameras", "stage1", "stage2", "stage3", "evaluate")
FIT_STAGES = (1, 2, 3)  # the stages the default run fits

log = logging.getLogger(__name__)


class Plan:
    def __init__(self, config: Mapping[str, Any]):
        self.config = validate_config(config)
        self.work_dir = Path(self.config["work_dir"])
        self.results_dir = Path(self.config["results_dir"])
        self.adapters: dict[str, Adapter] = {}
        for spec in self.config["datasets"]:
            if spec["name"] in self.adapters:
                raise ConfigError(f"dataset name {spec['name']!r} is used twice")
            if spec["name"] not in self.config["skip_datasets"]:
                self.adapters[spec["name"]] = get_adapter(spec)
        w = self.config["windows"]
        if w["size"] and not w["overlap"] < w["size"]:
            raise ConfigError(f"windows: overlap ({w['overlap']}) must be less than size ({w['size']}); size null or 0 turns windows off")
        self._unwindowed: set[tuple[str, str]] = set()  # sequences already warned about

    # ---- discovery ------------------------------------------------------------------------

    def datasets(self) -> list[str]:
        return list(self.adapters)

    def adapter(self, dataset: str) -> Adapter:
        try:
            return self.adapters[dataset]
        except KeyError:
            raise ConfigError(f"no dataset named {dataset!r}; configured: {self.datasets()}") from None

    def sequences(self, dataset: str) -> list[Sequence]:
        return self.adapter(dataset).sequences()

    def sequence(self, dataset: str, seq: str) -> Sequence:
        return self.adapter(dataset).sequence(seq)

    def chunks(self, dataset: str, seq: str) -> list[str]:
        """The sequence's chunks: the adapter's (shots of the tracker output), or, for a long sequence
        that is one chunk (``all`` or a single shot), its overlapping windows (:meth:`windows`);
        ``["all"]`` for tracks from the front end (it knows no shots, and its association uses the
        whole sequence's cameras: not windowed)."""
        if self.tracks_origin(dataset, seq) == "detect":
            return ["all"]
        a = self.adapter(dataset)
        return self.windows(dataset, seq) or a.chunks(a.sequence(seq))

    def windows(self, dataset: str, seq: str) -> list[str]:
        """The window chunks of a long sequence (``windows`` of the config; docs/long_videos.md):
        ``["0-300", "250-550", ...]``, or [] when the sequence is not windowed (windows off, it fits
        one window, the adapter chunks it itself, or its frame count is unknown before frames.h5)."""
        w = self.config["windows"]
        if not w["size"]:
            return []
        a = self.adapter(dataset)
        own = a.chunks(a.sequence(seq))
        if len(own) != 1 or not (own[0] == "all" or own[0].startswith("shot-")):
            return []  # chunked by the dataset (fixed chunks, several shots): those are the units
        n = self.planned_frames(dataset, seq)
        if n is None:
            if (dataset, seq) not in self._unwindowed:
                self._unwindowed.add((dataset, seq))
                log.warning("dataset %r, sequence %r: frame count unknown before frame extraction (a video, a resampled "
                            "fps or a time range): not cut into windows (docs/long_videos.md)", dataset, seq)
            return []
        names = window_chunk_names(n, w["size"], w["overlap"])
        return [] if names == ["all"] else names

    def planned_frames(self, dataset: str, seq: str) -> int | None:
        """The number of frames frames.h5 will hold, when the plan can know it: an image folder (or
        synth) sequence of known length whose frames step keeps every frame (``fps`` null or the
        sequence's, ``start``/``end`` null or indices); None otherwise."""
        s = self.sequence(dataset, seq)
        p = dataset_step_params(self.config, "frames", dataset)
        if s.n_frames is None or (p["fps"] is not None and (s.fps is None or float(p["fps"]) < float(s.fps))):
            return None
        if any(isinstance(p[k], str) for k in ("start", "end")):
            return None  # a time range
        start = int(p["start"] or 0)
        end = s.n_frames if p["end"] is None else min(int(p["end"]), s.n_frames)
        return max(0, end - start)

    def is_windowed(self, dataset: str, seq: str) -> bool:
        return bool(self.windows(dataset, seq))

    # ---- paths ----------------------------------------------------------------------------

    def artifact(self, step: str, dataset: str, seq: str, chunk: str | None = None) -> str:
        base = self.work_dir / dataset / seq
        if step in PER_SEQUENCE_STEPS:
            return str(base / f"{step}.h5")
        if chunk is None:
            raise ValueError(f"step {step!r} is per chunk; give the chunk")
        return str(base / chunk / f"{step}.h5")

    def targets(self, step: str) -> list[str]:
        """Artifacts of ``step`` for every sequence (and chunk) of every dataset."""
        out = []
        for ds in self.datasets():
            for s in self.sequences(ds):
                if step in PER_SEQUENCE_STEPS:
                    out.append(self.artifact(step, ds, s.name))
                else:
                    out += [self.artifact(step, ds, s.name, c) for c in self.chunks(ds, s.name)]
        return out

    def final_targets(self) -> list[str]:
        """The default run's targets, per dataset: the report (``results/<dataset>/metrics.md``) when
        sequences have ground truth, the tracking table (``tracking.md``) when front-end tracks have
        ground-truth identities, the exports of every chunk of every sequence with tracks (imported,
        or from the open front end: :meth:`tracks_origin`) and the stitch of every windowed one;
        frames.h5 of a sequence with ``steps.tracks.source: import`` and no tracker output."""
        out = []
        for ds in self.datasets():
            evaluated = False
            for s in self.sequences(ds):
                if self.tracks_origin(ds, s.name) is None:
                    out.append(self.artifact("frames", ds, s.name))
                    continue
                for c in self.chunks(ds, s.name):
                    out.append(self.export_marker(ds, s.name, c))
                    evaluated |= self.has_ground_truth(ds, s.name)
                if self.is_windowed(ds, s.name):
                    out += [self.stitch_target(ds, s.name), self.stitch_export_marker(ds, s.name)]
            if evaluated:
                out.append(self.report_target(ds))
            if self.tracking_sequences(ds):
                out.append(self.tracking_target(ds))
        return out

    def stitch_target(self, dataset: str, seq: str) -> str:
        """``{work}/{dataset}/{seq}/stitch.h5``: the windows of a long sequence joined (docs/long_videos.md)."""
        return str(self.work_dir / dataset / seq / "stitch.h5")

    def stitch_export_marker(self, dataset: str, seq: str) -> str:
        """The stitched sequence's main export, ``results/<dataset>/<seq>/stitched/world_results_stage3.npz``
        (beside it ``bvh/`` and ``camera.glb``; the stitch rule writes them with stitch.h5)."""
        return str(self.results_dir / dataset / seq / "stitched" / f"world_results_stage{FIT_STAGES[-1]}.npz")

    def stitch_evaluation(self, dataset: str, seq: str) -> str:
        """``{work}/{dataset}/{seq}/stitch_evaluate.h5``: the stitched sequence's metrics over all its frames."""
        return str(self.work_dir / dataset / seq / "stitch_evaluate.h5")

    def stitched_evaluations(self, dataset: str) -> list[str]:
        """stitch_evaluate.h5 of every windowed sequence with tracks and ground truth (the report's stitched table)."""
        return [self.stitch_evaluation(dataset, s.name) for s in self.sequences(dataset)
                if self.is_windowed(dataset, s.name) and self.tracks_origin(dataset, s.name) is not None
                and self.has_ground_truth(dataset, s.name)]  # fmt: skip

    def report_inputs(self, dataset: str) -> list[str]:
        """The report's evaluations: every evaluated chunk, then every stitched sequence."""
        return self.evaluated_chunks(dataset) + self.stitched_evaluations(dataset)

    def stitch_windows(self, dataset: str, seq: str) -> dict[str, str]:
        """The stitch rule's inputs: window chunk -> its last stage's artifact (in frame order)."""
        last = f"stage{FIT_STAGES[-1]}"
        return {c: self.artifact(last, dataset, seq, c) for c in self.windows(dataset, seq)}

    def export_dir(self, dataset: str, seq: str, chunk: str) -> str:
        return str(self.results_dir / dataset / seq / chunk)

    def export_marker(self, dataset: str, seq: str, chunk: str) -> str:
        """The export rule's main output (the last stage's world_results.npz)."""
        return str(Path(self.export_dir(dataset, seq, chunk)) / f"world_results_stage{FIT_STAGES[-1]}.npz")

    def report_target(self, dataset: str) -> str:
        return str(self.results_dir / dataset / "metrics.md")

    def tracking_target(self, dataset: str) -> str:
        return str(self.results_dir / dataset / "tracking.md")

    def tracking_inputs(self, dataset: str) -> dict[str, list[str]]:
        """Inputs of the tracking rule: per sequence of :meth:`tracking_sequences` its frames.h5,
        detections.h5, cameras.h5 of chunk ``all``, the last stage (the fits' alpha) and the ground truth."""
        seqs = self.tracking_sequences(dataset)
        last = f"stage{FIT_STAGES[-1]}"
        return {"frames": [self.artifact("frames", dataset, s) for s in seqs],
                "detections": [self.artifact("detections", dataset, s) for s in seqs],
                "cameras": [self.artifact("cameras", dataset, s, "all") for s in seqs],
                "stage": [self.artifact(last, dataset, s, "all") for s in seqs],
                "gt": [f for s in seqs for f in self.ground_truth_files(dataset, s)]}

    def tracking_args(self, dataset: str) -> str:
        """``--sequence NAME FRAMES DETECTIONS CAMERAS STAGE ...`` of the tracking rule, shell-quoted."""
        import shlex

        ins = self.tracking_inputs(dataset)
        return " ".join("--sequence " + " ".join(shlex.quote(x) for x in (s, *row))
                        for s, *row in zip(self.tracking_sequences(dataset), ins["frames"], ins["detections"], ins["cameras"], ins["stage"]))

    def tracking_sequences(self, dataset: str) -> list[str]:
        """Sequences whose tracks come from the front end and that have ground truth (identities)."""
        return [s.name for s in self.sequences(dataset)
                if self.tracks_origin(dataset, s.name) == "detect" and self.has_ground_truth(dataset, s.name)]

    def evaluated_chunks(self, dataset: str) -> list[str]:
        """evaluate.h5 of every chunk of every sequence with tracks and ground truth."""
        return [
            self.artifact("evaluate", dataset, s.name, c)
            for s in self.sequences(dataset)
            if self.tracks_origin(dataset, s.name) is not None and self.has_ground_truth(dataset, s.name)
            for c in self.chunks(dataset, s.name)
        ]

    def has_ground_truth(self, dataset: str, seq: str) -> bool:
        return self.adapter(dataset).has_ground_truth(self.sequence(dataset, seq))

    def ground_truth_files(self, dataset: str, seq: str) -> list[str]:
        """Files the ground truth is read from (inputs of the evaluate rule)."""
        return [str(p) for p in self.adapter(dataset).ground_truth_files(self.sequence(dataset, seq))]

    # ---- generated datasets (type synth) ----------------------------------------------------

    def generated_datasets(self) -> dict[str, str]:
        """Datasets whose sequence folders a workflow rule generates (``synth``): name -> root."""
        return {n: str(a.root) for n, a in self.adapters.items() if getattr(a, "generates", False)}

    def generated_roots(self) -> dict[str, str]:
        """One generating dataset per root: root -> dataset name (the first configured). Datasets that
        share a root (the demo and the demo with front-end tracks) share its generated sequences, so
        their specs must be the same."""
        out: dict[str, str] = {}
        for name, root in self.generated_datasets().items():
            first = out.setdefault(root, name)
            if first != name:
                a, b = self.adapter(first), self.adapter(name)
                if [x.to_dict() for x in a.sequence_specs()] != [x.to_dict() for x in b.sequence_specs()]:
                    raise ConfigError(f"datasets {first!r} and {name!r} generate into one root {root!r} with different "
                                      "sequences; give one of them another root")
        return out

    def generator_spec_json(self, dataset: str, seq: str) -> str:
        """Canonical JSON of a generated sequence's spec (a param of its rule: a change regenerates it)."""
        a = self.adapter(dataset)
        return canonical_json(a.sequence_spec(a.sequence(seq)).to_dict())

    def generated_outputs(self, dataset: str, seq: str) -> dict[str, str]:
        """The files and folders the generator writes for one sequence."""
        a = self.adapter(dataset)
        return {k: str(v) for k, v in a.outputs(a.sequence(seq)).items()}

    def dataset_spec_json(self, dataset: str) -> str:
        """The dataset's validated config entry (what ``slahmr evaluate`` rebuilds the adapter from)."""
        return canonical_json(self.adapter(dataset).spec)

    def stage_inputs(self, dataset: str, seq: str, chunk: str, stage: int) -> dict[str, str]:
        out = {k: self.artifact(k, dataset, seq) for k in ("frames", "tracks", "keypoints")}
        out["cameras"] = self.artifact("cameras", dataset, seq, chunk)
        if stage > 1:
            out["init"] = self.artifact(f"stage{stage - 1}", dataset, seq, chunk)
        return out

    def stage_artifacts(self, dataset: str, seq: str, chunk: str) -> dict[str, str]:
        return {f"stage{k}": self.artifact(f"stage{k}", dataset, seq, chunk) for k in FIT_STAGES}

    # ---- inputs and parameters -------------------------------------------------------------

    def frame_source(self, dataset: str, seq: str) -> str:
        return str(self.sequence(dataset, seq).frames)

    def frames_inputs(self, dataset: str, seq: str) -> dict[str, Any]:
        """Inputs of the frames rule: the source, and the files of an image folder (:meth:`folder_files`)."""
        src = self.frame_source(dataset, seq)
        return {"source": src, "files": self.folder_files(dataset, src)}

    def folder_files(self, dataset: str, path: str | Path) -> list[str]:
        """The regular files under a folder input, sorted ([] for a file, or for a generated dataset).

        A folder input alone tells Snakemake nothing about its files (a folder's mtime does not
        change when a file in it is edited in place), so the rules also list the files: editing,
        adding or removing one reruns the step. Generated (synth) datasets need no list: their
        folders change only through the generator rule, which reruns what depends on it.
        """
        p = Path(path)
        if getattr(self.adapter(dataset), "generates", False) or not p.is_dir():
            return []
        return sorted(str(f) for f in p.rglob("*") if f.is_file() and not f.name.startswith("."))

    def tracks_source(self, dataset: str, seq: str) -> DataSource | None:
        """The sequence's tracker output (PHALP / 4D-Humans pkl, track_preds, PoseTrack), or None."""
        return self.adapter(dataset).tracks_source(self.sequence(dataset, seq))

    def tracks_origin(self, dataset: str, seq: str) -> str | None:
        """Where the sequence's tracks.h5 and keypoints.h5 come from: ``"import"`` (the tracks and
        keypoints rules, from the tracker output), ``"detect"`` (the open front end: the detect and
        associate rules) or None (``steps.tracks.source: import`` and no tracker output: no tracks).

        ``steps.tracks.source: auto`` imports when the sequence has a tracker output, else detects.
        """
        source = self.params("tracks", dataset)["source"]
        if source == "detect":
            return "detect"
        has_import = self.tracks_source(dataset, seq) is not None
        if source == "import":
            return "import" if has_import else None
        return "import" if has_import else "detect"

    def unscheduled(self, dataset: str, seq: str, why: str) -> str:
        """A path no rule makes and no file has: the input of a rule that must not run for this
        sequence (the tracks and keypoints rules of front-end sequences, the associate rule of imported
        ones), so that Snakemake picks the other rule that writes the same file."""
        return str(self.work_dir / ".unscheduled" / dataset / seq / why)

    def keypoints_source(self, dataset: str, seq: str) -> DataSource | None:
        return self.adapter(dataset).keypoints_source(self.sequence(dataset, seq))

    def intrinsics(self, dataset: str, seq: str) -> Intrinsics | None:
        """Known intrinsics of a sequence in source pixels (None: the default camera)."""
        return self.adapter(dataset).intrinsics(self.sequence(dataset, seq))

    def ground_truth(self, dataset: str, seq: str):
        """The sequence's :class:`~slahmr.datasets.ground_truth.GroundTruth`, or None."""
        return self.adapter(dataset).ground_truth(self.sequence(dataset, seq))

    def tracks_inputs(self, dataset: str, seq: str) -> dict[str, Any]:
        """Inputs of the tracks rule: frames.h5, the tracker output (and its files: :meth:`folder_files`)
        and its shot file."""
        if self.tracks_origin(dataset, seq) == "detect":
            return {"frames": self.artifact("frames", dataset, seq), "source": self.unscheduled(dataset, seq, "tracks_from_the_front_end")}
        src = self.tracks_source(dataset, seq)
        if src is None:
            raise InputError(
                f"dataset {dataset!r}, sequence {seq!r}: no tracker output found (see docs/datasets.md for where "
                "the adapter looks) and steps.tracks.source is import; auto or detect runs the open front end (docs/frontend.md)"
            )
        out: dict[str, Any] = {"frames": self.artifact("frames", dataset, seq), "source": str(src.path),
                               "source_files": self.folder_files(dataset, src.path)}
        if src.shots is not None:
            out["shots"] = str(src.shots)
        return out

    def keypoints_inputs(self, dataset: str, seq: str) -> dict[str, Any]:
        """Inputs of the keypoints rule: tracks.h5, frames.h5 and the keypoint file/folder (and its
        files) or model."""
        out = {"tracks": self.artifact("tracks", dataset, seq), "frames": self.artifact("frames", dataset, seq)}
        if self.tracks_origin(dataset, seq) == "detect":
            return {**out, "source": self.unscheduled(dataset, seq, "keypoints_from_the_front_end")}
        p = self.params("keypoints", dataset, seq)
        if p["source"] in ("onnx", "rtmlib"):  # the detector (rtmlib: its former name)
            out["model"] = str(p["detector"]["model"])
        elif p["path"] is not None:
            out["source"] = str(p["path"])
            out["source_files"] = self.folder_files(dataset, p["path"])
        return out

    def cameras_inputs(self, dataset: str, seq: str) -> dict[str, str]:
        """Inputs of the cameras rule: frames.h5, plus the people to mask out of SfM: tracks.h5 (boxes,
        shots) of imported tracks, detections.h5 (per-person masks) of front-end ones."""
        out = {"frames": self.artifact("frames", dataset, seq)}
        origin = self.tracks_origin(dataset, seq)
        if origin == "import":
            out["tracks"] = self.artifact("tracks", dataset, seq)
        elif origin == "detect":
            out["detections"] = self.artifact("detections", dataset, seq)
        return out

    def associate_inputs(self, dataset: str, seq: str) -> dict[str, str]:
        """Inputs of the associate rule: frames.h5, detections.h5 and (``steps.associate.cameras``) the
        cameras of chunk ``all`` for the world cue; unscheduled for imported tracks."""
        if self.tracks_origin(dataset, seq) != "detect":
            return {"frames": self.artifact("frames", dataset, seq), "detections": self.unscheduled(dataset, seq, "tracks_are_imported")}
        out = {"frames": self.artifact("frames", dataset, seq), "detections": self.artifact("detections", dataset, seq)}
        if self.params("associate", dataset)["cameras"]:
            out["cameras"] = self.artifact("cameras", dataset, seq, "all")
        return out

    def association_params(self, dataset: str) -> dict[str, Any]:
        """The cue weights and track rules of ``steps.associate`` (the AssociateParams fields)."""
        from .frontend._params import field_names
        from .frontend.associate import AssociateParams

        a = self.params("associate", dataset)
        return {k: a[k] for k in field_names(AssociateParams)}

    def associate_params(self, dataset: str, seq: str) -> dict[str, Any]:
        """``slahmr associate --params``: the cue weights and track rules (``steps.associate`` less
        ``cameras``, ``alpha``, ``bodies``), the selection (``steps.tracks``), the keypoint threshold
        and the IK settings of the initial bodies (``steps.mocap``)."""
        from .frontend.bodies import IK_KEYS

        mocap = step_params("mocap", self.config.get("steps", {}).get("mocap", {}))
        return {"associate": self.association_params(dataset),
                "tracks": self.params("tracks", dataset, seq),
                "keypoints": {"conf_threshold": self.params("keypoints", dataset)["conf_threshold"]},
                "ik": {k: mocap[k] for k in IK_KEYS}}

    def params(self, step: str, dataset: str, seq: str | None = None, chunk: str | None = None) -> dict:
        """Resolved parameters of ``step`` for a dataset (and sequence-specific facts it implies)."""
        p = dataset_step_params(self.config, step, dataset)
        if seq is None:
            return p
        s = self.sequence(dataset, seq)
        if step == "frames" and s.fps is not None:
            p["image_fps"] = float(s.fps)
        elif step == "tracks":
            src = self.tracks_source(dataset, seq) if self.tracks_origin(dataset, seq) == "import" else None
            if src is not None:
                if p["format"] == "auto":
                    p["format"] = src.format
                if p["shots"] is None and src.shots is not None:
                    p["shots"] = str(src.shots)
            if p["chunks"] is None:
                p["chunks"] = self.chunks(dataset, seq) or ["all"]
        elif step == "cameras":
            p["source"] = self.camera_source(dataset, seq, chunk or "all", p)
            if p["intrins"] is None and p["method"] == "sfm":
                known = self.intrinsics(dataset, seq)  # the dataset's camera, held fixed by SfM
                if known is not None:
                    v = np.asarray(known.values, dtype=np.float64)
                    p["intrins"] = [float(x) for x in (np.median(v, axis=0) if v.ndim == 2 else v)]
                    p["intrins_units"] = "source"
        elif step == "keypoints" and p["source"] == "auto":
            src = self.keypoints_source(dataset, seq)
            if p["path"] is None and src is not None:
                p["source"], p["path"] = src.format, str(src.path)
            elif p["path"] is None and p["detector"]["model"]:
                p["source"] = "onnx"
        return p

    def camera_source(self, dataset: str, seq: str, chunk: str, p: dict) -> str | None:
        """The camera file of a ``droid``/``gt`` cameras step, placeholders filled.

        ``steps.cameras.source`` may contain ``{dataset}``, ``{seq}`` and ``{chunk}``; when it is
        null, the adapter's ``Sequence.extra["cameras_droid"]`` / ``["cameras_gt"]`` is used (same
        placeholders). None for ``sfm`` and ``static``.
        """
        if p["method"] not in ("droid", "gt"):
            return None
        src = p.get("source") or self.sequence(dataset, seq).extra.get(f"cameras_{p['method']}")
        if src is None:
            raise ConfigError(
                f"dataset {dataset!r}: steps.cameras.method={p['method']!r} needs steps.cameras.source "
                f"(or an adapter that provides cameras_{p['method']}) for sequence {seq!r}"
            )
        try:
            return str(src).format(dataset=dataset, seq=seq, chunk=chunk)
        except (KeyError, IndexError) as e:
            raise ConfigError(f"steps.cameras.source {src!r}: unknown placeholder {e}; use {{dataset}}, {{seq}}, {{chunk}}") from None

    def params_json(self, step: str, dataset: str, seq: str | None = None, chunk: str | None = None) -> str:
        """Canonical JSON of :meth:`params`; a Snakemake param, so a change reruns the step."""
        return canonical_json(self.params(step, dataset, seq, chunk))

    def global_params_json(self, step: str) -> str:
        """Canonical JSON of a step that runs outside the datasets (``mocap``): its ``steps.<step>``."""
        return canonical_json(step_params(step, self.config.get("steps", {}).get(step, {})))

    def section_json(self, section: str) -> str:
        """Canonical JSON of a top-level section (``body``), defaults filled."""
        return canonical_json(self.config.get(section, {}))

"""``synth`` datasets: synthetic sequences that the workflow generates, in the ``generic`` layout.

The sequences are known from the configuration alone, before any file exists (they are outputs
of the ``synth_<dataset>`` rule, so the DAG is built before generation); everything else is the
generic adapter reading ``root/<seq>/`` (``docs/datasets.md``)::

    datasets:
      - name: demo
        type: synth
        root: work/synth/demo        # where the sequences are generated
        options:
          preset: demo               # the built-in demo (slahmr.synth.demo.DEMO); "none": only specs
          specs: [{name: long, frames: 300, people: 3, camera: follow}]   # more sequences (or replace a preset one)
          overrides: {frames: 60}    # SequenceSpec fields applied to every sequence
          seed: 0                    # added to every sequence's seed: another draw of the same demo

Each sequence is :class:`slahmr.synth.demo.SequenceSpec`; ``slahmr synth generate`` writes it.
Intrinsics come from the spec (known before generation); the track source, shot file and ground
truth are the generic files of the sequence folder.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

from .. import ConfigError
from ..synth.spec import PRESETS, SequenceSpec
from . import register
from .base import DataSource, Intrinsics, Sequence, sanitize_name
from .generic import GenericAdapter, GenericPaths


@register
class SynthAdapter(GenericAdapter):
    type = "synth"
    OPTIONS = {"preset": "demo", "specs": [], "overrides": {}, "seed": 0}
    generates = True  # the workflow makes the sequence folders (rule synth_<dataset>)

    def sequence_specs(self):
        """The sequence specs of this dataset (SequenceSpec), in order (validated)."""
        preset = self.options["preset"]
        if preset not in PRESETS:
            raise ConfigError(f"dataset {self.name!r}: options.preset {preset!r} unknown; known: {sorted(PRESETS)}")
        extra, over = self.options["specs"] or [], self.options["overrides"] or {}
        if not isinstance(extra, list) or not all(isinstance(d, Mapping) for d in extra):
            raise ConfigError(f"dataset {self.name!r}: options.specs must be a list of sequence specs (mappings)")
        if not isinstance(over, Mapping):
            raise ConfigError(f"dataset {self.name!r}: options.overrides must be a mapping of sequence fields")
        seed = self.options["seed"]
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise ConfigError(f"dataset {self.name!r}: options.seed must be an integer")
        out = {s.name: s.to_dict() for s in PRESETS[preset]}
        for i, d in enumerate(extra):
            if "name" not in d:
                raise ConfigError(f"dataset {self.name!r}: options.specs[{i}] needs a name")
            out[str(d["name"])] = dict(d)
        specs = []
        for name, d in out.items():
            if sanitize_name(name) != name:
                raise ConfigError(f"dataset {self.name!r}: sequence name {name!r} has characters other than A-Z a-z 0-9 _ . + -")
            s = SequenceSpec.from_dict({**d, **over, "name": name}, where=f"dataset {self.name!r}, sequence {name!r}")
            specs.append(replace(s, seed=s.seed + seed) if seed else s)
        return specs

    def sequence_spec(self, seq: Sequence):
        """The :class:`~slahmr.synth.spec.SequenceSpec` of a sequence."""
        return seq.extra["spec"]

    def discover(self) -> list[Sequence]:
        seqs = []
        for s in self.sequence_specs():
            paths = GenericPaths(self.root / s.name)
            extra = {"paths": paths, "spec": s, "tracks": DataSource("track_preds", paths.track_preds, paths.shots)}
            seqs.append(Sequence(s.name, paths.frames, fps=s.fps, n_frames=s.frames, extra=extra))
        return seqs

    def chunks(self, seq: Sequence) -> list[str]:
        return ["shot-0"]  # the generator writes one shot

    def intrinsics(self, seq: Sequence) -> Intrinsics:
        return Intrinsics(self.sequence_spec(seq).intrinsics, f"synthetic sequence {seq.name!r} (hfov {self.sequence_spec(seq).hfov_deg} deg)")

    def ground_truth_files(self, seq: Sequence) -> list[Path]:
        p: GenericPaths = seq.extra["paths"]
        return [p.gt, p.cameras_gt, p.meta]

    def outputs(self, seq: Sequence) -> dict[str, Path]:
        """Every file / folder the generator writes for ``seq`` (the outputs of its rule)."""
        p: GenericPaths = seq.extra["paths"]
        return {"frames": p.frames, "track_preds": p.track_preds, "shots": p.shots, "gt": p.gt,
                "cameras": p.cameras_gt, "meta": p.meta}

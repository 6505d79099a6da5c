"""Which sequences a run could not finish, and why: ``results/<dataset>/failures.csv``.

With ``keep-going`` (the default profile) one broken sequence does not stop the others; this
module says what happened to it. A job *failed* when its rule log exists but its artifact does
not: the log of every ``slahmr`` step ends with one ``slahmr <step>: error: ...`` line. For each
sequence (and chunk) the first such step in pipeline order is its failure; the steps after it
never ran. The workflow calls :func:`record_run` when a run ends (``onsuccess`` / ``onerror`` in
``workflow/rules/common.smk``; ``onstart`` removes the previous run's files): it writes
``failures.csv`` (columns :data:`COLUMNS`, a header only when nothing failed) for every dataset,
and after a failed run rebuilds the report of each dataset from the chunks that were evaluated,
so the report still builds; :func:`markdown_note` is the line the report adds to ``metrics.md``.
"""

from __future__ import annotations

import csv
import os
import sys
from dataclasses import astuple, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from . import SlahmrError

if TYPE_CHECKING:  # pragma: no cover
    from .pipeline import Plan

FILE_NAME = "failures.csv"
COLUMNS = ("sequence", "chunk", "step", "error", "log")
SEQUENCE_STEPS = ("synth", "frames", "detect", "tracks", "keypoints", "associate")  # detect, associate: the open front end
CHUNK_STEPS = ("cameras", "stage1", "stage2", "stage3", "evaluate", "export")


@dataclass(frozen=True)
class Failure:
    sequence: str
    chunk: str  # "" for a per-sequence step
    step: str  # the rule that failed
    error: str  # the last error line of its log
    log: str


def log_error(path: str | os.PathLike, limit: int = 500) -> str:
    """The error a rule log ends with: its last line that says ``error``, else its last line."""
    try:
        lines = [ln.strip() for ln in Path(path).read_text(errors="replace").splitlines() if ln.strip()]
    except OSError as e:
        return f"(log unreadable: {e})"
    if not lines:
        return "(empty log)"
    line = next((ln for ln in reversed(lines) if "error" in ln.lower()), lines[-1])
    return line if len(line) <= limit else line[:limit] + " ..."


def collect(plan: Plan, dataset: str) -> list[Failure]:
    """The failed step of every sequence (and chunk) of ``dataset`` (see the module docstring)."""
    out = []
    logs = plan.work_dir / "logs" / dataset
    for s in plan.sequences(dataset):
        seq = s.name
        outputs = {"synth": plan.generated_outputs(dataset, seq).get("gt")} if dataset in plan.generated_datasets() else {}
        outputs.update({k: plan.artifact(k, dataset, seq) for k in ("frames", "tracks", "keypoints")})
        outputs.update(detect=plan.artifact("detections", dataset, seq), associate=plan.artifact("tracks", dataset, seq))
        failed = _first_failure(logs / seq, {k: outputs.get(k) for k in SEQUENCE_STEPS}, seq, "")
        if failed is not None:
            out.append(failed)
            continue
        if plan.tracks_origin(dataset, seq) is None:
            continue
        for chunk in plan.chunks(dataset, seq):
            outputs = {k: plan.artifact(k, dataset, seq, chunk) for k in CHUNK_STEPS[:-1]}
            outputs["export"] = plan.export_marker(dataset, seq, chunk)
            failed = _first_failure(logs / seq / chunk, outputs, seq, chunk)
            if failed is not None:
                out.append(failed)
        if plan.is_windowed(dataset, seq) and not any(f.sequence == seq for f in out):  # the windows joined (long videos)
            steps = {"stitch": plan.stitch_target(dataset, seq), "stitch_evaluate": plan.stitch_evaluation(dataset, seq)}
            failed = _first_failure(logs / seq, steps, seq, "")
            if failed is not None:
                out.append(failed)
    return out


def _first_failure(log_dir: Path, outputs: dict[str, str | None], seq: str, chunk: str) -> Failure | None:
    for step, artifact in outputs.items():
        lg = log_dir / f"{step}.log"
        if artifact is not None and lg.is_file() and not Path(artifact).exists():
            return Failure(seq, chunk, step, log_error(lg), str(lg))
    return None


def write_csv(path: str | os.PathLike, failures: list[Failure]) -> Path:
    """``failures.csv`` with :data:`COLUMNS` (atomically: temporary file, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        w.writerows(astuple(x) for x in failures)
    os.replace(tmp, path)
    return path


def read_csv(path: str | os.PathLike) -> list[Failure]:
    with open(path, newline="") as f:
        return [Failure(**row) for row in csv.DictReader(f)]


def markdown_note(dataset_dir: str | os.PathLike) -> str:
    """The report's line about failed sequences ("" when ``failures.csv`` is absent or empty)."""
    path = Path(dataset_dir) / FILE_NAME
    failures = read_csv(path) if path.is_file() else []
    if not failures:
        return ""
    items = ", ".join(f"{f.sequence}{'/' + f.chunk if f.chunk else ''} ({f.step})" for f in failures)
    return (f"\n**{len(failures)} failed** and are not in these tables: {items}. "
            f"Errors and logs: [{FILE_NAME}]({FILE_NAME}).\n")


def clear(plan: Plan) -> None:
    """Remove every dataset's ``failures.csv`` (a run starts; :func:`record_run` writes them at its end)."""
    for ds in plan.datasets():
        (plan.results_dir / ds / FILE_NAME).unlink(missing_ok=True)


def record_run(plan: Plan, failed: bool) -> dict[str, list[Failure]]:
    """Write ``failures.csv`` of every dataset; after a failed run, also rebuild each dataset's report
    from the chunks that were evaluated (the report job itself cannot run: some inputs are missing)."""
    found = {}
    for ds in plan.datasets():
        try:
            found[ds] = collect(plan, ds)
            write_csv(plan.results_dir / ds / FILE_NAME, found[ds])
            if found[ds]:
                print(f"slahmr: {ds}: {len(found[ds])} failed, listed in {plan.results_dir / ds / FILE_NAME}", file=sys.stderr)
            if failed:
                partial_report(plan, ds)
        except (SlahmrError, OSError, ValueError) as e:  # a run's last words must not hide its own error
            print(f"slahmr: {ds}: could not record the run's failures: {e}", file=sys.stderr)
    return found


def partial_report(plan: Plan, dataset: str) -> Path | None:
    """The report of ``dataset`` from its evaluated chunks, when some are missing (None: nothing to do)."""
    wanted = plan.report_inputs(dataset)
    done = [p for p in wanted if Path(p).is_file()]
    if not done or len(done) == len(wanted):
        return None
    # lazy: only after a failed run (the evaluation imports torch; the Snakefile imports this module)
    from .evaluation.evaluate import ChunkEvaluation
    from .evaluation.report import write_report

    write_report([ChunkEvaluation.load(p) for p in done], plan.results_dir)
    print(f"slahmr: {dataset}: report from {len(done)} of {len(wanted)} chunks (the others failed): "
          f"{plan.report_target(dataset)}", file=sys.stderr)
    return Path(plan.report_target(dataset))

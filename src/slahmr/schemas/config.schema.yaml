$schema: "https://json-schema.org/draft/2020-12/schema"
title: slahmr pipeline configuration
description: >
  The single source of truth for the pipeline's configuration. Snakemake validates config.yaml
  against this file at start-up (workflow/schemas/config.schema.yaml links here) and fills the
  defaults; `slahmr <step> --params` validates a step's section against the same definitions.
type: object
additionalProperties: false
properties:
  work_dir:
    type: string
    default: work
    description: folder of the intermediate artifacts, {work_dir}/{dataset}/{seq}/...
  results_dir:
    type: string
    default: results
    description: folder of the evaluation tables, plots, videos and exports
  seed:
    type: integer
    default: 0
    description: global random seed; every step derives its own generator from it
  datasets:
    type: array
    default: []
    items: {$ref: "#/$defs/dataset"}
  steps:
    type: object
    default: {}
    additionalProperties: false
    properties:
      frames: {$ref: "#/$defs/frames"}
  priors: {$ref: "#/$defs/priors"}

$defs:
  priors:
    type: object
    default: {}
    additionalProperties: false
    description: >
      The priors of the optimisation stages (docs/priors.md). Paths are relative to the working
      directory. The official HuMoR files assume SMPL-H joints and are refused with body.backend anny.
    properties:
      motion:
        type: string
        minLength: 1
        default: open
        description: >
          "open" (the project's HuMoR-architecture motion prior shipped with the package) or a path to a
          HuMoR checkpoint: the official humor/best_model.pth or one written by slahmr train-prior
      init_gmm:
        type: string
        minLength: 1
        default: open
        description: >
          "open" or a path to an initial-state GMM .npz (the official init_state_prior_gmm/prior_gmm.npz, or ours)
      pose:
        type: string
        minLength: 1
        default: gmm
        description: >
          "gmm" (the project's pose GMM shipped with the package), a path to a vposer_v1_0 folder
          (VPoser v1.0: *.ini and snapshots/*.pt), or a path to a pose-GMM .npz written by slahmr

  dataset:
    type: object
    required: [name, type]
    additionalProperties: false
    properties:
      name:
        type: string
        pattern: "^[A-Za-z0-9_.-]+$"
        description: used in every path of the dataset's artifacts
      type:
        enum: [video, generic, egobody, posetrack, 3dpw, synth]
      root:
        type: string
        description: the dataset's folder (for synth datasets, where the generated data goes)
      sequences:
        type: array
        items: {type: string}
        description: only these sequences (default all that the adapter finds)
      options:
        type: object
        default: {}
        description: adapter-specific options (see docs/datasets.md)
      steps:
        type: object
        default: {}
        description: "per-dataset overrides of the `steps` section, e.g. {frames: {fps: 30}}"

  frame_index:
    description: a 0-based frame index (integer) or a time in seconds written as "<number>s"
    oneOf:
      - {type: "null"}
      - {type: integer, minimum: 0}
      - {type: string, pattern: "^[0-9]+(\\.[0-9]*)?s$"}

  frames:
    type: object
    default: {}
    additionalProperties: false
    properties:
      fps:
        type: [number, "null"]
        exclusiveMinimum: 0
        default: null
        description: target frame rate (resampled by timestamps); null keeps the source rate. Never above the source rate.
      start: {$ref: "#/$defs/frame_index", default: null}
      end: {$ref: "#/$defs/frame_index", default: null}
      max_side:
        type: [integer, "null"]
        minimum: 16
        default: null
        description: downscale so that the longer side is at most this many pixels (never upscales); null keeps the size
      rotate:
        type: boolean
        default: true
        description: apply the video's rotation metadata
      image_fps:
        type: number
        exclusiveMinimum: 0
        default: 30
        description: frame rate of image-folder sources (they carry no timing)
      format:
        enum: [jpg, png]
        default: jpg
        description: format of re-encoded frames (unchanged image files are linked or copied as they are)
      jpeg_quality:
        type: integer
        minimum: 50
        maximum: 100
        default: 95

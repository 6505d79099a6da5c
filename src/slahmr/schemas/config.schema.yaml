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
      cameras: {$ref: "#/$defs/cameras"}

$defs:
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

  cameras:
    type: object
    default: {}
    additionalProperties: false
    description: relative cameras of each chunk (docs/cameras.md)
    properties:
      method:
        enum: [sfm, droid, gt, static]
        default: sfm
        description: "sfm: pycolmap with people masked, checks and fallbacks; droid: import a SLAHMR/DROID cameras.npz; gt: ground truth (cameras_gt.npz or EgoBody *_pv.txt); static: identity cameras"
      source:
        type: [string, "null"]
        default: null
        description: "camera file for droid/gt; may contain {dataset}, {seq} and {chunk} (filled by the workflow). null: the dataset adapter's file, if any"
      intrins:
        type: [array, "null"]
        items: {type: number}
        minItems: 4
        maxItems: 4
        default: null
        description: known intrinsics fx, fy, cx, cy (held fixed by SfM); null estimates them (view-graph calibration, sanity-checked, else the default focal 0.5 (W + H))
      intrins_units:
        enum: [frames, source]
        default: frames
        description: "`intrins` are in pixels of the extracted frames, or of the source video (scaled by frames.h5 `scale`)"
      sfm_fps:
        type: number
        exclusiveMinimum: 0
        default: 10
        description: keyframe rate given to SfM (10-15 fps measured best; the global mapper fails at 30 fps)
      stride:
        type: [integer, "null"]
        minimum: 1
        default: null
        description: keyframe stride in frames; overrides sfm_fps
      max_side:
        type: integer
        minimum: 64
        default: 640
        description: SfM images are downscaled so that the longer side is at most this
      mask:
        type: object
        default: {}
        additionalProperties: false
        properties:
          enabled: {type: boolean, default: true, description: mask people (tracks.h5 boxes) out of SfM}
          dilate_px: {type: number, minimum: 0, default: 10, description: margin around each box, SfM pixels}
      features:
        type: object
        default: {}
        additionalProperties: false
        properties:
          max_num_features: {type: integer, minimum: 64, default: 1024, description: SIFT features per image}
          first_octave: {type: integer, minimum: -1, maximum: 2, default: -1, description: "SIFT first octave; -1 (COLMAP's default) also detects on the 2x upsampled image: about 1.5x slower overall, measured 0.57 % instead of 0.93 % ATE on the handheld pan"}
          peak_threshold: {type: number, exclusiveMinimum: 0, default: 0.0066666666666666671}
      matching:
        type: object
        default: {}
        additionalProperties: false
        properties:
          overlap: {type: integer, minimum: 1, default: 5, description: each keyframe is matched with the next `overlap` ones}
          max_ratio: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.8, description: SIFT ratio test}
      verification:
        type: object
        default: {}
        additionalProperties: false
        properties:
          max_error_px: {type: number, exclusiveMinimum: 0, default: 2.0, description: "RANSAC threshold of the two-view geometry at a 640-pixel long side, scaled with the SfM image size, at least 1 px (COLMAP's 4 px labels most forward-motion pairs PLANAR_OR_PANORAMIC and the mappers drift)"}
          min_num_inliers: {type: integer, minimum: 8, default: 15}
      mappers:
        type: array
        items: {enum: [global, incremental]}
        minItems: 1
        maxItems: 2
        uniqueItems: true
        default: [global, incremental]
        description: the first mapper always runs; the second only when the first one's checks fire
      global:
        type: object
        default: {}
        additionalProperties: false
        properties:
          tracks_per_view: {type: [integer, "null"], minimum: 10, default: 300, description: "GLOMAP track_required_tracks_per_view (null: all tracks; global positioning time grows with them)"}
          skip_retriangulation: {type: boolean, default: false}
          ba_iterations: {type: integer, minimum: 1, default: 3}
      incremental:
        type: object
        default: {}
        additionalProperties: false
        properties:
          min_model_size: {type: integer, minimum: 3, default: 5}
      merge_min_shared:
        type: integer
        minimum: 2
        default: 3
        description: models sharing at least this many keyframes are chained (similarity on the shared cameras)
      unknown_camera_model:
        enum: [SIMPLE_PINHOLE, SIMPLE_RADIAL, PINHOLE]
        default: SIMPLE_RADIAL
        description: COLMAP camera model when the intrinsics are estimated
      checks:
        type: object
        default: {}
        additionalProperties: false
        description: "thresholds of the validity checks (no ground truth needed); pixel values are SfM-image pixels (noise floors: they do not scale with the image)"
        properties:
          static_rot_deg: {type: number, minimum: 0, default: 0.15, description: "static camera: the homography rotation track stays within this of frame 0..."}
          static_flow_px: {type: number, minimum: 0, default: 0.6, description: "...and matched features move less than this (median over pairs of the median displacement, SfM pixels)"}
          rotation_share: {type: number, minimum: 0, maximum: 1, default: 0.9, description: "rotation only: at least this share of pairs is PANORAMIC / PLANAR_OR_PANORAMIC..."}
          rotation_parallax_px: {type: number, minimum: 0, default: 1.0, description: "...and, the rotation removed, matches move less than this (median over pairs of the 90th percentile, SfM pixels)"}
          min_registered_fraction: {type: number, minimum: 0, maximum: 1, default: 0.9, description: the kept model must register this share of keyframes}
          max_reproj_px: {type: number, exclusiveMinimum: 0, default: 1.5, description: mean reprojection error of the model}
          max_step_jump: {type: number, exclusiveMinimum: 1, default: 1.5, description: "largest abrupt change of step length between consecutive keyframes, relative to its neighbours' trend (a scale break)"}
          max_rotation_disagreement_deg: {type: number, exclusiveMinimum: 0, default: 0.5, description: "mean relative-rotation disagreement with the homographies (rotation-dominated pairs) or between the two mappers"}
          min_rotation_pairs: {type: integer, minimum: 1, default: 3, description: pairs needed before the homography disagreement counts}
          rotation_pair_max_spread: {type: number, exclusiveMinimum: 0, default: 0.01, description: "a pair is rotation-dominated when K^-1 H K is this close to a rotation (singular values within 1 %)"}
          min_focal_ratio: {type: number, exclusiveMinimum: 0, default: 0.5, description: "estimated focal must lie in (min, max) x image width"}
          max_focal_ratio: {type: number, exclusiveMinimum: 0, default: 2.0}
          max_abs_k1: {type: number, minimum: 0, default: 0.3, description: largest accepted radial distortion estimate}
      seed:
        type: integer
        default: 0
        description: random seed of COLMAP's RANSAC and mappers (reruns are identical)
      threads:
        type: integer
        minimum: 1
        default: 1
        description: "COLMAP threads (extraction, mapping). 1 makes reruns bit-identical: with more, images enter the database in completion order and Ceres sums in parallel, so results differ in the last digits (and sometimes more); measured no slower on 2 cores. Matching and verification always use one thread (their nearest-neighbour search and RANSAC depend on scheduling otherwise)."
      keep_work:
        type: boolean
        default: false
        description: keep the temporary COLMAP work folder (database, models) for inspection
      colmap_log:
        type: boolean
        default: false
        description: write COLMAP's (verbose) glog output to colmap.log in the work folder; otherwise only its errors reach the log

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
  body: {$ref: "#/$defs/body"}
  steps:
    type: object
    default: {}
    additionalProperties: false
    properties:
      frames: {$ref: "#/$defs/frames"}
      mocap: {$ref: "#/$defs/mocap"}
  mocap:
    type: object
    default: {}
    additionalProperties: false
    description: >
      Motion-capture clip stores (an offline target, `snakemake mocap_all`; not part of the
      default run). One store per source set: {store_dir}/{name}.h5.
    properties:
      sources:
        type: object
        default: {}
        additionalProperties: {type: string}
        description: "source set name -> BVH file or folder (searched recursively) or AMASS .npz, e.g. {cmu: ../shared/mocap/cmu}"
      store_dir:
        type: [string, "null"]
        default: null
        description: folder of the clip stores; null means {work_dir}/mocap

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

  body:
    type: object
    default: {}
    additionalProperties: false
    description: the body model every step uses (docs/body_models.md)
    properties:
      backend:
        enum: [anny, smplh, smpl]
        default: anny
        description: "anny: open, ships with the anny package (default); smplh: AMASS/HuMoR SMPL-H model.npz (16 betas, as SLAHMR); smpl: SMPL .pkl (10 betas)"
      model_path:
        type: [string, "null"]
        default: null
        description: "smplh/smpl: the model file, or a folder holding <gender>/model.npz (smplh) or SMPL_<GENDER>.pkl (smpl); never downloaded"
      gender:
        enum: [neutral, male, female]
        default: neutral
        description: which model a model_path folder provides (smplh/smpl)
      num_betas:
        type: [integer, "null"]
        minimum: 1
        default: null
        description: shape components of smplh/smpl (null = 16 for smplh, 10 for smpl)
      h36m_regressor:
        type: [string, "null"]
        default: null
        description: optional J_regressor_h36m.npy (17, 6890) for the 14-joint evaluation protocol (smplh/smpl)
      dtype:
        enum: [float32, float64]
        default: float32
      anny:
        type: object
        default: {}
        additionalProperties: false
        properties:
          prior_mean:
            type: array
            items: {type: number, minimum: 0, maximum: 1}
            minItems: 6
            maxItems: 6
            default: [0.5, 0.8, 0.35, 0.55, 0.37, 0.5]
            description: mean phenotype (gender, age, muscle, weight, height, proportions) = shape 0
          prior_std:
            type: array
            items: {type: number, exclusiveMinimum: 0}
            minItems: 6
            maxItems: 6
            default: [0.29, 0.017, 0.28, 0.33, 0.078, 0.29]
            description: phenotype change per unit of shape; shape_prior = sum(shape**2)
          extrapolate_phenotypes:
            type: boolean
            default: false
            description: extrapolate phenotypes linearly outside [0, 1] instead of clamping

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

  mocap:
    type: object
    default: {}
    additionalProperties: false
    description: retargeting of motion capture to the body model of the `body` section (`slahmr mocap import`, docs/mocap.md)
    properties:
      fps:
        type: number
        exclusiveMinimum: 0
        default: 30
        description: frame rate of the stored clips (slerp of local rotations, linear translations)
      spine_weight:
        type: number
        minimum: 0
        default: 0.5
        description: IK weight of the pelvis/spine targets placed on the source spine (direct joints weigh 1)
      ik_iters:
        type: integer
        minimum: 0
        default: 10
        description: Gauss-Newton iterations per frame (it also stops when no frame improves by 1e-4)
      pose_prior:
        type: number
        minimum: 0
        default: 1.0e-4
        description: "IK pull towards the closed-form (bone-direction) pose, m^2 per rad^2: keeps free directions (twists, spine-collar redundancy) from contorting to shave millimetres"
      pose_smooth:
        type: number
        minimum: 0
        default: 1.0e-3
        description: "IK pull of each joint rotation towards its neighbouring frames, m^2 per rad^2: no flips between frames"
      source_twists:
        type: boolean
        default: true
        description: take each segment's twist about its bone, and the rotations of head, wrists and toes, from the source's joint rotations (positions leave them free)
      refine_shape:
        type: boolean
        default: true
        description: after the bone-length shape fit, refit the shape to all joint errors and solve the poses again
      shape_prior_weight:
        type: number
        minimum: 0
        default: 0.1
        description: weight of the body model's shape prior against mean squared errors in cm^2
      floor_speed_mps:
        type: number
        exclusiveMinimum: 0
        default: 0.2
        description: a foot joint slower than this counts for the floor estimate
      contact_speed_mps:
        type: number
        exclusiveMinimum: 0
        default: 0.35
        description: contact labels need a joint slower than this (the slower of its backward and forward differences; a sprinting stance foot measures 0.2-0.4 m/s)
      contact_margin_m:
        type: number
        minimum: 0
        default: 0.05
        description: ankles and toe bases are in contact up to this far above their standing height over the floor
      contact_height_m:
        type: number
        minimum: 0
        default: 0.1
        description: pelvis, knees and wrists are in contact below this height above the floor

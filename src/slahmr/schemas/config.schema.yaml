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
      evaluate: {$ref: "#/$defs/evaluate"}
      fit: {$ref: "#/$defs/fit"}
      tracks: {$ref: "#/$defs/tracks"}
      keypoints: {$ref: "#/$defs/keypoints"}
      mocap: {$ref: "#/$defs/mocap"}
      train_prior: {$ref: "#/$defs/train_prior"}
  priors: {$ref: "#/$defs/priors"}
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

  evaluate:
    type: object
    default: {}
    additionalProperties: false
    description: metrics against ground truth (docs/evaluation.md)
    properties:
      min_iou:
        type: number
        exclusiveMinimum: 0
        maximum: 1
        default: 0.3
        description: association of predicted tracks to ground-truth people; a lower box IoU is no match
      min_conf:
        type: number
        minimum: 0
        maximum: 1
        default: 0.0
        description: association boxes use keypoints with a confidence above this (never the (0, 0) placeholders)
      min_points:
        type: integer
        minimum: 2
        default: 2
        description: a skeleton with fewer confident keypoints has no box that frame
      n_align:
        type: integer
        minimum: 1
        default: 2
        description: W-MPJPE fits its similarity on this many first evaluated frames (official 2)
      joints:
        enum: [auto, smpl22-eval14, h36m14]
        default: auto
        description: >
          evaluation joints; auto = h36m14 (the official H36M-regressor protocol) when the body model is
          SMPL/SMPL-H and h36m_regressor is set, otherwise smpl22-eval14 (14 of the 22 SMPL joints)
      h36m_regressor:
        type: [string, "null"]
        default: null
        description: path of J_regressor_h36m.npy (17 x 6890), for the h36m14 protocol
  fit_weight:
    type: number
    minimum: 0

  fit:
    type: object
    default: {}
    additionalProperties: false
    description: the optimisation stages (paper section 3; official weights and schedules by default)
    properties:
      dtype: {enum: [float32, float64], default: float32}
      threads: {type: integer, minimum: 1, default: 1, description: "torch threads of one fit job (1: intra-op threading only slows these small operations; Snakemake runs chunks in parallel instead)"}
      min_track_frames:
        type: integer
        minimum: 0
        default: 20
        description: a track needs more than this many detected frames in the chunk (official MIN_TRACK_LEN)
      max_tracks: {type: integer, minimum: 1, default: 12, description: official MAX_NUM_TRACKS}
      sigma_px: {type: number, exclusiveMinimum: 0, default: 100, description: Geman-McClure scale of the 2D term}
      lbfgs:
        type: object
        default: {}
        additionalProperties: false
        description: torch.optim.LBFGS settings of one outer step (official lr 1, max_iter 20, strong Wolfe)
        properties:
          lr: {type: number, exclusiveMinimum: 0, default: 1.0}
          max_iter: {type: integer, minimum: 1, default: 20}
          history_size: {type: integer, minimum: 1, default: 100}
          tolerance_change: {type: number, minimum: 0, default: 1.0e-9}
      stage1:
        type: object
        default: {}
        additionalProperties: false
        description: root fit
        properties:
          steps: {type: integer, minimum: 0, default: 30}
          weights:
            type: object
            default: {}
            additionalProperties: false
            properties:
              joints2d: {$ref: "#/$defs/fit_weight", default: 0.001}
              joints3d_smooth: {$ref: "#/$defs/fit_weight", default: 1.0}
      stage2:
        type: object
        default: {}
        additionalProperties: false
        description: smooth fit (adds pose, shape and the camera scale)
        properties:
          steps: {type: integer, minimum: 0, default: 60}
          opt_scale: {type: boolean, default: true, description: optimise alpha (never for static, rotation-only or metric cameras)}
          weights:
            type: object
            default: {}
            additionalProperties: false
            properties:
              joints2d: {$ref: "#/$defs/fit_weight", default: 0.001}
              joints3d_smooth: {$ref: "#/$defs/fit_weight", default: 10.0}
              pose_prior: {$ref: "#/$defs/fit_weight", default: 0.04}
              shape_prior: {$ref: "#/$defs/fit_weight", default: 0.05, description: multiplied by the number of frames T}
  tracks:
    type: object
    default: {}
    additionalProperties: false
    description: import a tracker's output (PHALP / 4D-Humans pkl, SLAHMR track_preds JSON, PoseTrack annotations) -> tracks.h5
    properties:
      format:
        enum: [auto, phalp_pkl, track_preds, posetrack]
        default: auto
        description: source format; auto decides by the path (.pkl, a folder, a .json). The workflow sets it from the dataset adapter.
      shots:
        type: [string, "null"]
        default: null
        description: shot_idcs JSON {frame file name -> shot index}; null uses the pkl's own shot flags, or shot 0 everywhere. The workflow sets it from the dataset adapter.
      chunks:
        type: [array, "null"]
        items: {type: string, pattern: "^(all|[0-9]+-[0-9]+|shot-[0-9]+)$"}
        default: null
        description: chunks to select tracks for (the workflow sets the dataset's chunks); null means the whole sequence ("all")
      track_ids:
        oneOf:
          - {type: string, pattern: "^(all|longest-[0-9]+|[0-9A-Za-z_]+(-[0-9A-Za-z_]+)*)$"}
          - {type: array, items: {type: string}, minItems: 1}
        default: all
        description: official selection syntax per chunk - all (the max_tracks longest), longest-N, or explicit ids "001-007" (or a list)
      min_length:
        type: integer
        minimum: 0
        default: 20
        description: a track is kept only with MORE than this many detected frames in a chunk (official MIN_TRACK_LEN)
      max_tracks:
        type: integer
        minimum: 1
        default: 12
        description: at most this many tracks per chunk for track_ids all (official MAX_NUM_TRACKS)
      match:
        enum: [name, order]
        default: name
        description: how tracker frames map onto frames.h5 - by file stem (name), or the k-th tracker frame is source frame k (order)
      interpolate:
        type: boolean
        default: true
        description: fill missing frames inside a track (SO(3) slerp for rotations, linear for translation, betas and boxes)
      box_conf:
        type: number
        minimum: 0
        maximum: 1
        default: 0.4
        description: for sources without boxes (track_preds JSON), keypoints with at least this confidence make the box
      box_margin:
        type: number
        minimum: 0
        default: 0.1
        description: keypoint boxes are enlarged by this fraction of their width/height on each side
      tracker_image_size:
        type: [array, "null"]
        items: {type: number, exclusiveMinimum: 0}
        minItems: 2
        maxItems: 2
        default: null
        description: "[W, H] of the images the tracker saw, for sources that do not record it (JSON); null = the source frames"

  keypoints:
    type: object
    default: {}
    additionalProperties: false
    description: 2D keypoints per track and frame (COCO-17) -> keypoints.h5
    properties:
      source:
        enum: [auto, vitpose_pkl, track_preds_json, openpose_json, posetrack, rtmlib]
        default: auto
        description: auto uses the dataset's keypoints, else those of the tracks' source, else the detector when a model is set
      path:
        type: [string, "null"]
        default: null
        description: file or folder of the keypoints (the workflow sets it from the dataset adapter)
      conf_threshold:
        type: number
        minimum: 0
        maximum: 1
        default: 0.4
        description: confidences below this are set to 0 with x and y (the point is ignored; official MIN_KEYP_CONF)
      match:
        enum: [name, order]
        default: name
        description: how keypoint files map onto frames.h5 (see steps.tracks.match)
      min_iou:
        type: number
        minimum: 0
        maximum: 1
        default: 0.3
        description: per-frame files with several people (plain OpenPose, PoseTrack) are matched to tracks by box IoU at least this
      detector:
        type: object
        default: {}
        additionalProperties: false
        description: top-down pose model run on the track boxes through rtmlib + onnxruntime (pip install "slahmr[pose]")
        properties:
          model:
            type: [string, "null"]
            default: null
            description: path of the ONNX model file (never downloaded); e.g. an RTMPose-m or ViTPose COCO-17 export
          kind:
            enum: [rtmpose, vitpose]
            default: rtmpose
            description: output decoding - rtmpose (SimCC x/y vectors) or vitpose (heatmaps)
          input_size:
            type: array
            items: {type: integer, minimum: 8}
            minItems: 2
            maxItems: 2
            default: [192, 256]
            description: model input [width, height]
          device:
            enum: [cpu, cuda]
            default: cpu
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
  train_prior:
    type: object
    default: {}
    additionalProperties: false
    description: >
      Training of the open priors on mocap clip stores (`slahmr train-prior`, `snakemake train_prior`;
      docs/priors.md): the HuMoR motion prior with HuMoR's recipe adapted to the data size, the
      initial-state GMM and the pose GMM. Schedule points are fractions of `epochs` (HuMoR: 200 epochs).
    properties:
      validation:
        type: array
        items: {type: string}
        minItems: 1
        default: ["dataset-1_*_happy_*", "dataset-2_*_006", "131_01"]
        description: "held-out clips: names matching any of these fnmatch patterns (whole clips; the rest train)"
      width:
        type: integer
        minimum: 64
        multipleOf: 32
        default: 128
        description: hidden width of encoder and prior (decoder W ... W, W/2); official 1024
      depth:
        type: integer
        minimum: 1
        default: 4
        description: hidden layers of encoder and prior (official 4)
      decoder_depth:
        type: integer
        minimum: 1
        default: 3
        description: hidden layers of the decoder (official 3)
      latent_size:
        type: integer
        minimum: 1
        default: 48
      epochs:
        type: integer
        minimum: 1
        default: 150
        description: passes over the training transitions (each clip cut into disjoint windows from a random offset)
      batch_size:
        type: integer
        minimum: 1
        default: 200
        description: windows per batch (HuMoR 200)
      window:
        type: integer
        minimum: 1
        default: 10
        description: consecutive transitions per window (HuMoR 10)
      optimizer:
        enum: [adam, adamax]
        default: adam
        description: "HuMoR: adamax at lr 1e-4 for 200 epochs of AMASS"
      lr:
        type: number
        exclusiveMinimum: 0
        default: 1.0e-3
      lr_milestones:
        type: array
        items: {type: number, minimum: 0, maximum: 1}
        default: [0.25, 0.4, 0.7]
        description: fractions of the epochs where the learning rate is multiplied by lr_decay (HuMoR 50, 80, 140 of 200)
      lr_decay:
        type: number
        exclusiveMinimum: 0
        default: 0.5
      kl_anneal:
        type: array
        items: {type: number, minimum: 0, maximum: 1}
        minItems: 2
        maxItems: 2
        default: [0.0, 0.25]
        description: the KL weight rises linearly from 0 to its value over these fractions of the epochs (HuMoR 0-50 of 200)
      sched_sampling:
        type: array
        items: {type: number, minimum: 0, maximum: 1}
        minItems: 2
        maxItems: 2
        default: [0.05, 0.1]
        description: scheduled sampling (true inputs from probability 1 down to 0) over these fractions; autoregressive after (HuMoR 10-20 of 200)
      standardize:
        type: boolean
        default: true
        description: >
          train with standardised network inputs and outputs (statistics of the training transitions),
          folded into the first and last Linear layers at the end: the same architecture and checkpoint,
          much faster convergence than HuMoR's raw parameterisation (docs/priors.md)
      balance_terms:
        type: boolean
        default: true
        description: >
          multiply each state term's weight by msd(joints_vel) / msd(term), msd the mean squared
          one-frame change in the training data: errors count in units of the typical change per
          frame (HuMoR's unit weights let the velocities dominate; docs/priors.md)
      select:
        enum: [best, last]
        default: best
        description: "best: the epoch with the lowest autoregressive validation loss after scheduled sampling (HuMoR's best_model.pth); last: the final epoch"
      val_every:
        type: integer
        minimum: 1
        default: 1
        description: epochs between validation passes
      loss_weights:
        type: object
        default: {}
        additionalProperties: false
        description: HuMoR's loss weights (train_humor.cfg); body_* are its smpl_joint and smpl_joint_consistency losses with the configured body model
        properties:
          trans: {type: number, minimum: 0, default: 1.0}
          trans_vel: {type: number, minimum: 0, default: 1.0}
          root_orient: {type: number, minimum: 0, default: 1.0}
          root_orient_vel: {type: number, minimum: 0, default: 1.0}
          pose_body: {type: number, minimum: 0, default: 1.0}
          joints: {type: number, minimum: 0, default: 1.0}
          joints_vel: {type: number, minimum: 0, default: 1.0}
          contacts: {type: number, minimum: 0, default: 0.01}
          contacts_vel: {type: number, minimum: 0, default: 0.01}
          body_joints: {type: number, minimum: 0, default: 1.0}
          body_consistency: {type: number, minimum: 0, default: 1.0}
          kl: {type: number, minimum: 0, default: 4.0e-4}
      init_gmm_components:
        type: integer
        minimum: 1
        default: 12
        description: components of the initial-state GMM (official 12)
      init_gmm_reg_covar:
        type: number
        exclusiveMinimum: 0
        default: 1.0e-6
        description: added to its covariance diagonals (official 1e-6)
      pose_gmm_components:
        type: integer
        minimum: 1
        default: 8
      pose_gmm_reg_covar:
        type: number
        exclusiveMinimum: 0
        default: 1.0e-2
        description: >
          added to the pose GMM's covariance diagonals, rad^2 (0.1 rad standard deviation at least:
          the best held-out likelihood on the shipped split, and held-out energies in the tens)

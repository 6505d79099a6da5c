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
  trust_pickles:
    type: boolean
    default: false
    description: >
      Python pickles can run code when they are loaded. slahmr reads checkpoints (torch.load
      weights_only), SMPL model pickles and 3DPW / EgoBody pickles with restricted unpicklers
      that only build arrays; a file that needs more is refused, naming the file. true lets the
      steps load such files with full unpickling (only for files you trust). PHALP / 4D-Humans
      joblib pkls always need full unpickling (their format); only the tracks and keypoints steps
      read them, never the configuration check or a dry run. Same as SLAHMR_TRUST_PICKLES=1.
  datasets:
    type: array
    default: []
    items: {$ref: "#/$defs/dataset"}
  skip_datasets:
    type: array
    default: []
    items: {type: string}
    description: >
      names of configured datasets the run leaves out (validated, never scheduled); config.yaml skips
      demo_frontend, the demo with tracks from the open front end, which doubles the demo's time:
      `snakemake --cores 2 --config skip_datasets=[]` runs it beside the demo. Names that are not
      configured datasets are ignored (config.yaml's list stays in force under --configfile my.yaml,
      which replaces the datasets)
  body: {$ref: "#/$defs/body"}
  steps:
    type: object
    default: {}
    additionalProperties: false
    properties:
      frames: {$ref: "#/$defs/frames"}
      detect: {$ref: "#/$defs/detect"}
      associate: {$ref: "#/$defs/associate"}
      evaluate: {$ref: "#/$defs/evaluate"}
      fit: {$ref: "#/$defs/fit"}
      tracks: {$ref: "#/$defs/tracks"}
      keypoints: {$ref: "#/$defs/keypoints"}
      mocap: {$ref: "#/$defs/mocap"}
      cameras: {$ref: "#/$defs/cameras"}
      train_prior: {$ref: "#/$defs/train_prior"}
  priors: {$ref: "#/$defs/priors"}
  windows:
    type: object
    default: {}
    additionalProperties: false
    description: >
      Long videos (docs/long_videos.md): a sequence longer than `size` frames (of frames.h5) is cut
      into overlapping windows, chunks "0-300", "250-550", ..., each fitted like a chunk (cameras,
      stages 1-3: bounded memory per job), then joined by the stitch step into one world, one scale
      and one floor (stitch.h5). Only for sequences that are one chunk ("all", or a single shot) and
      whose frame count is known when the workflow is built (image folders, synth; not a video, a
      resampled fps or a time range); others run as one chunk, with a warning.
    properties:
      size:
        type: [integer, "null"]
        minimum: 0
        default: 300
        description: frames per window; null or 0 turns windows off (one chunk, as before)
      overlap:
        type: integer
        minimum: 1
        default: 50
        description: frames shared by consecutive windows (at least this many; the last window ends at the sequence's end); must be less than size
      align:
        enum: [cameras, joints]
        default: cameras
        description: >
          what the stitch aligns consecutive windows on, over their shared frames: the cameras
          (default: the rotation from their orientations, scale and translation from their centres,
          the scale from the joints when the camera barely moves; measured: the windows' floors and
          cameras then agree to millimetres) or the people's 22 joints; both residuals are recorded
          in stitch.h5 (docs/long_videos.md)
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
        pattern: "^(?![.])[A-Za-z0-9_.-]+$"
        description: >
          used in every path of the dataset's artifacts (work/<name>/, results/<name>/): letters,
          digits and _ . -, not starting with a dot (so never . or ..)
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
        description: "per-dataset overrides of the `steps` section, e.g. {frames: {fps: 30}}; merged over `steps` and checked against the step's schema at start-up (not for mocap and train_prior, which run once for all datasets)"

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
      truncated:
        enum: [error, warn]
        default: error
        description: >
          a video that decodes fewer frames than its container states (a cut or damaged file;
          1 frame or 1 % short passes): error stops the step naming the file, warn logs it and keeps
          the frames that decode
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
          SMPL/SMPL-H and body.h36m_regressor is set, otherwise smpl22-eval14 (14 of the 22 SMPL joints)
      gt_smpl_models:
        type: object
        default: {}
        additionalProperties: false
        description: >
          gendered SMPL model files (.pkl) that turn ground-truth SMPL parameters (EgoBody, 3DPW)
          into joints; never downloaded. The H36M regressor is body.h36m_regressor.
        properties:
          male: {type: [string, "null"], default: null}
          female: {type: [string, "null"], default: null}
          neutral: {type: [string, "null"], default: null}
  fit_weight:
    type: number
    minimum: 0

  horizon_schedule:
    type: object
    default: {}
    additionalProperties: false
    description: "the chunked horizon (official MotionOptimizerChunks and StageOptimizer bookkeeping; docs/optimisation.md)"
    properties:
      chunk_size: {type: [integer, "null"], minimum: 1, default: 10, description: "frames added to the horizon per advance (null: the whole track from the first step)"}
      init_steps: {type: integer, minimum: 0, default: 20, description: steps at the first horizon unless the loss stalls earlier}
      chunk_steps: {type: integer, minimum: 1, default: 20, description: the horizon grows at least every this many steps}
      max_chunk_steps: {type: integer, minimum: 1, default: 20, description: "steps after the last advance before an advance is forced; also the final steps at the full horizon"}
      min_chunk_steps: {type: integer, minimum: 0, default: 5, description: a stalled loss advances the horizon only after more than this many steps at it}
      small_change: {type: number, default: 20.0, description: a loss decrease below this counts as stalled}
      neg_change: {type: number, default: 100.0, description: with a negative loss, a decrease below this counts as stalled}

  stage3_variable_scale:
    type: object
    description: "{variable: scale} of stage 3's solver (docs/optimisation.md, \"Stage-3 solver\")"
    propertyNames:
      enum: [trans, root_orient, pose_z, trans_vel, root_orient_vel, joints_vel, latents, shape, floors, log_alpha,
             frame_trans, frame_root_orient, frame_pose_z, frame_trans_vel, frame_root_orient_vel, frame_joints_vel, frame_joints]
    additionalProperties: {type: number, exclusiveMinimum: 0}

  fit:
    type: object
    default: {}
    additionalProperties: false
    description: the optimisation stages (paper section 3; official weights and schedules by default)
    properties:
      objective:
        enum: [default, official]
        default: default
        description: >
          the formulation of the objective (docs/optimisation.md, "The two objectives"). default: stage 3 with every
          frame's state a variable started at stage 2's trajectory, tied to HuMoR's decoder by the continuity term, the
          positions anchored to the alpha-scaled camera centres and the latents amortised by HuMoR's encoder; official:
          the paper's, one HuMoR rollout per track from its first state (the continuity weight is unused). Stage 2
          (default): joint smoothness on second differences and, where the scene has a ground, the closed-form start
          of alpha and the ground term; official: the paper's stage 2 (first differences, no ground). Stage 3 (default,
          with a ground): the floor is alpha x the ground
      dtype: {enum: [float32, float64], default: float32}
      threads: {type: integer, minimum: 1, default: 1, description: "torch threads of one fit job (1: intra-op threading only slows these small operations; Snakemake runs chunks in parallel instead)"}
      min_track_frames:
        type: integer
        minimum: 0
        default: 20
        description: a track needs more than this many detected frames in the chunk (official MIN_TRACK_LEN)
      max_tracks: {type: integer, minimum: 1, default: 12, description: official MAX_NUM_TRACKS}
      sigma_px: {type: number, exclusiveMinimum: 0, default: 100, description: Geman-McClure scale of the 2D term}
      ground:
        type: object
        default: {}
        additionalProperties: false
        description: >
          the scene's ground, the plane the cameras step fits to the SfM points (default objective; docs/optimisation.md,
          "The ground and the scale"). Without one the stages run without it, recorded in the artifacts' `ground`
          attribute and the tables
        properties:
          sigma_m: {type: number, exclusiveMinimum: 0, default: 0.1, description: "Geman-McClure scale of the ground term (m)"}
          stance_speed: {type: number, exclusiveMinimum: 0, default: 0.3, description: "m/s: the lowest foot is in stance below this world speed (closed-form alpha)"}
          min_frames: {type: integer, minimum: 1, default: 10, description: "the closed-form alpha needs this many usable foot frames"}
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
              joints3d_smooth: {$ref: "#/$defs/fit_weight", default: 10.0, description: "official objective: first differences of the joints"}
              joints3d_accel: {$ref: "#/$defs/fit_weight", default: 10.0, description: "default objective: second differences of the joints (not official)"}
              pose_prior: {$ref: "#/$defs/fit_weight", default: 0.04}
              shape_prior: {$ref: "#/$defs/fit_weight", default: 0.05, description: multiplied by the number of frames T}
              ground: {$ref: "#/$defs/fit_weight", default: 1000.0, description: "default objective with a ground: the lowest foot of each detected frame on alpha x the ground (not official)"}
      stage3:
        type: object
        default: {}
        additionalProperties: false
        description: >
          motion-prior optimisation (docs/optimisation.md): the states of every track (by `objective`), transition
          latents, shape, floor(s) and alpha, over a horizon grown in chunks. Official weights and schedule.
        properties:
          mode:
            enum: [full, fast]
            default: full
            description: "full: the official schedule; fast: the `fast` settings merged over these"
          opt_scale: {type: boolean, default: true, description: optimise alpha (never for static, rotation-only or metric cameras)}
          fps: {type: number, exclusiveMinimum: 0, default: 30, description: frame rate of the motion prior (velocities use it)}
          contact_height_threshold: {type: number, minimum: 0, default: 0.08, description: "metres; contacting joints may be this far from the floor for free"}
          max_steps: {type: [integer, "null"], minimum: 1, default: null, description: "cap on the outer steps (null: the schedule's own limit, 20 + 20 (ceil(S/10) + 1))"}
          max_iter: {type: [integer, "null"], minimum: 1, default: null, description: "L-BFGS iterations per outer step (null: steps.fit.lbfgs.max_iter, officially 20)"}
          fixed:
            type: array
            items: {type: string}
            uniqueItems: true
            default: []
            description: >
              stage 3's variables held at their initial value (stage 2's), e.g. [shape] (the names as in
              variable_scale); []: every variable optimised (official)
          solver:
            enum: [lbfgs, lm, lm+lbfgs]
            default: lbfgs
            description: >
              lbfgs: L-BFGS over the horizon schedule (official); lm: Levenberg-Marquardt over the whole tracks on the
              terms' residuals, the Gauss-Newton matrix block-tridiagonal by frame with the globals eliminated by a Schur
              complement (the default objective only; optim/motion_lm.py, docs/optimisation.md "Stage-3 solver");
              lm+lbfgs: `lm`, then L-BFGS over the schedule from its result. Measured slower and less accurate than
              lbfgs on bench/optim.py (docs/benchmarks.md, "Stage 3: the banded LM solver"); `mode: fast` changes only
              the L-BFGS settings
          lm:
            type: object
            default: {}
            additionalProperties: false
            description: the Levenberg-Marquardt solver (solver lm, lm+lbfgs)
            properties:
              max_iter: {type: integer, minimum: 1, default: 30, description: "iterations (one Jacobian each)"}
              lambda: {type: number, exclusiveMinimum: 0, default: 0.001, description: "initial damping (Marquardt: times diag(J^T J))"}
              max_lambda: {type: number, exclusiveMinimum: 0, default: 1.0e+10, description: stop when no step at a damping up to this one decreases the objective}
              tolerance: {type: number, minimum: 0, default: 1.0e-6, description: stop when an accepted step lowers the objective by less than this (relative)}
              probes: {type: integer, minimum: 1, default: 64, description: "Jacobian tangents per vectorised forward pass (memory against speed)"}
              damping_floor: {type: number, minimum: 0, default: 1.0e-9, description: "the damping diagonal is at least this times its largest entry"}
          variable_scale:
            type: object
            default: {}
            description: >
              the solver's unknown for a variable is its value / scale, x = scale u (a diagonal preconditioner of L-BFGS;
              the objective and its minima are unchanged; docs/optimisation.md, "Stage-3 solver"); {}: the variables
              themselves (official). The names are stage 3's variables (frame_*: the default objective's only)
            $ref: "#/$defs/stage3_variable_scale"
          weights:
            type: object
            default: {}
            additionalProperties: false
            properties:
              joints2d: {$ref: "#/$defs/fit_weight", default: 0.001}
              pose_prior: {$ref: "#/$defs/fit_weight", default: 0.04, description: on the re-encoded rolled-out poses}
              shape_prior: {$ref: "#/$defs/fit_weight", default: 0.05, description: multiplied by the number of frames T}
              motion_prior: {$ref: "#/$defs/fit_weight", default: 0.075, description: HuMoR transition NLL}
              init_motion_prior: {$ref: "#/$defs/fit_weight", default: 0.075, description: "initial-state GMM NLL, multiplied by max(1, S / horizon)"}
              joint_consistency: {$ref: "#/$defs/fit_weight", default: 100.0, description: body-model joints vs HuMoR-regressed joints}
              bone_length: {$ref: "#/$defs/fit_weight", default: 2000.0, description: bone lengths of the regressed joints constant over time}
              contact_vel: {$ref: "#/$defs/fit_weight", default: 100.0, description: joints in contact do not slide}
              contact_height: {$ref: "#/$defs/fit_weight", default: 10.0, description: joints in contact touch the floor}
              continuity: {$ref: "#/$defs/fit_weight", default: 1000.0, description: "default objective: each frame's state vs HuMoR's prediction of it from the previous frame's state (not an official term; 1000: docs/optimisation.md)"}
          schedule:
            $ref: "#/$defs/horizon_schedule"
          floor:
            type: object
            default: {}
            additionalProperties: false
            properties:
              init:
                enum: [fit, official]
                default: fit
                description: "fit: planes fitted to stage 2's feet; official: the official fixed start [0, 0.5, 0] (the plane y = 0.5)"
              cluster_gap: {type: number, default: 0.5, description: "metres; tracks whose feet are further apart in height get separate floors (<= 0: one shared floor)"}
              min_points: {type: integer, minimum: 1, default: 10, description: a track with fewer foot points joins the nearest floor and does not start one}
          fallback:
            type: object
            default: {}
            additionalProperties: false
            description: >
              stage 2's result is kept on numerical failure; when `loss` and stage 3's objective ends above its value at
              stage 2's trajectory (where the objective represents it: the default objective); and,
              unless data_ratio is null, when stage 3's final 2D error e3 > data_ratio * e2 + slack_px^2 (px^2 per
              observed keypoint coordinate)
            properties:
              loss: {type: boolean, default: true}
              data_ratio: {type: [number, "null"], minimum: 0, default: null}
              slack_px: {type: number, minimum: 0, default: 2.0}
          default_objective:
            type: object
            default: {}
            additionalProperties: false
            description: >
              settings merged over these (a mapping key by key) when steps.fit.objective is default, before the fast
              overrides, over the settings left at their default (a changed one wins): another solver for the default
              objective (docs/optimisation.md, "Stage-3 solver"). {} (default): the official schedule, as the official
              objective. Measured option (docs/benchmarks.md, "Stage 3 in minutes"): whole-track L-BFGS for 40 steps on
              Jacobi-scaled unknowns, 2.6-4.6x fewer evaluations; better on the 2 x 60 bench problem, 12-26 % worse
              W-/WA-MPJPE on the 4 x 100 one
            properties:
              max_steps: {type: [integer, "null"], minimum: 1}
              max_iter: {type: [integer, "null"], minimum: 1}
              fixed: {type: array, items: {type: string}, uniqueItems: true}
              variable_scale:
                $ref: "#/$defs/stage3_variable_scale"
              schedule:
                type: object
                additionalProperties: false
                description: merged over `schedule` (same meaning)
                properties:
                  chunk_size: {type: [integer, "null"], minimum: 1}
                  init_steps: {type: integer, minimum: 0}
                  chunk_steps: {type: integer, minimum: 1}
                  max_chunk_steps: {type: integer, minimum: 1}
                  min_chunk_steps: {type: integer, minimum: 0}
                  small_change: {type: number}
                  neg_change: {type: number}
          fast:
            type: object
            default: {}
            additionalProperties: false
            description: >
              overrides merged over these settings when mode is fast (a mapping key by key): the whole track from the
              first step (no chunked horizon), 10 L-BFGS steps (docs/optimisation.md, Modes). Only what differs is
              listed; any weight may be overridden
            properties:
              max_steps: {type: [integer, "null"], minimum: 1, default: 10}
              max_iter: {type: [integer, "null"], minimum: 1}
              weights:
                type: object
                default: {}
                propertyNames:
                  enum: [joints2d, pose_prior, shape_prior, motion_prior, init_motion_prior, joint_consistency, bone_length, contact_vel, contact_height, continuity]
                additionalProperties: {$ref: "#/$defs/fit_weight"}
              schedule:
                type: object
                default: {}
                additionalProperties: false
                description: the fast mode's horizon schedule, merged over `schedule` (same meaning)
                properties:
                  chunk_size: {type: [integer, "null"], minimum: 1, default: null}
                  init_steps: {type: integer, minimum: 0, default: 10}
                  chunk_steps: {type: integer, minimum: 1, default: 10}
                  max_chunk_steps: {type: integer, minimum: 1, default: 10}
                  min_chunk_steps: {type: integer, minimum: 0, default: 10}
                  small_change: {type: number}
                  neg_change: {type: number}

  detect:
    type: object
    default: {}
    additionalProperties: false
    description: "the open CPU front end, per frame: BlazePose detector on the frame and tiles, landmarker, masks, camera-frame placement -> detections.h5 (docs/frontend.md; runs when steps.tracks.source resolves to detect)"
    properties:
      min_score: {type: number, minimum: 0, maximum: 1, default: 0.3, description: "detector score threshold (sigmoid; MediaPipe decodes from 0.2, the landmarker confirms)"}
      nms_iou: {type: number, minimum: 0, maximum: 1, default: 0.3, description: weighted NMS IoU of the detector's boxes (MediaPipe's value)}
      tile_frac: {type: number, minimum: 0, maximum: 1, default: 0.6, description: "tile side / shorter frame side for the detector's overlapping tiles (0: whole frame only)"}
      tile_overlap: {type: number, minimum: 0, exclusiveMaximum: 1, default: 0.3, description: least overlap of neighbouring tiles, fraction of a side}
      roi_nms: {type: number, minimum: 0, maximum: 1, default: 0.6, description: candidate ROIs overlapping more (box IoU) are merged before the landmarker runs}
      min_presence: {type: number, minimum: 0, maximum: 1, default: 0.5, description: "a person needs at least this landmarker pose presence"}
      min_visibility: {type: number, minimum: 0, maximum: 1, default: 0.5, description: "... and at least this mean visibility of its 33 landmarks (removes ghosts from tiles cut through the background)"}
      dedupe_iou: {type: number, minimum: 0, maximum: 1, default: 0.5, description: two people whose masks overlap by a larger IoU are one}
      dedupe_contained: {type: number, minimum: 0, maximum: 1, default: 0.8, description: "... or whose smaller mask lies inside the other by more than this fraction"}
      dedupe_kp_frac: {type: number, minimum: 0, default: 0.1, description: "... or whose landmarks visible in both are closer than this x the person's size"}
      detect_every: {type: integer, minimum: 1, default: 10, description: "run the detector every N frames (and on the first frame and whenever a re-cropped person is lost)"}
      track: {type: boolean, default: true, description: "re-crop people from the previous frame's landmarks (MediaPipe's tracking: no detector needed while people stay in view)"}
      refine_heatmaps: {type: boolean, default: true, description: refine the landmarks on the landmarker's heatmaps}
      mask_side: {type: integer, minimum: 16, default: 320, description: "longer side of the people-mask grid, px (never finer than the frame)"}
      segmentation: {type: boolean, default: false, description: also store the selfie segmentation of every frame}
      threads: {type: integer, minimum: 1, default: 1, description: "TFLite interpreter threads; the detect rule's threads"}
      focal: {type: [number, "null"], exclusiveMinimum: 0, default: null, description: "focal length (px) of the camera-frame placement; null: 0.5 (W + H), what tracks.h5 assumes"}
      max_people: {type: integer, minimum: 1, maximum: 127, default: 20, description: "at most this many people per frame, best presence first (masks are int8 labels)"}

  associate:
    type: object
    default: {}
    additionalProperties: false
    description: "per-frame people -> tracks (Hungarian assignment on overlap, keypoints and 3D location, paper section 4.2) -> tracks.h5 + keypoints.h5 with the initial bodies; the selection, gap filling and keypoint threshold are steps.tracks / steps.keypoints (docs/frontend.md)"
    properties:
      cameras: {type: boolean, default: true, description: "predict the 3D cue in the world frame with the sequence's cameras (cameras.h5 of chunk all, SfM with the people's masks from detections.h5); false: camera-frame cues only"}
      alpha: {type: number, exclusiveMinimum: 0, default: 1.0, description: "camera scale of the world cue: x_c = R x_w + alpha t (1: the SfM translation taken as metres)"}
      bodies: {type: boolean, default: true, description: "initial bodies from the world landmarks by IK to the body model (steps.mocap IK settings); false: tracks.h5 has_params false"}
      w_overlap: {type: number, minimum: 0, default: 1.0, description: "weight of the mask / box overlap cost (1 - IoU with the track's motion-shifted last mask)"}
      w_kp: {type: number, minimum: 0, default: 1.0, description: weight of the keypoint distance cost}
      kp_scale: {type: number, exclusiveMinimum: 0, default: 0.5, description: "keypoint distance unit: this x the track's box height"}
      w_3d: {type: number, minimum: 0, default: 1.0, description: "weight of the 3D location cost (0: image cues only)"}
      world_scale: {type: number, exclusiveMinimum: 0, default: 0.5, description: "3D distance unit across the viewing ray, m (SfM units x alpha in the world)"}
      depth_scale: {type: number, exclusiveMinimum: 0, default: 0.25, description: "3D distance unit along the viewing ray, as a fraction of the depth"}
      w_parent: {type: number, minimum: 0, default: 0.3, description: cost bonus when the detection was re-cropped from the track's last detection}
      max_cost: {type: number, exclusiveMinimum: 0, default: 0.75, description: pairs with a higher cost are never matched}
      min_hits: {type: integer, minimum: 1, default: 3, description: detections that confirm a new track (a tentative track dies at its first miss)}
      max_age: {type: integer, minimum: 0, default: 15, description: "frames a confirmed track may go unmatched (an occlusion: it coasts on its prediction) before it ends"}
      velocity: {type: boolean, default: true, description: "predict with a damped constant velocity (false: the last observation)"}
      velocity_damping: {type: number, minimum: 0, maximum: 1, default: 0.5, description: "v <- d v + (1 - d) (latest displacement per frame)"}
      max_predict: {type: integer, minimum: 0, default: 10, description: frames ahead that the velocity extrapolates (a longer gap holds the position there)}
      loc_smoothing: {type: number, minimum: 0, maximum: 1, default: 0.5, description: "a track's 3D location: this x its prediction + the rest x the new detection"}
      max_step_3d: {type: number, exclusiveMinimum: 0, default: 0.1, description: "3D velocity cap, m per frame"}
      min_presence: {type: number, minimum: 0, maximum: 1, default: 0.5, description: detections with a lower landmarker presence are ignored}
      kp_conf: {type: number, minimum: 0, maximum: 1, default: 0.4, description: keypoints with a lower confidence do not count in the keypoint cost}

  tracks:
    type: object
    default: {}
    additionalProperties: false
    description: import a tracker's output (PHALP / 4D-Humans pkl, SLAHMR track_preds JSON, PoseTrack annotations) -> tracks.h5
    properties:
      source:
        enum: [auto, import, detect]
        default: auto
        description: "where the tracks come from: import (the dataset's tracker output: PHALP / 4D-Humans pkl, track_preds, PoseTrack), detect (the open CPU front end: steps.detect and steps.associate, docs/frontend.md), or auto (import when the sequence has a tracker output, else detect; the tracks or associate log says which)"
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
        enum: [auto, vitpose_pkl, track_preds_json, openpose_json, posetrack, onnx, rtmlib]
        default: auto
        description: auto uses the dataset's keypoints, else those of the tracks' source, else the detector (onnx) when a model is set; onnx runs the detector; rtmlib is an alias of onnx (its former name)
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
        description: top-down RTMPose / ViTPose ONNX model run by onnxruntime on the track boxes, with rtmlib's pre/post-processing conventions (pip install "slahmr[pose]"; docs/tracks.md)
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
            description: model input [width, height] (a model with fixed input dims uses its own)
          channel_order:
            enum: [bgr, rgb]
            default: bgr
            description: "channel order of the pixels fed to the model: bgr (as OpenCV reads them) is rtmlib's convention; the mmpose training configs of RTMPose use rgb (docs/tracks.md)"
          device:
            enum: [cpu, cuda]
            default: cpu
            description: onnxruntime execution provider (cuda needs onnxruntime-gpu)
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
        description: known intrinsics fx, fy, cx, cy (held fixed by SfM); null uses the dataset's known camera if any (workflow), else estimates them (view-graph calibration, sanity-checked, else the default focal 0.5 (W + H))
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
          enabled: {type: boolean, default: true, description: "mask people out of SfM: tracks.h5 boxes of imported tracks, detections.h5 per-person masks of the open front end"}
          dilate_px: {type: number, minimum: 0, default: 10, description: "margin around each box or mask, SfM pixels"}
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
          quadratic_overlap: {type: boolean, default: false, description: "also match each keyframe with the ones 2^k ahead beyond `overlap` (COLMAP's quadratic overlap: wider baselines)"}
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
          init_min_tri_angle_deg: {type: number, exclusiveMinimum: 0, default: 16, description: "COLMAP's init_min_tri_angle: the initial pair's median triangulation angle"}
          min_tri_angle_deg: {type: number, exclusiveMinimum: 0, default: 1.5, description: "triangulation.min_angle and mapper.filter_min_tri_angle: points with a smaller triangulation angle are not created / are filtered"}
          ba_local_min_tri_angle_deg: {type: number, exclusiveMinimum: 0, default: 6, description: "mapper.ba_local_min_tri_angle"}
          abs_pose_min_num_inliers: {type: integer, minimum: 6, default: 30, description: "2D-3D inliers needed to register an image"}
          ignore_two_view_tracks: {type: boolean, default: true, description: "triangulation.ignore_two_view_tracks"}
      low_parallax:
        type: object
        default: {}
        additionalProperties: false
        description: >
          Rotation-dominated clips with some parallax (a handheld pan: a homography explains at least
          checks.rotation_share of the pairs, but the rotation leaves between checks.rotation_parallax_px and
          max_parallax_px of parallax). The global mapper's positions collapse there (measured on the accuracy
          bench's handheld pan: 4 of 5 seeds gave 18-22 % ATE with 5-44 points), and the incremental mapper
          with COLMAP's angles finds no initial pair; the incremental mapper with small triangulation angles
          registers every keyframe (0.6-0.7 % ATE). These settings replace `mappers` and update `incremental`.
        properties:
          max_parallax_px: {type: number, minimum: 0, default: 5.0, description: "above this the clip is general (a camera looking down at a floor while moving: 9-13 px)"}
          mappers:
            type: array
            items: {enum: [global, incremental]}
            minItems: 1
            maxItems: 2
            uniqueItems: true
            default: [incremental, global]
          incremental:
            type: object
            default: {}
            additionalProperties: false
            description: "these replace the same keys of `incremental` in this regime"
            properties:
              init_min_tri_angle_deg: {type: number, exclusiveMinimum: 0, default: 0.5}
              min_tri_angle_deg: {type: number, exclusiveMinimum: 0, default: 0.05}
              ba_local_min_tri_angle_deg: {type: number, exclusiveMinimum: 0, default: 0.2}
              abs_pose_min_num_inliers: {type: integer, minimum: 6, default: 15}
              ignore_two_view_tracks: {type: boolean, default: false}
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
          max_two_view_rotation_deg: {type: number, exclusiveMinimum: 0, default: 1.5, description: "a keyframe whose relative rotations to its paired keyframes differ from the pairs' own (essential matrices) by more than this (median over its pairs) is wrong: a hard check"}
          min_points: {type: integer, minimum: 0, default: 50, description: "a model with fewer 3D points has collapsed (measured: 5 points and a scale 1/500 of the truth on a handheld pan): a hard check"}
          min_rotation_pairs: {type: integer, minimum: 1, default: 3, description: pairs needed before the homography disagreement counts}
          rotation_pair_max_spread: {type: number, exclusiveMinimum: 0, default: 0.01, description: "a pair is rotation-dominated when K^-1 H K is this close to a rotation (singular values within 1 %)"}
          min_focal_ratio: {type: number, exclusiveMinimum: 0, default: 0.5, description: "estimated focal must lie in (min, max) x image width"}
          max_focal_ratio: {type: number, exclusiveMinimum: 0, default: 2.0}
          max_abs_k1: {type: number, minimum: 0, default: 0.3, description: largest accepted radial distortion estimate}
      ground:
        type: object
        default: {}
        additionalProperties: false
        description: "the ground plane fitted to the SfM points (docs/cameras.md, 'Ground'): RANSAC over planes whose normal agrees with the people's up, below every camera, then least squares on the inliers"
        properties:
          enabled: {type: boolean, default: true, description: fit the ground (the points are kept either way)}
          min_track_length: {type: integer, minimum: 2, default: 3, description: a point is used when seen in at least this many keyframes...}
          max_point_error_px: {type: number, exclusiveMinimum: 0, default: 2.0, description: "...its mean reprojection error is at most this (SfM pixels)..."}
          min_tri_angle_deg: {type: number, minimum: 0, default: 0.5, description: "...and two of its rays meet at this angle at least (a smaller one leaves its depth uncertain; the handheld pans keep points down to 0.05 deg, median 0.3; measured ground scale error 6.2 % with all points, 3.6 % from 0.5 deg, none left from 2 deg)"}
          min_points: {type: integer, minimum: 3, default: 50, description: fewer usable points give no ground (texture-poor scene)}
          threshold_rel: {type: number, exclusiveMinimum: 0, default: 0.01, description: "RANSAC inlier threshold relative to the scene scale (median distance of the points to the nearest camera)"}
          iterations: {type: integer, minimum: 10, default: 1000, description: RANSAC samples per plane}
          up_tolerance_deg: {type: number, exclusiveMinimum: 0, maximum: 90, default: 30, description: "largest angle between the plane normal and the people's up (tracks: SMPL body +y)"}
          up_tolerance_cameras_deg: {type: number, exclusiveMinimum: 0, maximum: 90, default: 45, description: "the same without tracks, against the cameras' mean -y axis (a camera may look down)"}
          min_inliers: {type: integer, minimum: 3, default: 30, description: fewest inliers of a ground plane}
          min_inlier_fraction: {type: number, minimum: 0, maximum: 1, default: 0.05, description: fewest inliers as a share of the usable points}
          min_contrast: {type: number, minimum: 1, default: 3.0, description: "inliers over the mean count of the neighbouring slabs of the same thickness (a plane, not clutter)"}
          lower_plane_share: {type: number, minimum: 0, maximum: 1, default: 0.3, description: "the lowest accepted plane with at least this share of the best plane's inliers is the ground (a floor under a box or table top)"}
          max_planes: {type: integer, minimum: 1, default: 4, description: up-facing planes tried (sequential RANSAC)}
      seed:
        type: [integer, "null"]
        default: null
        description: "random seed of COLMAP's RANSAC and mappers (reruns are identical); null: the global `seed`"
      threads:
        type: integer
        minimum: 1
        default: 1
        description: "COLMAP threads (extraction, mapping); also the cameras rule's Snakemake `threads`. 1 makes reruns bit-identical: with more, images enter the database in completion order and Ceres sums in parallel, so results differ in the last digits (and sometimes more); measured no slower on 2 cores. Matching and verification always use one thread (their nearest-neighbour search and RANSAC depend on scheduling otherwise)."
      keep_work:
        type: boolean
        default: false
        description: "keep the COLMAP work folder (database, models) for inspection: `.cameras-colmap-*` beside cameras.h5 (`slahmr cameras --work-dir DIR` names the folder and always keeps it)"
      colmap_log:
        type: boolean
        default: false
        description: write COLMAP's (verbose) glog output to colmap.log.* in the work folder; otherwise COLMAP is silent (its expected failures are reported through the checks)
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
      mirror:
        type: boolean
        default: false
        description: "add every training clip reflected left-right (doubles the training data; validation clips are not mirrored)"
      width:
        type: integer
        minimum: 64
        multipleOf: 32
        default: 256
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

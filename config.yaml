# Default run. Validated against workflow/schemas/config.schema.yaml at start-up.
work_dir: work
results_dir: results
seed: 0
datasets:
  # The built-in demo: three synthetic sequences (one person / egocentric walk; two people crossing /
  # handheld camera following one; four people / camera held still), generated on the first run by
  # the synth_demo rule into work/synth/demo/ (docs/synth.md), then processed like real data.
  - name: demo
    type: synth
    root: work/synth/demo
    options: {preset: demo}
  # The same three sequences with the tracks from the open CPU front end instead of the simulated
  # tracker output (docs/frontend.md): detect -> cameras -> associate -> the fits, plus
  # results/demo_frontend/tracking.md. It doubles the demo's time, so the default run skips it:
  # `snakemake --cores 2 --config skip_datasets=[]` runs both.
  - name: demo_frontend
    type: synth
    root: work/synth/demo
    options: {preset: demo}
    steps: {tracks: {source: detect}}
skip_datasets: [demo_frontend]

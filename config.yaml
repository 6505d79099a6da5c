# Default run. Validated against workflow/schemas/config.schema.yaml at start-up.
work_dir: work
results_dir: results
seed: 0
datasets: []

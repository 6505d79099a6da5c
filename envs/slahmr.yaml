# Conda environment for `snakemake --use-conda`. Same pins as pyproject.toml (a test checks it).
# Snakemake creates it from a copy (.snakemake/conda/<hash>.yaml), so a relative path here would
# point into .snakemake/: the last line installs the checkout at $SLAHMR_ROOT, which the workflow
# sets to the Snakefile's folder (workflow/rules/common.smk; pip expands ${VAR} in requirements).
# Outside Snakemake: SLAHMR_ROOT=$PWD conda env create -f envs/slahmr.yaml
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
  - pip
  - pip:
      - torch==2.13.0
      - snakemake>=9,<10
      - pycolmap>=4.2,<4.3
      - opencv-python-headless>=4.9
      - h5py>=3.10
      - pandas>=2.1
      - numpy>=1.26
      - scipy>=1.11
      - pyyaml>=6
      - jsonschema>=4.18
      - pillow>=10
      - tqdm>=4.66
      - anny==0.6.2
      - roma>=1.8
      - threadpoolctl>=3.1
      - matplotlib>=3.8
      - scikit-image>=0.22
      - joblib>=1.3
      - imageio-ffmpeg>=0.5
      - pygltflib>=1.16
      - ai-edge-litert>=2.4,<3
      - motmetrics>=1.4
      - -e ${SLAHMR_ROOT}

# conda env create -f environment.yml && conda activate scapekit && pip install -e . --no-deps
# Versions verified together on Python 3.11 (see constraints.txt for the pip equivalent).
name: scapekit
channels:
  - conda-forge
dependencies:
  - python=3.11
  - numpy=2.4.6
  - scipy=1.17.1
  - trimesh=5.2.4
  - jax=0.10.2
  - jaxlib=0.10.2
  - equinox=0.13.8
  - optimistix=0.1.0
  - lineax=0.1.1
  - jaxtyping=0.3.11
  - matplotlib-base=3.11.2
  - jupyterlab=4.6.7
  - ipywidgets=8.1.9
  - pythreejs=2.4.2
  - jupytext=1.19.7
  - nbclient=0.11.0
  - ipykernel=7.4.0
  - pytest=9.2.0
  - hypothesis=6.170.15
  - dask=2026.11.0
  - distributed=2026.11.0
  - pillow=13.0.0
  - pip
  - pip:
    - libigl==2.6.3
    - cholespy==2.2.0
    - pygltflib==1.16.5
    - pycollada==0.9.3
    - flatbuffers==26.12.11
    - tqdm==4.70.1
    - numba==0.68.1
    - llvmlite==0.50.0
    - imageio-ffmpeg==0.8.2

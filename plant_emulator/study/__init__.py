"""Studies: scenario sets as data, runs on Dask, tuning with Optuna (docs/STUDIES.md).

sets: the scenario-set TOML and its reproducible draws; runs: one run's description,
identity and the function a worker runs; dataset: the Parquet run dataset; engine: Dask;
space / tune / report / compare: the Optuna search, its report and the fair comparison.
"""

# Everything else is in pyproject.toml.  This file exists for one thing pyproject.toml
# cannot say together with package discovery: the FMU's C sources live in the top-level
# fmu/ folder (beside everycalc/, as the pipeline's last stage) and ship inside the
# installed package as everycalc.fmu_sources, for `pip install .` and `pip install -e .`.
from setuptools import find_packages, setup

setup(
    packages=find_packages(include=["everycalc*"]) + ["everycalc.fmu_sources"],
    package_dir={"everycalc.fmu_sources": "fmu"},
)

"""Build glue pyproject.toml cannot express: the wheel and the sdist carry the repository's
top-level ``assets/`` (the single source: the shipped baseline policy and its speed reference)
as the package data ``evorew/assets/``, next to ``evorew/configs/``; ``evorew.resources`` finds
them there in an installed package, and at ``assets/`` in a source checkout."""

from setuptools import find_namespace_packages, setup

PACKAGES = find_namespace_packages(include=["evorew*"], exclude=["*__pycache__*"])

setup(
    packages=[*PACKAGES, "evorew.assets"],
    package_dir={"evorew.assets": "assets"},
    package_data={"evorew": ["configs/*.toml"], "evorew.assets": ["**/*"]},
)

"""Packaging that pyproject.toml cannot say: an editable install is a checkout.

The wheel installs ``sb3_tabq`` and ``sb3_tabq_envs`` only (``[tool.setuptools]`` in
pyproject.toml), so installing it beside anything else adds no generic top-level name. An
editable install (``pip install -e .``) serves the checkout instead: its folders under their
own names, ``envs``, ``experiments``, ``benchmarks`` and ``tuning`` with ``sb3_tabq``, so that
``import envs``, ``python benchmarks/<study>/<script>.py`` and ``python tuning/optimize.py``
work without path edits.
"""

from setuptools import find_packages, setup
from setuptools.command.editable_wheel import editable_wheel

#: the checkout's packages, by folder name
CHECKOUT_PACKAGES = ("sb3_tabq", "envs", "experiments", "benchmarks", "tuning")


class CheckoutEditableWheel(editable_wheel):
    """``editable_wheel`` over the checkout's folders under their own names."""

    def finalize_options(self) -> None:
        super().finalize_options()
        self.distribution.packages = find_packages(
            include=[f"{name}{tail}" for name in CHECKOUT_PACKAGES for tail in ("", ".*")])
        self.distribution.package_dir = {}


setup(cmdclass={"editable_wheel": CheckoutEditableWheel})

"""Build of the optional C kernel; everything else is in pyproject.toml.

The extensions are optional: without a C compiler the package installs and runs on the pure-Python
kernel (rvas_gym.sim.kernel) and the NumPy estimator (rvas_gym.estimation.batch), only slower.
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "rvas_gym.sim._kernel",
            ["rvas_gym/sim/_kernel.c"],
            depends=["rvas_gym/sim/_kernel_layout.h"],
            # no fused multiply-adds: the C kernel must round exactly like the Python one
            extra_compile_args=["-O2", "-ffp-contract=off"],
            optional=True,
        ),
        Extension(
            "rvas_gym.estimation._estimator",
            ["rvas_gym/estimation/_estimator.c"],
            # the same flags: the estimator's C path follows its NumPy reference expression for expression
            extra_compile_args=["-O2", "-ffp-contract=off"],
            optional=True,
        ),
    ]
)

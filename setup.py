"""Build of the optional C kernel; everything else is in pyproject.toml.

The extension is optional: without a C compiler the package installs and runs on the pure-Python
kernel (rvas_gym.sim.kernel), only slower.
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
        )
    ]
)

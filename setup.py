"""Installs the ROS-free core ``lics`` (catkin_python_setup reads this; pip installs it into a venv).

``pip install .`` gives the run time (no torch: requirements-runtime.txt, Python 3.8 and newer);
``pip install .[train]`` adds training, export, recording and plots (torch, onnx, rosbags, matplotlib, tqdm:
the pins of requirements.txt, for Python 3.11); ``.[cluster]`` adds Ray for ``--executor ray``.
"""

import os

from setuptools import find_packages, setup

HERE = os.path.dirname(os.path.abspath(__file__))


def _requirements(name):
    with open(os.path.join(HERE, name)) as f:
        return [line.split("#")[0].strip() for line in f if line.split("#")[0].strip()]


_PINS = {r.split("==")[0]: r for r in _requirements("requirements.txt")}

setup(
    name="lics",
    version="0.3.0",
    description="LiCS: learned local planner for the BARN Challenge",
    packages=find_packages("src"),
    package_dir={"": "src"},
    python_requires=">=3.8",
    install_requires=_requirements("requirements-runtime.txt"),
    extras_require={
        "train": [_PINS[n] for n in ("torch", "onnx", "rosbags", "matplotlib", "tqdm")],
        "dev": [_PINS[n] for n in ("pytest", "ruff", "spython")],
        "cluster": [_PINS["ray"]],
    },
    entry_points={"console_scripts": ["lics = lics.cli:main"]},
)

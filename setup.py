"""Installs the ROS-free core ``lics`` (catkin_python_setup reads this; pip installs it into the venv)."""

from setuptools import find_packages, setup

setup(
    name="lics",
    version="0.1.0",
    description="LiCS: learned local planner for the BARN Challenge",
    packages=find_packages("src"),
    package_dir={"": "src"},
    python_requires=">=3.8",
    entry_points={"console_scripts": ["lics = lics.cli:main"]},
)

"""ament_python package drill_twin (works with colcon, ``pip install .`` and ``pip install -e .``)."""

from glob import glob

from setuptools import find_packages, setup

package_name = "drill_twin"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "benchmarks"]),
    package_data={package_name: ["py.typed", "view/assets/*", "ros/fastdds_profile.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml") + glob("config/*.json")),
        ("share/" + package_name + "/launch", glob("launch/*.py")),
    ],
    # the compiled kernels' SIMD extension uses numba internals: the ranges it is tested with
    # (drill_twin/core/jit.py checks them at import); the rest is pinned in requirements.txt
    install_requires=["setuptools", "numpy>=2.0", "numba>=0.68,<0.69", "llvmlite>=0.50,<0.51"],
    zip_safe=True,
    maintainer="drill_twin maintainers",
    maintainer_email="maintainers@drill-twin.invalid",
    description="ROS 2 digital twin of drill-string torsional vibration (stick-slip)",
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            "drill-twin = drill_twin.cli:main",
            "plant_node = drill_twin.ros.plant_node:main",
            "controller_node = drill_twin.ros.controller_node:main",
            "recorder_node = drill_twin.ros.recorder_node:main",
            "player_node = drill_twin.ros.player_node:main",
            "view_node = drill_twin.ros.view_node:main",
            "estimator_node = drill_twin.ros.estimator_node:main",
        ],
    },
)

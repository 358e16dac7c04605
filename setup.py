"""ament_python package arm_controller: Python packages arm_sim (plant) and arm_controller."""

from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "arm_controller"

# ROS executables: `ros2 run arm_controller <name>` (installed to lib/arm_controller).
NODES = [
    "plant = arm_controller.nodes.plant_node:main",
    "controller = arm_controller.nodes.controller_node:main",
    "recorder = arm_controller.nodes.recorder_node:main",
    "live = arm_controller.nodes.live_node:main",
    "pid = arm_controller.nodes.controller_node:main_pid",
    "nftsmc = arm_controller.nodes.controller_node:main_nftsmc",
    "nftsmc_tde = arm_controller.nodes.controller_node:main_nftsmc_tde",
    "nftsmc_arbnn = arm_controller.nodes.controller_node:main_nftsmc_arbnn",
]
# Command-line tools.
TOOLS = [
    "arm-experiment = arm_controller.experiment:main",
    "arm-gains = arm_controller.gains:main",
    "arm-score = arm_controller.score:main",
    "arm-plot = arm_controller.plots:main",
    "arm-replay = arm_controller.replay:main",
    "arm-study = arm_controller.study.cli:main",
    "arm-bag-recover = arm_controller.bagrecover:main",
]
# Control laws (arm_controller.controllers.registry): the paper's four, registered exactly
# as a third-party plugin registers its own law.
CONTROLLERS = [
    "pid = arm_controller.controllers.pid:PLUGIN",
    "nftsmc = arm_controller.controllers.sliding_mode:NFTSMC",
    "nftsmc_tde = arm_controller.controllers.sliding_mode:NFTSMC_TDE",
    "nftsmc_arbnn = arm_controller.controllers.sliding_mode:PROPOSED",
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["arm_sim", "arm_sim.*", "arm_controller", "arm_controller.*"]),
    package_data={"arm_sim": ["py.typed"], "arm_controller": ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(str(p) for p in Path("config").glob("*.yaml"))),
        (f"share/{PACKAGE}/launch", sorted(str(p) for p in Path("launch").glob("*.py"))),
    ],
    install_requires=["setuptools", "numpy", "pyyaml", "rosbags", "mcap"],
    zip_safe=True,
    maintainer="arm_controller maintainers",
    maintainer_email="arm_controller@example.com",
    description="Dual-axis arm simulation and NFTSMC/TDE/ARBNN controllers as ROS 2 nodes",
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={"console_scripts": NODES + TOOLS, "arm_controller.controllers": CONTROLLERS},
)

"""ament_python package arm_controller: Python packages arm_sim (plant) and arm_controller."""

from pathlib import Path

from setuptools import Command, find_packages, setup
from setuptools.command.develop import develop
from setuptools.command.install import install

PACKAGE = "arm_controller"

# ROS executables: `ros2 run arm_controller <name>` (installed to lib/arm_controller).
NODES = [
    "plant = arm_controller.nodes.plant_node:main",
    "controller = arm_controller.nodes.controller_node:main",
    "recorder = arm_controller.nodes.recorder_node:main",
    "live = arm_controller.nodes.live_node:main",
    "switcher = arm_controller.nodes.switcher_node:main",
    "pid = arm_controller.nodes.controller_node:main_pid",
    "nftsmc = arm_controller.nodes.controller_node:main_nftsmc",
    "nftsmc_tde = arm_controller.nodes.controller_node:main_nftsmc_tde",
    "nftsmc_arbnn = arm_controller.nodes.controller_node:main_nftsmc_arbnn",
]
# Command-line tools.
TOOLS = [
    "arm-experiment = arm_controller.cli.launch:main",
    "arm-gains = arm_controller.cli.launch:main",
    "arm-score = arm_controller.cli.launch:main",
    "arm-plot = arm_controller.cli.launch:main",
    "arm-replay = arm_controller.cli.launch:main",
    "arm-study = arm_controller.cli.launch:main",
    "arm-bag-recover = arm_controller.cli.launch:main",
    "arm-tune = arm_controller.cli.launch:main",
]
TOOL_NAMES = [spec.split("=", 1)[0].strip() for spec in TOOLS]


def link_tools(script_dir: str, dry_run: bool = False) -> list[str]:
    """Link each tool as <prefix>/bin/<tool> -> ../lib/arm_controller/<tool>; return the links.

    setup.cfg installs every console script into <prefix>/lib/arm_controller, where
    `ros2 run` looks; the tools belong on PATH as well, and colcon's setup files put
    <prefix>/bin on PATH. Nothing is done for another script directory (a wheel build
    puts all scripts on PATH by itself).
    """
    scripts = Path(script_dir)
    if scripts.parts[-2:] != ("lib", PACKAGE):
        return []
    bin_dir = scripts.parent.parent / "bin"
    links = [bin_dir / name for name in TOOL_NAMES]
    if not dry_run:
        bin_dir.mkdir(parents=True, exist_ok=True)
        for link in links:
            if link.is_symlink() or link.exists():
                link.unlink()
            link.symlink_to(Path("..", "lib", PACKAGE, link.name))
    return [str(link) for link in links]


class InstallToolLinks(Command):
    """``install`` sub-command after install_scripts: the tools' links in <prefix>/bin (recorded)."""

    description = "link the command-line tools into <prefix>/bin"
    user_options: list[tuple[str, str | None, str]] = []

    def initialize_options(self) -> None:
        """No options of its own: the script directory comes from ``install``."""
        self.install_scripts: str | None = None
        self.outputs: list[str] = []

    def finalize_options(self) -> None:
        """Take ``install``'s script directory."""
        self.set_undefined_options("install", ("install_scripts", "install_scripts"))

    def run(self) -> None:
        """Create the links."""
        assert self.install_scripts is not None
        self.outputs = link_tools(self.install_scripts, dry_run=self.dry_run)

    def get_outputs(self) -> list[str]:
        """The links, for ``install --record`` (colcon removes recorded files on a reinstall)."""
        return self.outputs


class Install(install):
    """``setup.py install`` (colcon build): also the tools' links in <prefix>/bin."""

    sub_commands = [*install.sub_commands, ("install_tool_links", None)]


class Develop(develop):
    """``setup.py develop`` (colcon build --symlink-install): also the tools' links in <prefix>/bin."""

    def run(self) -> None:
        """Install for development, then link the tools."""
        super().run()
        if not self.uninstall:
            link_tools(self.script_dir, dry_run=self.dry_run)


# Control laws (arm_controller.controllers.registry): the paper's four, registered exactly
# as a third-party plugin registers its own law.
CONTROLLERS = [
    "pid = arm_controller.controllers.pid:PLUGIN",
    "nftsmc = arm_controller.controllers.nftsmc:NFTSMC",
    "nftsmc_tde = arm_controller.controllers.nftsmc:NFTSMC_TDE",
    "nftsmc_arbnn = arm_controller.controllers.nftsmc:PROPOSED",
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
        *((f"share/{PACKAGE}/{d.as_posix()}", sorted(str(p) for p in d.glob("*.yaml")))
          for d in sorted(Path("config/arms").glob("*")) if d.is_dir()),
        (f"share/{PACKAGE}/launch", sorted(str(p) for p in Path("launch").glob("*.py"))),
        (f"share/{PACKAGE}/urdf", sorted(str(p) for p in Path("urdf").glob("*.urdf"))),
    ],
    install_requires=["setuptools", "numpy", "pyyaml", "rosbags", "mcap"],
    zip_safe=True,
    maintainer="arm_controller maintainers",
    maintainer_email="arm_controller@example.com",
    description="Dual-axis arm simulation and NFTSMC/TDE/ARBNN controllers as ROS 2 nodes",
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={"console_scripts": NODES + TOOLS, "arm_controller.controllers": CONTROLLERS},
    cmdclass={"install": Install, "develop": Develop, "install_tool_links": InstallToolLinks},
)

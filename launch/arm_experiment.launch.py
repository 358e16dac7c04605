"""One closed-loop run of the arm: plant, controller and recorder (needs a full ROS 2 install).

    ros2 launch arm_controller arm_experiment.launch.py
    ros2 launch arm_controller arm_experiment.launch.py controller:=pid trajectory:=aperiodic \
        duration:=2.0 bag:=runs/pid-aperiodic namespace:=/arm

``controller`` is any installed control law (entry-point group ``arm_controller.controllers``),
run by the ``controller`` executable with its ``config/<controller>.yaml`` (or the file its
plugin ships).

The same graph that ``arm-experiment --engine graph`` starts, with the installed
parameter files (``share/arm_controller/config``): the plant starts on the reference
(q(0) = qd(0), q'(0) = qd'(0)) and waits for the controller and the recorder; the
recorder closes the bag after ``duration`` of simulated time, and launch then shuts the
graph down. Flow control is on (the plant stays at most ``max_lead_steps`` ahead of
the recorder, so the bag is lossless) together with ``use_sim_time`` on the controller
and the recorder. ``namespace`` puts the three nodes under it (the bag records
``<namespace>/joint_states`` ...; ``/clock`` and ``/diagnostics`` stay absolute). Score
the bag with ``arm-score <bag>``.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.launch_description import LaunchDescription
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

PACKAGE = "arm_controller"
DEFAULT_CONTROLLER = "nftsmc_arbnn"
PLANT_PARAMS = "plant.yaml"
MODEL_PARAMS = "model.yaml"
DEFAULT_BAG = "arm_experiment_bag"
CLOCK_PERIOD_STEPS = 10  # /clock every 10 steps (1 ms of sim time)
MAX_LEAD_STEPS = 500  # flow control: as arm-experiment runs it (arm_controller.engines.graph.MAX_LEAD_STEPS)


def _initial_states() -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """q(0) and q'(0) of each reference trajectory, from the package itself."""
    from arm_controller.trajectories import TRAJECTORIES, make_reference

    samples = {name: make_reference(name).sample(0.0) for name in TRAJECTORIES}
    position = {name: [float(x) for x in s.position] for name, s in samples.items()}
    velocity = {name: [float(x) for x in s.velocity] for name, s in samples.items()}
    return position, velocity


def generate_launch_description() -> LaunchDescription:
    config = Path(get_package_share_directory(PACKAGE)) / "config"
    plant_params = config / PLANT_PARAMS

    from arm_controller.controllers import registry
    from arm_sim.params import read_parameter_file

    plant_defaults = read_parameter_file(plant_params, "plant")
    law_files = {name: str(registry.parameter_file(config, name)) for name in registry.controller_types()}
    position, velocity = _initial_states()

    controller = LaunchConfiguration("controller")
    trajectory = LaunchConfiguration("trajectory")
    duration = LaunchConfiguration("duration")
    seed = LaunchConfiguration("seed")
    bag = LaunchConfiguration("bag")
    namespace = LaunchConfiguration("namespace")
    # Steps of the run, as the plant counts them (duration / dt, rounded).
    steps = PythonExpression(["int(round(float(", duration, ") / ", repr(float(plant_defaults["dt"])), "))"])

    arguments = [
        DeclareLaunchArgument(
            "controller", default_value=DEFAULT_CONTROLLER, choices=list(law_files),
            description="Control law: an installed plugin (its config/<controller>.yaml or its own file)",
        ),
        DeclareLaunchArgument(
            "trajectory", default_value="periodic", choices=sorted(position),
            description="Reference trajectory (the plant starts on it)",
        ),
        DeclareLaunchArgument(
            "duration", default_value=str(plant_defaults["duration"]), description="Simulated time [s]"
        ),
        DeclareLaunchArgument("seed", default_value=str(plant_defaults["seed"]), description="Disturbance seed"),
        DeclareLaunchArgument("bag", default_value=DEFAULT_BAG, description="Bag directory to create (must not exist)"),
        DeclareLaunchArgument("namespace", default_value="", description="ROS namespace of the three nodes ('': none)"),
    ]

    plant = Node(
        package=PACKAGE,
        executable="plant",
        name="plant",
        namespace=namespace,
        output="screen",
        parameters=[
            str(config / MODEL_PARAMS),  # the shared nominal model ('/**'); plant.yaml's values win
            str(plant_params),
            {
                "duration": PythonExpression(["float(", duration, ")"]),
                "seed": PythonExpression(["int(", seed, ")"]),
                "initial_position": PythonExpression([repr(position), "['", trajectory, "']"]),
                "initial_velocity": PythonExpression([repr(velocity), "['", trajectory, "']"]),
                "expected_subscribers": 2,  # the controller and the recorder
                "clock_period_steps": CLOCK_PERIOD_STEPS,
                "max_lead_steps": MAX_LEAD_STEPS,  # flow control on: the recorder loses nothing
            },
        ],
    )
    control = Node(
        package=PACKAGE,
        executable="controller",
        name="controller",
        namespace=namespace,
        output="screen",
        parameters=[
            [PythonExpression([repr(law_files), "['", controller, "']"])],
            {"controller_type": controller, "trajectory": trajectory, "use_sim_time": True},
        ],
    )
    recorder = Node(
        package=PACKAGE,
        executable="recorder",
        name="recorder",
        namespace=namespace,
        output="screen",
        parameters=[
            {
                "output": bag,
                "expected_steps": steps,
                "expected_clock": PythonExpression(["-(-(", steps, ") // ", str(CLOCK_PERIOD_STEPS), ")"]),
                "use_sim_time": True,
            }
        ],
    )
    # The recorder exits once the bag holds every step: then end the whole graph.
    shutdown_when_recorded = RegisterEventHandler(
        OnProcessExit(target_action=recorder, on_exit=[EmitEvent(event=Shutdown(reason="bag closed"))])
    )
    return LaunchDescription([*arguments, recorder, control, plant, shutdown_when_recorded])

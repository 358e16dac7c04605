# rosdep keys for arm_controller's PyPI-only dependencies (package.xml), for the machines
# whose rosdep database lacks them. Register once, from the workspace root:
#   echo "yaml file://$PWD/src/arm_controller/rosdep.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-arm-controller.list
#   rosdep update
# A key that the public database also defines (python3-rosbags-pip) resolves the same way.
# Versions: requirements.txt pins what the tests run with.
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-mcap-ros2-support-pip:
  debian:
    pip:
      packages: [mcap-ros2-support]
  ubuntu:
    pip:
      packages: [mcap-ros2-support]
python3-rosbags-pip:
  debian:
    pip:
      packages: [rosbags]
  ubuntu:
    pip:
      packages: [rosbags]
python3-numba-pip:
  debian:
    pip:
      packages: [numba]
  ubuntu:
    pip:
      packages: [numba]
python3-optuna-pip:
  debian:
    pip:
      packages: [optuna]
  ubuntu:
    pip:
      packages: [optuna]
python3-distributed-pip:
  debian:
    pip:
      packages: [distributed]
  ubuntu:
    pip:
      packages: [distributed]
python3-psycopg-pip:
  debian:
    pip:
      packages: [psycopg]
  ubuntu:
    pip:
      packages: [psycopg]
python3-foxglove-sdk-pip:
  debian:
    pip:
      packages: [foxglove-sdk]
  ubuntu:
    pip:
      packages: [foxglove-sdk]
python3-websockets-pip:
  debian:
    pip:
      packages: [websockets]
  ubuntu:
    pip:
      packages: [websockets]

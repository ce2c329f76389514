# rehab-ros for labs with a container engine: the official ROS 2 Jazzy image, the workspace
# built with colcon, and an entrypoint that sources the install tree.
# NOTE: no container engine runs on the project's own machines, so this file is kept as a
# faithful mirror of the README's colcon instructions but is not built or tested there.
FROM ros:jazzy-ros-base

ARG DEBIAN_FRONTEND=noninteractive
RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-pip python3-numpy python3-yaml python3-matplotlib \
        ros-jazzy-common-interfaces ros-jazzy-rosbag2-storage-mcap \
    && rm -rf /var/lib/apt/lists/*
# MuJoCo, mcap and rosbags are not packaged for apt; pin them like tools/requirements.lock.
RUN pip3 install --break-system-packages --no-cache-dir \
        mujoco==4.0.1 mcap==1.6.0 mcap-ros2-support==0.6.0 rosbags==0.11.9

WORKDIR /ws
COPY src/ src/
RUN . /opt/ros/jazzy/setup.sh && colcon build --event-handlers console_direct-

COPY docker/entrypoint.sh /entrypoint.sh
RUN chmod +x /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
# Default: the README demo session (elbow-follow: a following vs a relaxed virtual subject).
CMD ["ros2", "run", "rehab_bringup", "rehab-session", "elbow-follow"]

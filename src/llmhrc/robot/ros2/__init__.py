"""A robot over ROS 2 (``Ros2Robot``) and the simulator served as one (``bridge``).

Nothing here imports ROS at package import; the ``ros2`` extra provides rclpy and the messages.
"""

"""ROS 2 integration (optional): a tracker node publishing vision_msgs/Detection2D.

:mod:`tdatrack.ros.messages` builds the messages and decodes sensor_msgs/Image with
no ROS import, so it is tested everywhere; :mod:`tdatrack.ros.node` needs rclpy.
"""

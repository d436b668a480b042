"""The real cell: a UR5 through ur-rtde, an OnRobot RG6 through its Compute Box over Modbus TCP, a
RealSense D435 through pyrealsense2, and the camera-to-robot calibration that joins them.

The only package that imports the device libraries, and only inside the functions that open a
device: `config` and `calibration` import none of them, so validating a real cell's config and
computing a calibration work on the default install without `graspcell[real]`.
"""

"""The device seam: the camera, tendon actuator and gripper built from the configuration for every
entry point (factory), the simulated devices wired together (sim), and the camera whose reads
keep their deadline whatever its driver does (deadline_camera).

May import: app.config, core, drivers. SDKs are imported only for the devices configured.
"""

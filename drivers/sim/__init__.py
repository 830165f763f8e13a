"""The simulated twins: the plant interface and the two plants (pcc_plant, cosserat_plant with its
params and tendon loads), the motors, the RGB-D renderer and camera, the actuator, the gripper
and the objects of a task.

May import: drivers.interfaces, core. PyElastica only in the Cosserat plant, when configured.
"""

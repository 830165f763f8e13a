"""Devices, real or simulated, behind the small interfaces in drivers.interfaces."""

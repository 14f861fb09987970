"""The shipped shimmy system: instances and connections, case and vehicle
parameters, signal names and the steering-wheel vibration metrics.
"""

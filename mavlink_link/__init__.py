"""What the plant and the autopilot share: frames, the vehicle description, the HIL codec,
UDP endpoints, the lockstep protocol and log recording.

Neither ``plant`` nor ``autopilot`` imports the other; both import this package.
"""

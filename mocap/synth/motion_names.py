"""The catalogue of procedural motions: their names, one line of help each and their natural lengths.

A module without dependencies, so that ``retarget synth --help`` and ``retarget --help`` list the
motions without importing the generators (SciPy) or NumPy.
"""

from __future__ import annotations

__all__ = ["DEFAULT_SECONDS", "MOTION_HELP", "MOTION_NAMES"]

#: The procedural motions, in the order the CLI lists them.
MOTION_NAMES = ("walk", "run", "jump", "squat", "reach", "tpose", "apose", "rom")

#: Length of each motion when no duration is given (``rom``: its whole sequence at speed 1,
#: ``mocap.synth.rom.NATURAL_SECONDS`` reads it from here).
DEFAULT_SECONDS = {"walk": 6.0, "run": 5.0, "jump": 4.0, "squat": 8.0, "reach": 8.0, "tpose": 3.0, "apose": 3.0,
                   "rom": 66.0}

#: One line per motion, for the CLI help and the README.
MOTION_HELP = {
    "walk": "straight walk along +X through the origin, heel-to-toe feet, arm swing (1.25 m/s at speed 1)",
    "run": "straight run along +X with a flight phase (3 m/s at speed 1)",
    "jump": "vertical countermovement jumps of 20-30 cm on the spot",
    "squat": "body-weight squats toward parallel, arms forward",
    "reach": "one-arm reaches forward, up, to the side, down to the floor and across the body",
    "tpose": "static T-pose with postural sway (calibration)",
    "apose": "static A-pose with postural sway",
    "rom": "range-of-motion sequence moving every joint through most of its range (calibration)",
}

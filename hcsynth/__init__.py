"""hcsynth: Hunt-Crossley force-controller synthesis for robot-tissue contact.

Pipeline (one stage a module):
spec -> contact -> plant -> design (with margins) -> step (Python reference)
-> simulate -> codegen -> verify.
"""

__version__ = "0.1.0"

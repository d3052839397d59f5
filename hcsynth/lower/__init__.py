"""Lowering: a Design becomes one ControllerModel (program, start, safety rules, constants)."""

"""Control: the plant and its ZOH, pole placement, the active observer, margins."""

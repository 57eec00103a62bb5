"""Web front ends: the labelling app (``vsprite label DIR``) and the player's server (``vsprite play``)."""

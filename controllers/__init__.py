"""rastflow's controller library (installed as ``rastflow.controllers``).

Controllers are ordinary blocks; they live here so a diagram can swap one for another.
"""

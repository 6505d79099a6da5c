"""The optimisation stages: world initialisation, root fit, smooth fit (and the motion-prior stage)."""

"""The learned CPG-like family (thesis Ch. 3): (C)VAE representation + Eq. 2.1 vector field + PPO policy."""

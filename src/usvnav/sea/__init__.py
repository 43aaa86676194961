"""The sea: the paper's kinematic model, vessel models (speed through the water, yaw-rate limit, leeway) and
current fields (uniform, vortices, the tidal stream, gridded files). Knows maps, nothing of RL."""

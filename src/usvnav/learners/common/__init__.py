"""What the learners share: the numpy MLP (and its PyTorch twin) and the replay memory."""

"""The learners: DQN (:mod:`usvnav.learners.dqn`, numpy and PyTorch) and SAC (:mod:`usvnav.learners.sac`), what
they share (:mod:`usvnav.learners.common`: the numpy MLP, the replay memory), and the :class:`Learner` protocol
the training loop drives. Knows arrays and spaces, never maps."""

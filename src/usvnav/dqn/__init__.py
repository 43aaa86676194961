"""DQN: the Q-network, replay memory and agent. Knows arrays and spaces, never maps."""

from usvnav.dqn.agent import DQNAgent, DQNConfig, td_target
from usvnav.dqn.network import MLP, to_torch, torch_q_network
from usvnav.dqn.replay import Batch, ReplayMemory

__all__ = ["MLP", "Batch", "DQNAgent", "DQNConfig", "ReplayMemory", "td_target", "to_torch", "torch_q_network"]

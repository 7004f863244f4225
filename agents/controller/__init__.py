"""The RL battery controller (the second victim): its env stack, training and attacks on it."""

"""Reinforcement-learning agents (stable-baselines3): training, configs, pretrained models."""

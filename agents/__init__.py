"""Reinforcement-learning agents (stable-baselines3): training library, configs, pretrained models."""

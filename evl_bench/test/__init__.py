"""Checks shipped for agent authors (like ``pettingzoo.test``): ``check_agent(MyAgent())``."""

from evl_bench.test.agent_checks import AgentCheckError, check_agent

__all__ = ["AgentCheckError", "check_agent"]

"""Planning (Hao & Lin §2): grid, resolver, multi-path A*, correction, selection."""

from .planner import Plan, StatementPlan, plan_story, poses_of

__all__ = ["Plan", "StatementPlan", "plan_story", "poses_of"]

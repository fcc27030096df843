"""The planner: pure maths on numpy and pinocchio, no viser, no threads."""

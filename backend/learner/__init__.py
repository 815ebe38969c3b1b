"""The AILP learner: pure Python and PyTorch, no web, database or rendering imports."""

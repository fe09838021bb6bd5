"""Backend-neutral LMI problems (the Designer -> Solver contract) and their certificate."""

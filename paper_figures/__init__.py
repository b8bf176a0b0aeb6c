"""The paper's figures 2, 3 and 5 and its timing table: ``python -m paper_figures``."""

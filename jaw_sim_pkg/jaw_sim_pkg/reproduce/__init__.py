"""Reproduction of the paper's reported numbers: claims, sensitivity analysis, table, figures."""

"""Parameter fitting: reconstruction of the paper's missing values, and refits to recordings."""

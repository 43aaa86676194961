"""The paper's experiments: named scenarios (data) and the reproduction report."""

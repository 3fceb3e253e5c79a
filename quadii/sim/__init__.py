"""In-process closed-loop simulation: scenarios, the loop, and its scores."""

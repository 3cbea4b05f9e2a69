//! Simulation of the true post-touchdown dynamics to an outcome (perched or failed).

//! Region-of-attraction building blocks: Lyapunov equation, level maximisation.

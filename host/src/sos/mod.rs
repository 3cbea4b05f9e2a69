//! Sums-of-squares modelling, lowering to clarabel and certificate validation.

//! The certified funnel artifact: schema, binary and JSON encodings, membership.
